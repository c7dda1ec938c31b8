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
