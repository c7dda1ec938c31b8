//! `appl ros`: APPLE on a ROS 1 graph (issue 17). `sim` exposes appl's simulated Jackal and
//! navigation stack as the Jackal's topics and dynamic_reconfigure servers; `deploy` reads those
//! topics on a robot (or the sim) and applies a model's θ at 1 Hz; `teach` is `appl teach` on
//! the robot, with a joystick for the feedback. `deploy` and `teach` share the robot's side
//! ([`robot`]: inputs → observation, θ → Reconfigure calls); all three share the configuration
//! read here and the `appl-ros` crate.

mod bag;
mod deploy;
mod robot;
mod sim;
mod teach;

pub use bag::train_from_rosbag;

use anyhow::{Context, Result};
use appl_ros::config::RosConfig;
use clap::Subcommand;
use std::io::Write;
use std::path::Path;

#[derive(Subcommand)]
pub enum RosCommand {
    /// appl's simulated Jackal and navigation stack as a ROS 1 graph, in real time: /front/scan,
    /// /odometry/filtered, the local planner's plan, and dynamic_reconfigure servers for
    /// TrajectoryPlannerROS and both inflater layers.
    Sim(sim::SimArgs),
    /// Drive move_base's parameters from a model: read the scan, plan and odometry, decide θ at
    /// 1 Hz, apply it through dynamic_reconfigure.
    Deploy(deploy::DeployArgs),
    /// `appl teach` on the robot: θ picked every second (30 % at random) and applied as deploy
    /// does, the teacher's sensor_msgs/Joy turned into a label every half-second (negative-only:
    /// silence = good, B = bad), learned online; paused while the joystick is silent.
    Teach(teach::TeachArgs),
}

pub fn run(command: &RosCommand) -> Result<()> {
    match command {
        RosCommand::Sim(args) => sim::run(args),
        RosCommand::Deploy(args) => deploy::run(args),
        RosCommand::Teach(args) => teach::run(args),
    }
}

/// `--config FILE.toml`, or the Jackal's names.
fn load_config(path: Option<&Path>) -> Result<RosConfig> {
    let Some(path) = path else { return Ok(RosConfig::default()) };
    let text = std::fs::read_to_string(path).with_context(|| format!("--config {}", path.display()))?;
    RosConfig::from_toml(&text).with_context(|| format!("--config {}", path.display()))
}

/// The multi-threaded runtime both nodes run on: the node's servers answer on its workers while
/// the caller's loop runs.
fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().context("starting the runtime")
}

/// One log line, flushed at once (the tests and a person watching read them live).
fn log(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}
