//! A reference driver that needs no navigation stack: pure pursuit along the world's BARN path
//! (which it knows in advance), slowing down when the laser sees something close ahead.
//!
//! It exists to exercise and demonstrate the simulator; the real robot software is the ROS-faithful
//! navigation stack, which sees only its laser.

use crate::env::Observation;
use crate::jackal::Twist;
use crate::laser::LaserConfig;
use appl_world::World;

/// Pure-pursuit settings.
#[derive(Clone, Debug, PartialEq)]
pub struct FollowConfig {
    /// Cruise speed, m/s.
    pub speed: f64,
    /// Look-ahead distance along the path, m.
    pub lookahead: f64,
    /// Yaw-rate limit, rad/s.
    pub max_turn_rate: f64,
    /// Slow to a crawl when a return within ±30° ahead is closer than this, m.
    pub caution_distance: f64,
}

impl Default for FollowConfig {
    fn default() -> Self {
        Self { speed: 0.5, lookahead: 0.45, max_turn_rate: 2.0, caution_distance: 0.35 }
    }
}

/// Pure pursuit over start → path cell centres → goal.
pub struct PathFollower {
    cfg: FollowConfig,
    route: Vec<[f64; 2]>,
    /// Index of the route segment the robot is on; only moves forward.
    segment: usize,
    /// Beams within ±30° of straight ahead.
    ahead_beams: std::ops::Range<usize>,
}

impl PathFollower {
    pub fn new(world: &World, cfg: FollowConfig, laser: &LaserConfig) -> Self {
        let ahead: Vec<usize> = (0..laser.beams).filter(|&i| laser.beam_angle(i).abs() <= 0.52).collect();
        let ahead_beams = match (ahead.first(), ahead.last()) {
            (Some(&a), Some(&b)) => a..b + 1,
            _ => 0..0,
        };
        let s = world.protocol.start;
        let mut route = vec![[s.x, s.y]];
        // Enter the field straight along +y to the first path cell's row, as BARN's corridor does.
        let pts = world.path_points();
        route.push([pts[0][0], pts[0][1] - 1.0]);
        route.extend(pts);
        let last = *route.last().unwrap();
        route.push([last[0], last[1] + 1.0]);
        route.push(world.protocol.goal);
        Self { cfg, route, segment: 0, ahead_beams }
    }

    /// The command for the current observation.
    pub fn command(&mut self, obs: &Observation) -> Twist {
        let p = [obs.pose.x, obs.pose.y];
        // Advance along the route: project onto the next few segments and keep the closest.
        let mut best = (f64::INFINITY, self.segment, 0.0);
        for k in self.segment..(self.segment + 4).min(self.route.len() - 1) {
            let (d, t) = project(p, self.route[k], self.route[k + 1]);
            if d < best.0 {
                best = (d, k, t);
            }
        }
        self.segment = best.1;
        let target = self.point_ahead(best.1, best.2, self.cfg.lookahead);
        let (s, c) = obs.pose.yaw.sin_cos();
        let (dx, dy) = (target[0] - p[0], target[1] - p[1]);
        let local = [c * dx + s * dy, -s * dx + c * dy];
        let dist2 = (local[0] * local[0] + local[1] * local[1]).max(1e-9);
        let curvature = 2.0 * local[1] / dist2;
        let heading_error = local[1].atan2(local[0]);
        let mut v = self.cfg.speed;
        if heading_error.abs() > 0.8 {
            v = 0.0; // turn in place first
        }
        let ahead = obs
            .scan
            .ranges
            .get(self.ahead_beams.clone())
            .map_or(f64::INFINITY, |r| r.iter().map(|&r| r as f64).fold(f64::INFINITY, f64::min));
        if ahead < self.cfg.caution_distance {
            v = v.min(0.1);
        }
        let w = if v == 0.0 { heading_error.signum() * self.cfg.max_turn_rate * 0.5 } else { v * curvature };
        Twist::new(v, w.clamp(-self.cfg.max_turn_rate, self.cfg.max_turn_rate))
    }

    fn point_ahead(&self, mut seg: usize, mut t: f64, mut remaining: f64) -> [f64; 2] {
        loop {
            let (a, b) = (self.route[seg], self.route[seg + 1]);
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            let left = len * (1.0 - t);
            if remaining <= left || seg + 2 >= self.route.len() {
                let f = if len > 0.0 { (t + remaining / len).min(1.0) } else { 1.0 };
                return [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
            }
            remaining -= left;
            seg += 1;
            t = 0.0;
        }
    }
}

fn project(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, f64) {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 { (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
    ((p[0] - q[0]).hypot(p[1] - q[1]), t)
}
