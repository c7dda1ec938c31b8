//! `appl ros sim`: one episode of appl's simulator and navigation stack, driven tick by tick in
//! real time (× `--rate`) as `appl_episodes::Episode` drives it (a `Drive` over `Sim` and
//! `Navigator`), published as the Jackal's ROS graph.

use super::{load_config, log, runtime};
use anyhow::{Context, Result, bail};
use appl_nav::navigator::{Drive, Navigator, Planner};
use appl_nav::params::ParamSet;
use appl_ros::config::RosConfig;
use appl_ros::msgs::{nav_msgs, sensor_msgs};
use appl_ros::reconfigure::{Server, Value, theta_of};
use appl_ros::ros1::{self, Change, ReconfigureServer};
use appl_sim::{LaserConfig, Observation, Sim};
use appl_world::spec::WorldSpec;
use clap::Args;
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime};

#[derive(Args)]
pub struct SimArgs {
    /// The world (one world spec, e.g. barn:42).
    #[arg(long, default_value = "barn:42")]
    pub world: String,
    /// Base seed; the episode is run 0 of `appl run --world W --seed S`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Simulated seconds per wall-clock second.
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// θ until a client reconfigures the planner (as `appl run --params`).
    #[arg(long, default_value = "default")]
    pub params: String,
    /// Topic and service names (TOML, see `appl_ros::config`); the Jackal's by default.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// This node's name.
    #[arg(long, default_value = "appl_sim")]
    pub node_name: String,
    /// After the episode ends, keep serving (the last scan, odometry and plan go on being
    /// published) until stopped, instead of exiting.
    #[arg(long)]
    pub linger: bool,
    #[command(flatten)]
    pub stack: crate::commands::StackArgs,
}

const CONTROLLER_PERIOD_S: f64 = 0.05;

pub fn run(args: &SimArgs) -> Result<()> {
    let config = load_config(args.config.as_deref())?;
    let spec: WorldSpec = args.world.parse()?;
    let mut worlds = spec.load()?;
    if worlds.len() != 1 {
        bail!("--world must name one world (got {})", worlds.len());
    }
    let world = worlds.remove(0);
    if !(args.rate.is_finite() && args.rate > 0.0 && args.rate <= 100.0) {
        bail!("--rate must be in (0, 100] (got {})", args.rate);
    }
    let theta = ParamSet::parse(&args.params).with_context(|| format!("--params {}", args.params))?;
    let sim_cfg = args.stack.sim();
    let nav_cfg = args.stack.nav()?;
    let seed = appl_episodes::run_seed(args.seed, &world, 0);
    let mut sim = Sim::new(sim_cfg.clone())?;
    let mut nav = Navigator::new(nav_cfg, &theta, &sim_cfg.laser)?;
    let drive = Drive::start(&world, &mut sim, &mut nav, seed, "ros", false);
    let stack = Stack { sim, nav, drive, laser: sim_cfg.laser.clone() };
    runtime()?.block_on(serve(args, &config, &world.name, theta, stack))
}

struct Stack {
    sim: Sim,
    nav: Navigator,
    drive: Drive,
    laser: LaserConfig,
}

struct Publishers {
    scan: ros1::Publisher<sensor_msgs::LaserScan>,
    odom: ros1::Publisher<nav_msgs::Odometry>,
    plan: ros1::Publisher<nav_msgs::Path>,
    seq: u32,
}

impl Publishers {
    async fn publish(&mut self, stack: &Stack, config: &RosConfig) -> Result<()> {
        let now = SystemTime::now();
        self.seq = self.seq.wrapping_add(1);
        let obs: &Observation = stack.drive.latest();
        let l = &stack.laser;
        let scan = sensor_msgs::LaserScan {
            header: ros1::header("front_laser", self.seq, now),
            angle_min: l.min_angle as f32,
            angle_max: l.max_angle as f32,
            angle_increment: ((l.max_angle - l.min_angle) / (l.beams.max(2) - 1) as f64) as f32,
            time_increment: 0.0,
            scan_time: (1.0 / l.rate_hz) as f32,
            range_min: l.range_min as f32,
            range_max: l.range_max as f32,
            ranges: obs.scan.ranges.clone(),
            intensities: vec![],
        };
        let o = &obs.odom;
        let mut odom = nav_msgs::Odometry {
            header: ros1::header("odom", self.seq, now),
            child_frame_id: "base_link".into(),
            ..Default::default()
        };
        odom.pose.pose = ros1::pose_msg(o.pose.x, o.pose.y, o.pose.yaw);
        odom.twist.twist.linear.x = o.twist.vx;
        odom.twist.twist.linear.y = o.twist.vy;
        odom.twist.twist.angular.z = o.twist.w;
        // The plan the simulator's own observation uses (navfn's newest, in odom).
        let header = ros1::header("odom", self.seq, now);
        let poses = stack
            .nav
            .move_base
            .latest_plan()
            .iter()
            .map(|p| appl_ros::msgs::geometry_msgs::PoseStamped {
                header: header.clone(),
                pose: ros1::pose_msg(p[0], p[1], p[2]),
            })
            .collect();
        let plan = nav_msgs::Path { header, poses };
        let t = &config.topics;
        self.scan.publish(&scan).await.with_context(|| format!("publishing {}", t.scan))?;
        self.odom.publish(&odom).await.with_context(|| format!("publishing {}", t.odometry))?;
        self.plan.publish(&plan).await.with_context(|| format!("publishing {}", t.plan))?;
        Ok(())
    }
}

