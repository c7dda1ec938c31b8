//! # appl-sim
//!
//! A fast 2-D simulator of the ClearPath Jackal in BARN worlds, with Gymnasium semantics:
//! [`Sim::reset`] → [`Observation`], [`Sim::step`] → [`Step`] (observation + [`Status`]).
//!
//! - [`jackal`]: footprint (URDF chassis + wheels) and `diff_drive_controller` velocity tracking;
//! - [`skid_steer`]: how the four-wheel skid-steer body moves under its wheels (ICR model);
//! - [`odometry`]: wheel odometry, gyro and robot_localization's EKF: what the robot believes;
//! - [`laser`]: the 720-beam, 270° laser, exact ray–cylinder ranges;
//! - [`env`]: the episode loop, collisions, noise, BARN's clock and goal test;
//! - [`episode`]: outcomes and the BARN score.
//!
//! Every run is a deterministic function of `(world, SimConfig, seed)`.

pub mod env;
pub mod episode;
pub mod jackal;
pub mod laser;
pub mod odometry;
pub mod skid_steer;

pub use env::{ActuationNoise, ConfigError, DriveModel, Observation, Odometry, Physics, Sim, SimConfig, Status, Step};
pub use episode::{EpisodeRecord, barn_score};
pub use jackal::{Footprint, JackalConfig, Twist};
pub use laser::{Laser, LaserConfig, Scan};
pub use odometry::{EkfConfig, EkfProfile, OdometryModel};
pub use skid_steer::{BodyTwist, SkidSteerConfig};
pub mod follow;
pub mod trace;

pub use follow::{FollowConfig, PathFollower};
pub use trace::{FailureKind, Trace, TraceSample};
