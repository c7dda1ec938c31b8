//! `appl ros deploy`: a ROS 1 node that keeps the newest scan, plan and odometry, decides θ
//! with a model every `decision_period_s` (1 s) and applies it through the planner's and both
//! inflater layers' Reconfigure services. Bad input or a failed call is logged once per kind
//! of failure (until it clears) and the last good θ stays applied.

use super::robot::{Failures, Robot};
use super::{load_config, log, runtime};
use anyhow::{Result, bail};
use appl_ros::config::RosConfig;
use appl_ros::decide::Decider;
use clap::Args;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct DeployArgs {
    /// The model: a directory written by `appl train` / `appl teach` (or its model.json), as
    /// `appl run --policy` takes it; APPLE, APPLI or APPLR.
    #[arg(long)]
    pub policy: PathBuf,
    /// Topic and service names and timings (TOML, see `appl_ros::config`); the Jackal's by default.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// How a continuous APPLE policy picks θ (as `appl run --deploy`).
    #[arg(long, value_enum, default_value = "mean")]
    pub deploy: crate::commands::DeployArg,
    /// Seed of continuous APPLE's samples under `--deploy sample`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Stop after this many decision periods (default: run until killed).
    #[arg(long)]
    pub periods: Option<u64>,
}

pub fn run(args: &DeployArgs) -> Result<()> {
    let config = load_config(args.config.as_deref())?;
    let deployed = match appl_episodes::Chooser::load_policy(&args.policy, args.deploy.into())? {
        appl_episodes::Chooser::Policy(d) => *d,
        appl_episodes::Chooser::Fixed(_) => bail!("--policy {} is not a model", args.policy.display()),
    };
    // The model sees scans as the simulator it was trained in lays them out.
    let laser = appl_sim::LaserConfig::default();
    let decider = Decider::new(deployed, args.seed, &laser, config.stale_after_s);
    runtime()?.block_on(deploy(args, &config, decider))
}

async fn deploy(args: &DeployArgs, config: &RosConfig, mut decider: Decider) -> Result<()> {
    let mut robot = Robot::connect(config, config.node("appl_deploy")).await?;
    let t = &config.topics;
    log(&format!(
        "ready: /{} deploying {} every {} s; scan {}, plan {}, odometry {}",
        config.node("appl_deploy"),
        decider.name(),
        config.decision_period_s,
        t.scan,
        t.plan,
        t.odometry
    ));
    let mut interval = tokio::time::interval(Duration::from_secs_f64(config.decision_period_s));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut failures = Failures::default();
    let mut period = 0u64;
    loop {
        interval.tick().await;
        if args.periods.is_some_and(|n| period >= n) {
            return Ok(());
        }
        period += 1;
        let now = Instant::now();
        let time = robot.time(now);
        for e in robot.transport_errors() {
            log(&format!("t={time:.2} {e}"));
        }
        let theta = match robot.with_inputs(now, |inputs| decider.decide(inputs)) {
            Ok(theta) => theta,
            Err(e) => {
                failures.fail(
                    e.kind(),
                    format!("t={time:.2} no decision: {e}; keeping θ {}", decider.last_good().describe()),
                );
                continue;
            }
        };
        let failed = robot.apply(&theta).await?;
        for (service, e) in &failed {
            failures.fail(service, format!("t={time:.2} {e}"));
        }
        if failed.is_empty() {
            failures.clear(time);
            log(&format!("t={time:.2} applied θ {} {}", theta.name, theta.describe()));
        }
    }
}