/// Applies the three servers' configurations to the stack: θ (local inflater for the radius),
/// then what θ cannot say — the global costmap's own radius and a min_vel_theta set apart from
/// max_vel_theta.
fn apply(stack: &mut Stack, servers: &[ReconfigureServer; 3], config: &RosConfig) -> Result<ParamSet> {
    let planner = servers[0].state.lock().map_err(|_| anyhow::anyhow!("planner server state poisoned"))?.clone();
    let global = servers[1].state.lock().map_err(|_| anyhow::anyhow!("inflater server state poisoned"))?.clone();
    let local = servers[2].state.lock().map_err(|_| anyhow::anyhow!("inflater server state poisoned"))?.clone();
    let theta = theta_of(&planner, &local, &config.planner_names);
    stack.nav.set_params(&theta)?;
    let mb = &mut stack.nav.move_base;
    if let Some(min) = planner.get("min_vel_theta")
        && min != mb.local_planner.tp.cfg.min_vel_theta
    {
        let mut pc = mb.local_planner.tp.cfg.clone();
        pc.min_vel_theta = min;
        let resolution = mb.local.master().resolution();
        mb.local_planner.tp.reconfigure(pc, resolution);
    }
    if let Some(r) = global.get("inflation_radius") {
        mb.global.set_inflation_radius(r);
    }
    Ok(theta)
}

fn describe(change: &Change) -> String {
    let value = |v: &Value| match v {
        Value::Bool(b) => b.to_string(),
        Value::Int(i) => i.to_string(),
        Value::Double(d) => format!("{d}"),
    };
    let changed: Vec<String> = change.changed.iter().map(|n| format!("{n}={}", value(&change.config[n]))).collect();
    if changed.is_empty() { "no change".into() } else { changed.join(" ") }
}

async fn serve(args: &SimArgs, config: &RosConfig, world: &str, theta: ParamSet, mut stack: Stack) -> Result<()> {
    let nh = ros1::connect(&args.node_name).await?;
    let advertise_err = |topic: &str| format!("advertising {topic}");
    let mut publishers = Publishers {
        scan: nh.advertise(&config.topics.scan, 10, false).await.with_context(|| advertise_err(&config.topics.scan))?,
        odom: nh
            .advertise(&config.topics.odometry, 10, false)
            .await
            .with_context(|| advertise_err(&config.topics.odometry))?,
        plan: nh.advertise(&config.topics.plan, 10, false).await.with_context(|| advertise_err(&config.topics.plan))?,
        seq: 0,
    };
    let (tx, rx) = std::sync::mpsc::channel::<Change>();
    let s = &config.services;
    let names = &config.planner_names;
    let servers = [
        ReconfigureServer::serve(
            &nh,
            RosConfig::server_namespace(&s.planner),
            Server::trajectory_planner(&theta, names)?,
            tx.clone(),
        )
        .await?,
        ReconfigureServer::serve(
            &nh,
            RosConfig::server_namespace(&s.global_inflater),
            Server::inflater(&theta)?,
            tx.clone(),
        )
        .await?,
        ReconfigureServer::serve(&nh, RosConfig::server_namespace(&s.local_inflater), Server::inflater(&theta)?, tx)
            .await?,
    ];
    log(&format!(
        "ready: {world} (seed {}) at {}× real time as /{}; θ {}",
        args.seed,
        args.rate,
        args.node_name,
        theta.describe()
    ));
    let tick = Duration::from_secs_f64(CONTROLLER_PERIOD_S / args.rate);
    let start = tokio::time::Instant::now();
    let wall_start = Instant::now();
    let mut ticks: u32 = 0;
    let mut planner_requests = 0u64;
    let mut ended = false;
    loop {
        let mut dirty = false;
        while let Ok(change) = rx.try_recv() {
            let t = stack.drive.latest().time;
            if change.namespace == RosConfig::server_namespace(&s.planner) {
                planner_requests += 1;
            }
            log(&format!("reconfigure t={t:.2} {}: {}", change.namespace, describe(&change)));
            if let Some(server) = servers.iter().find(|x| x.namespace == change.namespace) {
                server.publish_update(&change.config).await?;
            }
            dirty |= !change.changed.is_empty();
        }
        if dirty {
            let theta = apply(&mut stack, &servers, config)?;
            log(&format!("θ now {}", theta.describe()));
        }
        if !ended {
            ended = stack.drive.run_ticks(&mut stack.sim, &mut stack.nav, 1);
            if ended {
                let record = stack.sim.record();
                let end = serde_json::json!({
                    "event": "end",
                    "world": world,
                    "status": appl_episodes::status_name(stack.sim.status()),
                    "time_s": record.time_s,
                    "wall_s": wall_start.elapsed().as_secs_f64(),
                    "planner_reconfigures": planner_requests,
                    "theta": stack.nav.params().values,
                });
                log(&format!("end {end}"));
                if !args.linger {
                    return Ok(());
                }
            }
        }
        publishers.publish(&stack, config).await?;
        ticks = ticks.saturating_add(1);
        tokio::time::sleep_until(start + tick * ticks).await;
    }
}
