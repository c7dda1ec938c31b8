//! Episode outcomes in the BARN Challenge's terms.

use crate::env::Status;
use serde::{Deserialize, Serialize};

/// One finished (or interrupted) run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    pub world: String,
    pub seed: u64,
    pub success: bool,
    pub collided: bool,
    pub timeout: bool,
    /// Traversal time, s (BARN's clock: from the moment the robot has moved 0.1 m).
    pub time_s: f64,
    /// Distance driven, m.
    pub path_length_m: f64,
    /// OT: the world's reference path length / 2 m/s.
    pub optimal_time_s: f64,
    /// BARN score `success · OT / clip(AT, 2·OT, 8·OT)`.
    pub nav_metric: f64,
}

impl EpisodeRecord {
    pub fn new(world: &str, seed: u64, status: Status, time_s: f64, path_length_m: f64, optimal_time_s: f64) -> Self {
        let success = status == Status::Success;
        Self {
            world: world.to_string(),
            seed,
            success,
            collided: status == Status::Collision,
            timeout: status == Status::Timeout,
            time_s,
            path_length_m,
            optimal_time_s,
            nav_metric: barn_score(success, time_s, optimal_time_s),
        }
    }
}

impl EpisodeRecord {
    /// One word for the outcome: `success`, `collision`, `timeout`, or `running` if unfinished.
    pub fn outcome(&self) -> &'static str {
        if self.success {
            "success"
        } else if self.collided {
            "collision"
        } else if self.timeout {
            "timeout"
        } else {
            "running"
        }
    }
}

/// BARN score: `success · OT / clip(AT, 2·OT, 8·OT)`; 0.5 for a run at twice the optimal time or faster.
pub fn barn_score(success: bool, actual_time: f64, optimal_time: f64) -> f64 {
    if !success || optimal_time <= 0.0 {
        return 0.0;
    }
    optimal_time / actual_time.clamp(2.0 * optimal_time, 8.0 * optimal_time)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn score_clips_between_two_and_eight_times_optimal() {
        assert_eq!(barn_score(true, 5.0, 6.0), 0.5);
        assert_eq!(barn_score(true, 24.0, 6.0), 0.25);
        assert_eq!(barn_score(true, 100.0, 6.0), 0.125);
        assert_eq!(barn_score(false, 24.0, 6.0), 0.0);
    }
}
