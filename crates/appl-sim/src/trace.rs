//! A driven trajectory, step by step, for drawing and replay.

use crate::env::Observation;
use crate::episode::EpisodeRecord;
use serde::{Deserialize, Serialize};

/// The robot's state after one control step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TraceSample {
    /// Simulated time, s.
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    /// Odometry velocity, m/s and rad/s.
    pub v: f64,
    pub w: f64,
    /// Name of the parameter set in force, when a planner records one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<String>,
    /// The parameter values in force (θ), when a planner records them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta: Option<Vec<f64>>,
}

impl TraceSample {
    pub fn from_observation(obs: &Observation, params: Option<String>) -> Self {
        Self {
            theta: None,
            t: obs.time,
            x: obs.pose.x,
            y: obs.pose.y,
            yaw: obs.pose.yaw,
            v: obs.velocity.v,
            w: obs.velocity.w,
            params,
        }
    }
}

/// One episode's trajectory and, once it ended, its outcome. Stored as JSON.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// World spec the run took place in, e.g. `barn:17`.
    pub world: String,
    pub seed: u64,
    /// Who drove (a controller or parameter-set name).
    pub method: String,
    pub samples: Vec<TraceSample>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub record: Option<EpisodeRecord>,
}

/// What a failed run was doing when it failed, from the true trajectory of its last
/// [`FAILURE_WINDOW_S`] seconds (the whole run if shorter). The rule, in order:
/// - `collision`: the run ended in a collision;
/// - `spin`: base_link stayed within [`STILL_RADIUS_M`] of where the window began while the
///   heading turned through at least a full turn in total (|Δyaw| summed per tick, so turning
///   back and forth counts too);
/// - `stalled`: it stayed within [`STILL_RADIUS_M`] and turned less — standing, or creeping
///   forward and escaping backward on the spot (Default in barn:264 does this for 70 s);
/// - `back-and-forth`: it stayed within [`SHUTTLE_RADIUS_M`] but drove at least
///   [`SHUTTLE_PATH_M`] (shuttling in front of a gap);
/// - `slow`: anything else (still making ground when the time ran out).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailureKind {
    Collision,
    Spin,
    Stalled,
    BackAndForth,
    Slow,
}

pub const FAILURE_WINDOW_S: f64 = 30.0;
pub const STILL_RADIUS_M: f64 = 0.3;
pub const SHUTTLE_RADIUS_M: f64 = 1.0;
pub const SHUTTLE_PATH_M: f64 = 2.0;

impl FailureKind {
    pub fn name(self) -> &'static str {
        match self {
            FailureKind::Collision => "collision",
            FailureKind::Spin => "spin",
            FailureKind::Stalled => "stalled",
            FailureKind::BackAndForth => "back-and-forth",
            FailureKind::Slow => "slow",
        }
    }

    /// The kind of failure of a run that ended with `record` after `samples` (none for a success).
    pub fn of(record: &EpisodeRecord, samples: &[TraceSample]) -> Option<FailureKind> {
        if record.success {
            return None;
        }
        if record.collided {
            return Some(FailureKind::Collision);
        }
        let end = samples.last()?.t;
        let window: Vec<&TraceSample> = samples.iter().filter(|s| s.t >= end - FAILURE_WINDOW_S).collect();
        let first = window[0];
        let reach = window.iter().map(|s| (s.x - first.x).hypot(s.y - first.y)).fold(0.0, f64::max);
        let (mut path, mut turn) = (0.0, 0.0);
        for pair in window.windows(2) {
            path += (pair[1].x - pair[0].x).hypot(pair[1].y - pair[0].y);
            turn += appl_world::geometry::wrap_angle(pair[1].yaw - pair[0].yaw).abs();
        }
        Some(if reach < STILL_RADIUS_M {
            if turn >= std::f64::consts::TAU { FailureKind::Spin } else { FailureKind::Stalled }
        } else if reach < SHUTTLE_RADIUS_M && path >= SHUTTLE_PATH_M {
            FailureKind::BackAndForth
        } else {
            FailureKind::Slow
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Status;

    fn samples(f: impl Fn(f64) -> (f64, f64, f64)) -> Vec<TraceSample> {
        (0..=2000)
            .map(|k| {
                let t = k as f64 * 0.05;
                let (x, y, yaw) = f(t);
                TraceSample { t, x, y, yaw, v: 0.0, w: 0.0, params: None, theta: None }
            })
            .collect()
    }

    #[test]
    fn failures_are_classified_by_the_documented_rule() {
        let timeout = EpisodeRecord::new("w", 0, Status::Timeout, 100.0, 5.0, 5.0);
        let kind = |f: &dyn Fn(f64) -> (f64, f64, f64)| FailureKind::of(&timeout, &samples(f));
        // Drives 4 m in 20 s, then turns on the spot at 0.5 rad/s on a 3 cm circle.
        let spin = |t: f64| {
            if t < 20.0 { (0.0, 0.2 * t, 0.0) } else { (0.03 * (0.5 * t).cos(), 4.0 + 0.03 * (0.5 * t).sin(), 0.5 * t) }
        };
        assert_eq!(kind(&spin), Some(FailureKind::Spin));
        assert_eq!(kind(&|t: f64| (0.0, 0.2 * t.min(20.0), 0.01 * t)), Some(FailureKind::Stalled));
        // ±0.5 m shuttles every 4 s.
        assert_eq!(kind(&|t: f64| (0.0, 0.5 * (t * 0.8).sin(), 0.0)), Some(FailureKind::BackAndForth));
        assert_eq!(kind(&|t: f64| (0.0, 0.05 * t, 0.0)), Some(FailureKind::Slow));
        let crash = EpisodeRecord::new("w", 0, Status::Collision, 12.0, 2.0, 5.0);
        assert_eq!(FailureKind::of(&crash, &samples(spin)), Some(FailureKind::Collision));
        let success = EpisodeRecord::new("w", 0, Status::Success, 30.0, 10.0, 5.0);
        assert_eq!(FailureKind::of(&success, &samples(spin)), None);
    }
}
