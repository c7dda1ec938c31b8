//! `appl ros deploy`: a ROS 1 node that keeps the newest scan, plan and odometry, decides θ
//! with a model every `decision_period_s` (1 s) and applies it through the planner's and both
//! inflater layers' Reconfigure services. Bad input or a failed call is logged once per kind
//! of failure (until it clears) and the last good θ stays applied.

use super::{load_config, log, runtime};
use anyhow::{Context, Result, bail};
use appl_ros::config::RosConfig;
use appl_ros::decide::{Decider, Inputs};
use appl_ros::msgs::{nav_msgs, sensor_msgs};
use appl_ros::reconfigure::{inflation_update, planner_update};
use appl_ros::ros1::{self, ReconfigureClient, Slot};
use clap::Args;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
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

/// Logs a failure the first time its kind appears, and a recovery when failures stop.
#[derive(Default)]
struct Failures {
    active: BTreeSet<String>,
}

impl Failures {
    fn fail(&mut self, kind: &str, line: String) {
        if self.active.insert(kind.to_string()) {
            log(&line);
        }
    }
    fn clear(&mut self, t: f64) {
        if !self.active.is_empty() {
            let kinds: Vec<&str> = self.active.iter().map(String::as_str).collect();
            log(&format!("t={t:.2} recovered from: {}", kinds.join(", ")));
            self.active.clear();
        }
    }
}

fn slot<T>() -> Slot<T> {
    Arc::new(Mutex::new(None))
}

async fn deploy(args: &DeployArgs, config: &RosConfig, mut decider: Decider) -> Result<()> {
    let nh = ros1::connect(&config.node_name).await?;
    let t = &config.topics;
    let (errors_tx, errors) = std::sync::mpsc::channel::<String>();
    let scans = slot::<sensor_msgs::LaserScan>();
    let plans = slot::<nav_msgs::Path>();
    let odoms = slot::<nav_msgs::Odometry>();
    let subscribe_err = |topic: &str| format!("subscribing to {topic}");
    ros1::keep_latest(
        &t.scan,
        nh.subscribe(&t.scan, 1).await.with_context(|| subscribe_err(&t.scan))?,
        scans.clone(),
        errors_tx.clone(),
    );
    ros1::keep_latest(
        &t.plan,
        nh.subscribe(&t.plan, 1).await.with_context(|| subscribe_err(&t.plan))?,
        plans.clone(),
        errors_tx.clone(),
    );
    ros1::keep_latest(
        &t.odometry,
        nh.subscribe(&t.odometry, 1).await.with_context(|| subscribe_err(&t.odometry))?,
        odoms.clone(),
        errors_tx,
    );
    let s = &config.services;
    let mut planner = ReconfigureClient::new(&s.planner, config.service_timeout_s);
    let mut inflaters = [
        ReconfigureClient::new(&s.global_inflater, config.service_timeout_s),
        ReconfigureClient::new(&s.local_inflater, config.service_timeout_s),
    ];
    log(&format!(
        "ready: /{} deploying {} every {} s; scan {}, plan {}, odometry {}",
        config.node_name,
        decider.name(),
        config.decision_period_s,
        t.scan,
        t.plan,
        t.odometry
    ));
    let start = Instant::now();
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
        let time = now.duration_since(start).as_secs_f64();
        while let Ok(e) = errors.try_recv() {
            log(&format!("t={time:.2} {e}"));
        }
        // Copies, so no lock is held across the service calls.
        let scan = scans.lock().ok().and_then(|s| s.clone());
        let plan = plans.lock().ok().and_then(|s| s.clone());
        let odom = odoms.lock().ok().and_then(|s| s.clone());
        let age = |at: Instant| now.saturating_duration_since(at).as_secs_f64();
        let plan_poses = plan.as_ref().map(|(p, _)| ros1::path_poses(p)).unwrap_or_default();
        let inputs = Inputs {
            scan: scan.as_ref().map(|(m, at)| (ros1::scan_input(m), age(*at))),
            plan: plan.as_ref().map(|(m, at)| (ros1::plan_input(m, &plan_poses), age(*at))),
            odom: odom.as_ref().map(|(m, at)| (ros1::odom_input(m), age(*at))),
            time,
        };
        let theta = match decider.decide(&inputs) {
            Ok(theta) => theta,
            Err(e) => {
                failures.fail(
                    e.kind(),
                    format!("t={time:.2} no decision: {e}; keeping θ {}", decider.last_good().describe()),
                );
                continue;
            }
        };
        let planner_values = planner_update(&theta, &config.planner_names)?;
        let inflation_values = inflation_update(&theta)?;
        let mut ok = true;
        if let Err(e) = planner.call(&nh, &planner_values).await {
            failures.fail(&planner.service, format!("t={time:.2} {e}"));
            ok = false;
        }
        for client in &mut inflaters {
            if let Err(e) = client.call(&nh, &inflation_values).await {
                failures.fail(&client.service, format!("t={time:.2} {e}"));
                ok = false;
            }
        }
        if ok {
            failures.clear(time);
            log(&format!("t={time:.2} applied θ {} {}", theta.name, theta.describe()));
        }
    }
}
