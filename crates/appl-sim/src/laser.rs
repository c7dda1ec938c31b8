//! The 2-D laser of the BARN Jackal: exact ray–cylinder ranges through the world's spatial index.

use appl_world::{CircleIndex, Fan, Pose2};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Laser model. Defaults are the BARN Jackal's front laser: the Hokuyo UST-10 Gazebo model of
/// jackal_description (720 beams over ±2.35619 rad, 0.1–30 m, 50 Hz, Gaussian noise σ = 0.001 m),
/// mounted as BARN's `run.py` sets it up (`JACKAL_LASER_OFFSET="-0.065 0 0.01"` on the front mount:
/// 0.12 − 0.065 = 0.055 m ahead of `base_link`, no rotation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LaserConfig {
    /// Number of beams.
    pub beams: usize,
    /// Angle of the first beam in the laser frame, rad.
    pub min_angle: f64,
    /// Angle of the last beam, rad. Beam `i` is at `min + i·(max − min)/(beams − 1)`, as Gazebo spaces them.
    pub max_angle: f64,
    /// Returns closer than this are not seen; the ray starts here, m.
    pub range_min: f64,
    /// Nothing beyond this is seen (reported as no return), m.
    pub range_max: f64,
    /// Scans per second.
    pub rate_hz: f64,
    /// Standard deviation of the zero-mean Gaussian added to each return, m (Gazebo's model).
    pub noise_stddev: f64,
    /// Laser pose in `base_link` (x m, y m, yaw rad).
    pub mount: Pose2,
}

impl Default for LaserConfig {
    fn default() -> Self {
        Self {
            beams: 720,
            min_angle: -2.35619,
            max_angle: 2.35619,
            range_min: 0.1,
            range_max: 30.0,
            rate_hz: 50.0,
            noise_stddev: 0.001,
            mount: Pose2::new(0.055, 0.0, 0.0),
        }
    }
}

impl LaserConfig {
    /// Angle of beam `i` in the laser frame.
    pub fn beam_angle(&self, i: usize) -> f64 {
        if self.beams < 2 {
            return self.min_angle;
        }
        self.min_angle + i as f64 * (self.max_angle - self.min_angle) / (self.beams - 1) as f64
    }
}

/// One scan: ranges in metres, `f32::INFINITY` where nothing was hit within range.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scan {
    /// Simulated time the scan was taken, s.
    pub stamp: f64,
    /// Pose of the laser itself in the world frame when the scan was taken.
    pub laser_pose: Pose2,
    pub ranges: Vec<f32>,
}

/// Precomputed beam directions for fast repeated scans.
#[derive(Clone, Debug)]
pub struct Laser {
    config: LaserConfig,
    fan: Fan,
    scratch: std::cell::RefCell<Vec<f64>>,
}

impl Laser {
    pub fn new(config: LaserConfig) -> Self {
        let increment =
            if config.beams > 1 { (config.max_angle - config.min_angle) / (config.beams - 1) as f64 } else { 0.0 };
        let fan = Fan::new(config.min_angle, increment, config.beams);
        Self { config, fan, scratch: Default::default() }
    }

    pub fn config(&self) -> &LaserConfig {
        &self.config
    }

    /// Exact noiseless ranges for a laser whose own pose is `laser_pose`, written into `out`.
    pub fn cast_into(&self, index: &CircleIndex, laser_pose: &Pose2, out: &mut Vec<f32>) {
        let mut ranges = self.scratch.borrow_mut();
        index.cast_fan(&self.fan, laser_pose, self.config.range_min, self.config.range_max, &mut ranges);
        out.clear();
        out.extend(ranges.iter().map(|&t| t as f32));
    }

    /// A scan with Gaussian noise from `rng` (none when `noise_stddev` is 0), clamped to the range
    /// window as Gazebo does. Beams that hit nothing stay infinite.
    pub fn scan(&self, index: &CircleIndex, laser_pose: &Pose2, stamp: f64, rng: &mut impl Rng) -> Scan {
        let mut ranges = Vec::with_capacity(self.config.beams);
        self.cast_into(index, laser_pose, &mut ranges);
        if self.config.noise_stddev > 0.0 {
            let normal = Normal::new(0.0, self.config.noise_stddev).expect("validated stddev");
            let (lo, hi) = (self.config.range_min as f32, self.config.range_max as f32);
            for r in ranges.iter_mut().filter(|r| r.is_finite()) {
                *r = (*r + normal.sample(rng) as f32).clamp(lo, hi);
            }
        }
        Scan { stamp, laser_pose: *laser_pose, ranges }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use appl_world::Circle;

    fn noiseless() -> Laser {
        Laser::new(LaserConfig { noise_stddev: 0.0, ..LaserConfig::default() })
    }

    #[test]
    fn beam_angles_are_gazebo_spaced() {
        let cfg = LaserConfig::default();
        assert_eq!(cfg.beam_angle(0), -2.35619);
        assert!((cfg.beam_angle(719) - 2.35619).abs() < 1e-12);
        assert!((cfg.beam_angle(1) - (-2.35619 + 4.71238 / 719.0)).abs() < 1e-12);
    }

    #[test]
    fn ranges_match_hand_computed_geometry() {
        // A cylinder straight ahead at 2 m, and one at 90° to the left at 1 m.
        let index = CircleIndex::new(&[Circle { x: 2.0, y: 0.0, r: 0.075 }, Circle { x: 0.0, y: 1.0, r: 0.075 }], 0.15);
        let laser = noiseless();
        let mut ranges = Vec::new();
        laser.cast_into(&index, &Pose2::new(0.0, 0.0, 0.0), &mut ranges);
        // Beams 359 and 360 straddle 0 rad at ±0.003277 rad.
        let a = laser.config().beam_angle(360);
        // Closest approach of the beam to the centre is at 2·cos a, at a miss distance of 2·sin a.
        let miss = 2.0 * a.sin();
        let expected = 2.0 * a.cos() - (0.075f64.powi(2) - miss * miss).sqrt();
        assert!(miss < 0.075);
        assert!((ranges[360] as f64 - expected).abs() < 1e-5, "{} vs {expected}", ranges[360]);
        // Beam nearest +90°.
        let i = (0..720).min_by(|&i, &j| {
            let di = (laser.config().beam_angle(i) - std::f64::consts::FRAC_PI_2).abs();
            let dj = (laser.config().beam_angle(j) - std::f64::consts::FRAC_PI_2).abs();
            di.total_cmp(&dj)
        });
        let r = ranges[i.unwrap()] as f64;
        assert!((r - 0.925).abs() < 1e-3, "{r}");
        // Straight back is outside the 270° field of view; beams at the back see nothing.
        assert!(ranges[0].is_infinite() && ranges[719].is_infinite());
    }

    #[test]
    fn rotating_the_laser_rotates_the_scan() {
        let index = CircleIndex::new(&[Circle { x: 0.0, y: 2.0, r: 0.075 }], 0.15);
        let laser = noiseless();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        laser.cast_into(&index, &Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2), &mut a);
        laser.cast_into(&index, &Pose2::new(0.0, 0.0, 0.0), &mut b);
        let hit_a = a.iter().position(|r| r.is_finite()).unwrap();
        let hit_b = b.iter().position(|r| r.is_finite()).unwrap();
        // Turning the laser left by 90° moves the obstacle 90° (≈ 152.6 beams) to the right.
        let per_beam = 4.71238 / 719.0;
        assert!(((hit_b as f64 - hit_a as f64) * per_beam - std::f64::consts::FRAC_PI_2).abs() < 2.0 * per_beam);
    }
}
