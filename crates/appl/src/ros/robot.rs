//! The robot as `appl ros deploy` and `appl ros teach` both see it: a node that keeps the
//! newest scan, plan and odometry, turns them into the observation, and applies θ through the
//! planner's and both inflater layers' Reconfigure services.

use super::log;
use anyhow::{Context, Result};
use appl_nav::params::ParamSet;
use appl_ros::config::RosConfig;
use appl_ros::decide::{DecideError, Inputs, Observed};
use appl_ros::msgs::{nav_msgs, sensor_msgs};
use appl_ros::reconfigure::{inflation_update, planner_update};
use appl_ros::ros1::{self, NodeHandle, ReconfigureClient, Slot};
use std::collections::BTreeSet;
use std::sync::mpsc::{Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Logs a failure the first time its kind appears, and a recovery when failures stop.
#[derive(Default)]
pub struct Failures {
    active: BTreeSet<String>,
}

impl Failures {
    pub fn fail(&mut self, kind: &str, line: String) {
        if self.active.insert(kind.to_string()) {
            log(&line);
        }
    }
    pub fn clear(&mut self, t: f64) {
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

pub struct Robot {
    pub nh: NodeHandle,
    config: RosConfig,
    scans: Slot<sensor_msgs::LaserScan>,
    plans: Slot<nav_msgs::Path>,
    odoms: Slot<nav_msgs::Odometry>,
    errors: Receiver<String>,
    errors_tx: Sender<String>,
    planner: ReconfigureClient,
    inflaters: [ReconfigureClient; 2],
    /// The beams the models expect (the simulator's laser).
    target: Vec<f64>,
    pub start: Instant,
}

impl Robot {
    /// Registers the node `node` and subscribes to the scan, plan and odometry.
    pub async fn connect(config: &RosConfig, node: &str) -> Result<Robot> {
        let nh = ros1::connect(node).await?;
        let t = &config.topics;
        let (errors_tx, errors) = std::sync::mpsc::channel::<String>();
        let (scans, plans, odoms) = (slot(), slot(), slot());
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
            errors_tx.clone(),
        );
        let s = &config.services;
        Ok(Robot {
            nh,
            config: config.clone(),
            scans,
            plans,
            odoms,
            errors,
            errors_tx,
            planner: ReconfigureClient::new(&s.planner, config.service_timeout_s),
            inflaters: [
                ReconfigureClient::new(&s.global_inflater, config.service_timeout_s),
                ReconfigureClient::new(&s.local_inflater, config.service_timeout_s),
            ],
            // The model sees scans as the simulator it was trained in lays them out.
            target: appl_ros::scan::target_angles(&appl_sim::LaserConfig::default()),
            start: Instant::now(),
        })
    }

    /// Where a subscriber of another topic reports messages it cannot read.
    pub fn errors(&self) -> Sender<String> {
        self.errors_tx.clone()
    }

    /// Seconds since the node started.
    pub fn time(&self, now: Instant) -> f64 {
        now.duration_since(self.start).as_secs_f64()
    }

    /// Transport errors since the last call (messages that could not be decoded).
    pub fn transport_errors(&self) -> Vec<String> {
        self.errors.try_iter().collect()
    }

    /// `f` of the newest inputs as of `now`.
    pub fn with_inputs<R>(&self, now: Instant, f: impl FnOnce(&Inputs) -> R) -> R {
        // Copies, so no lock is held while `f` runs.
        let scan = self.scans.lock().ok().and_then(|s| s.clone());
        let plan = self.plans.lock().ok().and_then(|s| s.clone());
        let odom = self.odoms.lock().ok().and_then(|s| s.clone());
        let age = |at: Instant| now.saturating_duration_since(at).as_secs_f64();
        let plan_poses = plan.as_ref().map(|(p, _)| ros1::path_poses(p)).unwrap_or_default();
        let inputs = Inputs {
            scan: scan.as_ref().map(|(m, at)| (ros1::scan_input(m), age(*at))),
            plan: plan.as_ref().map(|(m, at)| (ros1::plan_input(m, &plan_poses), age(*at))),
            odom: odom.as_ref().map(|(m, at)| (ros1::odom_input(m), age(*at))),
            time: self.time(now),
        };
        f(&inputs)
    }

    /// The received plan's points (x, y) in its frame, whatever their age (for the dashboard).
    pub fn plan_points(&self) -> Vec<[f64; 2]> {
        let plan = self.plans.lock().unwrap_or_else(|e| e.into_inner());
        plan.as_ref()
            .map(|(p, _)| p.poses.iter().map(|q| [q.pose.position.x, q.pose.position.y]).collect())
            .unwrap_or_default()
    }

    /// The observation now, or why there is none.
    pub fn observe(&self, now: Instant) -> Result<Observed, DecideError> {
        let (target, stale) = (&self.target, self.config.stale_after_s);
        self.with_inputs(now, |inputs| appl_ros::decide::observe(inputs, target, stale))
    }

    /// Sends θ to the planner and both inflater layers; the failed calls come back as
    /// (service, error) pairs.
    pub async fn apply(&mut self, theta: &ParamSet) -> Result<Vec<(String, String)>> {
        let planner_values = planner_update(theta, &self.config.planner_names)?;
        let inflation_values = inflation_update(theta)?;
        let mut failed = Vec::new();
        if let Err(e) = self.planner.call(&self.nh, &planner_values).await {
            failed.push((self.planner.service.clone(), e.to_string()));
        }
        for client in &mut self.inflaters {
            if let Err(e) = client.call(&self.nh, &inflation_values).await {
                failed.push((client.service.clone(), e.to_string()));
            }
        }
        Ok(failed)
    }
}
