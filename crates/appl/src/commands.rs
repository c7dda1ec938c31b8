//! The subcommands' argument types and bodies.

use crate::files::{with_atomic, write_atomic};
use anyhow::{Context, Result, bail};
use appl_learn::checkpoint::{MethodHyper, ModelCard};
use appl_render::{Scene, render_to_file};
use appl_sim::{FollowConfig, PathFollower, Sim, SimConfig, Trace, TraceSample};
use appl_world::metrics::DifficultyMetrics;
use appl_world::spec::WorldSpec;
use appl_world::{Pose2, World};
use clap::{Args, Subcommand, ValueEnum};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum Switch {
    #[default]
    On,
    Off,
}

/// The simulator for a physics preset, with sensor and actuation noise on (the defaults
/// documented in `SimConfig`) or off.
pub fn sim_config(physics: PhysicsArg, noise: Switch) -> SimConfig {
    let cfg = SimConfig::with_physics(physics.into());
    match noise {
        Switch::On => cfg,
        Switch::Off => cfg.without_noise(),
    }
}

/// `--physics`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum PhysicsArg {
    /// Skid-steer drive; the stack reads robot_localization's estimate (wheel odometry + gyro).
    #[default]
    Jackal,
    /// Unicycle drive; the stack reads the true pose (every result before the Jackal physics).
    Ideal,
}

impl From<PhysicsArg> for appl_sim::Physics {
    fn from(p: PhysicsArg) -> Self {
        match p {
            PhysicsArg::Jackal => appl_sim::Physics::Jackal,
            PhysicsArg::Ideal => appl_sim::Physics::Ideal,
        }
    }
}

/// How the simulated robot and its navigation stack are set up: shared by every command that
/// drives the stack (`run`, `train`, `teach`).
#[derive(Args, Clone, Debug, Default)]
pub struct StackArgs {
    /// Laser and actuation noise (`off` makes every run of a world identical).
    #[arg(long, value_enum, default_value = "on")]
    pub noise: Switch,
    /// How the simulated Jackal moves and what the stack believes: `jackal` (skid-steer slip,
    /// the stack reads robot_localization's EKF estimate, not the truth; README "What is
    /// simulated") or `ideal` (an exact unicycle whose true pose the stack reads).
    #[arg(long, value_enum, default_value = "jackal")]
    pub physics: PhysicsArg,
    /// A TOML file overriding navigation-stack settings (the fields of `NavConfig`, e.g.
    /// `[planner]` `meter_scoring_applied = true`); unknown keys are errors.
    #[arg(long)]
    pub nav_config: Option<PathBuf>,
    /// Navigation tier: `faithful` (exact to ROS, the default) or `fast` (for training: navfn on
    /// the window of what the robot has seen plus 1 m, its wavefront focused toward the goal,
    /// rollouts scored every second step; judged
    /// to drive the same by `appl fidelity`; README "Two tiers"). Overrides `tier` in
    /// `--nav-config`.
    #[arg(long, value_enum)]
    pub tier: Option<TierArg>,
}

/// `--tier`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TierArg {
    Faithful,
    Fast,
}

impl From<TierArg> for appl_nav::move_base::Tier {
    fn from(t: TierArg) -> Self {
        match t {
            TierArg::Faithful => appl_nav::move_base::Tier::Faithful,
            TierArg::Fast => appl_nav::move_base::Tier::Fast,
        }
    }
}

/// `--deploy`: how continuous APPLE picks θ when it drives (see `appl_learn::policy::Deployment`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DeployArg {
    /// θ ∼ π(·|x), drawn from a stream of the run's seed (the paper's choice).
    Sample,
    /// θ = tanh(μ(x)), deterministic.
    Mean,
}

impl From<DeployArg> for appl_learn::policy::Deployment {
    fn from(d: DeployArg) -> Self {
        match d {
            DeployArg::Sample => appl_learn::policy::Deployment::Sample,
            DeployArg::Mean => appl_learn::policy::Deployment::Mean,
        }
    }
}

impl StackArgs {
    pub fn sim(&self) -> SimConfig {
        sim_config(self.physics, self.noise)
    }

    /// `--nav-config` read and checked, or the BARN Jackal defaults; `--tier` applied.
    pub fn nav(&self) -> Result<appl_nav::move_base::NavConfig> {
        let mut cfg = match &self.nav_config {
            Some(path) => load_nav_config(path)?,
            None => appl_nav::move_base::NavConfig::default(),
        };
        if let Some(tier) = self.tier {
            cfg.tier = tier.into();
        }
        Ok(cfg)
    }
}

/// Reads a `NavConfig` TOML file; missing fields keep the BARN Jackal defaults.
pub fn load_nav_config(path: &Path) -> Result<appl_nav::move_base::NavConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("navigation config {}", path.display()))
}

/// The files a learner is built from: shared by `train` and `teach`.
#[derive(Args, Clone, Debug, Default)]
pub struct LearnerFiles {
    /// A parameter library file (JSON list of {name, values} or TOML tables of key = value);
    /// default θ1…θ7.
    #[arg(long)]
    pub library: Option<PathBuf>,
    /// A TOML file overriding hyperparameters (the fields of the model card's `hyper`).
    #[arg(long)]
    pub hyper: Option<PathBuf>,
}

impl LearnerFiles {
    /// `--library` read and checked, or the paper's θ1…θ7.
    pub fn library(&self) -> Result<Vec<appl_nav::params::ParamSet>> {
        match &self.library {
            Some(p) => crate::train::load_library(p),
            None => Ok(appl_nav::params::ParamSet::library_all()),
        }
    }

    /// `defaults` with `--hyper`'s overrides, checked by `validate`.
    pub fn hyper<T: serde::Serialize + serde::de::DeserializeOwned>(
        &self,
        defaults: T,
        validate: impl Fn(&T) -> std::result::Result<(), String>,
    ) -> Result<T> {
        match &self.hyper {
            Some(p) => crate::train::load_hyper(defaults, p, validate),
            None => Ok(defaults),
        }
    }
}

fn parse_worlds(spec: &str) -> Result<Vec<World>> {
    let spec: WorldSpec = spec.parse()?;
    Ok(spec.load()?)
}

fn parse_one_world(spec: &str) -> Result<World> {
    let mut worlds = parse_worlds(spec)?;
    if worlds.len() != 1 {
        bail!("`{spec}` names {} worlds; this command takes exactly one", worlds.len());
    }
    Ok(worlds.remove(0))
}

/// The built-in main job: the quick profile of the simulated study (`appl reproduce`), into
/// `appl-results/reproduce-quick/`.
pub fn main_job() -> Result<()> {
    crate::reproduce::reproduce(&crate::reproduce::ReproduceArgs {
        profile: crate::reproduce::Profile::Quick,
        out: None,
        threads: None,
        levels: "2,3,5,10,inf".into(),
        bins: None,
        apple_budget: None,
        appli_budget: None,
        applr_budget: None,
        worlds: None,
        runs: None,
        seed: 0,
        train_tier: TierArg::Faithful,
        deploy: DeployArg::Sample,
        physics: PhysicsArg::Jackal,
        slurm: Default::default(),
    })
}

/// `appl params`: the parameter space as data.
pub fn params(json: bool) -> Result<()> {
    use appl_nav::params::{LIBRARY, PARAMS};
    if json {
        let library: Vec<_> = LIBRARY
            .iter()
            .enumerate()
            .map(|(k, (name, v))| serde_json::json!({ "set": format!("theta{}", k + 1), "name": name, "values": v }))
            .collect();
        println!("{}", serde_json::json!({ "parameters": PARAMS, "library": library }));
        return Ok(());
    }
    println!("{:<20} {:<14} {:>13} {:>15}  trades off", "parameter", "unit", "paper range", "ROS range");
    for p in &PARAMS {
        println!(
            "{:<20} {:<14} {:>6}–{:<6} {:>7}–{:<7}  {}",
            p.name, p.unit, p.min, p.max, p.hard_min, p.hard_max, p.doc
        );
    }
    println!("\n{:<8} {:<16} {}", "set", "name", PARAMS.iter().map(|p| p.name).collect::<Vec<_>>().join(" "));
    for (k, (name, v)) in LIBRARY.iter().enumerate() {
        let vals: Vec<String> = v.iter().map(|x| format!("{x}")).collect();
        println!("theta{:<3} {:<16} {}", k + 1, name, vals.join(" "));
    }
    Ok(())
}

#[derive(Args)]
pub struct SimulateArgs {
    /// World spec: barn:N, ca:SEED, or a .npy/.json file (one world).
    #[arg(long, default_value = "barn:0")]
    pub world: String,
    /// Seed of the run's noise streams.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Laser and actuation noise.
    #[arg(long, value_enum, default_value = "on")]
    pub noise: Switch,
    /// `jackal` (skid-steer) or `ideal` (unicycle) drive; the follower steers by the true pose.
    #[arg(long, value_enum, default_value = "jackal")]
    pub physics: PhysicsArg,
    /// Cruise speed of the reference path follower, m/s.
    #[arg(long, default_value_t = 0.5)]
    pub speed: f64,
    /// Drawing of the drive (.png or .svg).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Trajectory file (JSON) for `appl render --trace`.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Print the episode record as one JSON line instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs one episode with the reference path follower; returns its trace.
pub fn drive_follower(world: &World, cfg: SimConfig, seed: u64, speed: f64) -> Result<Trace> {
    if !(speed.is_finite() && speed > 0.0 && speed <= 2.0) {
        bail!("--speed is {speed}, expected a number in (0, 2] m/s");
    }
    let mut sim = Sim::new(cfg)?;
    let mut obs = sim.reset(world, seed);
    let follow = FollowConfig { speed, ..FollowConfig::default() };
    let mut follower = PathFollower::new(world, follow, &sim.config().laser);
    let mut trace = Trace { world: world.name.clone(), seed, method: "path-follower".into(), ..Trace::default() };
    trace.samples.push(TraceSample::from_observation(&obs, None));
    while !sim.status().is_done() {
        let step = sim.step(follower.command(&obs));
        obs = step.observation;
        trace.samples.push(TraceSample::from_observation(&obs, None));
    }
    trace.record = Some(sim.record());
    Ok(trace)
}

pub fn simulate(args: &SimulateArgs) -> Result<()> {
    let world = parse_one_world(&args.world)?;
    let trace = drive_follower(&world, sim_config(args.physics, args.noise), args.seed, args.speed)?;
    let record = trace.record.clone().expect("finished episode");
    if let Some(path) = &args.trace {
        write_atomic(path, &serde_json::to_vec(&trace)?)?;
    }
    if let Some(out) = &args.out {
        draw(&world, Some(&trace), out)?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&record)?);
    } else {
        let outcome = if record.success {
            "reached the goal"
        } else if record.collided {
            "collided"
        } else {
            "timed out"
        };
        println!(
            "{}: the Jackal {outcome} after {:.2} s (BARN clock), driving {:.2} m; BARN score {:.4} (OT {:.2} s)",
            record.world, record.time_s, record.path_length_m, record.nav_metric, record.optimal_time_s
        );
        if let Some(out) = &args.out {
            println!("drawing: {}", out.display());
        }
        if let Some(path) = &args.trace {
            println!("trace:   {}", path.display());
        }
    }
    Ok(())
}

fn draw(world: &World, trace: Option<&Trace>, out: &Path) -> Result<()> {
    let m = DifficultyMetrics::of_world(&world.grid, &world.path);
    let subtitle = format!(
        "difficulty (cells): closest obstacle {:.2} · visibility {:.2} · dispersion {:.2} · characteristic dimension {:.2} · tortuosity {:.3}",
        m.distance_to_closest_obstacle, m.average_visibility, m.dispersion, m.characteristic_dimension, m.tortuosity
    );
    let scene = Scene { world, trace, subtitle: Some(subtitle) };
    with_atomic(out, |tmp| render_to_file(&scene, tmp).map_err(Into::into))
}

#[derive(Subcommand)]
pub enum WorldsCommand {
    /// Print BARN's five difficulty metrics for each world.
    Stats {
        /// World spec(s), e.g. barn:test or ca:0..10.
        worlds: String,
        /// One JSON object per line.
        #[arg(long)]
        json: bool,
    },
    /// Write each world's grid and path as BARN-format .npy files (grid_<k>.npy, path_<k>.npy).
    Export {
        worlds: String,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(serde::Serialize)]
struct WorldStats<'a> {
    world: &'a str,
    cylinders: usize,
    occupied_fraction: f64,
    #[serde(flatten)]
    metrics: DifficultyMetrics,
}

pub fn worlds(cmd: WorldsCommand) -> Result<()> {
    match cmd {
        WorldsCommand::Stats { worlds, json } => {
            let spec: WorldSpec = worlds.parse()?;
            if !json {
                println!(
                    "{:<16} {:>9} {:>8} {:>10} {:>10} {:>10} {:>10} {:>10}",
                    "world", "cylinders", "fill", "closest", "visibility", "dispersion", "char.dim", "tortuosity"
                );
            }
            for source in &spec.sources {
                let w = source.load()?;
                let stats = WorldStats {
                    world: &w.name,
                    cylinders: w.obstacles.len(),
                    occupied_fraction: w.grid.occupied_fraction(),
                    metrics: DifficultyMetrics::of_world(&w.grid, &w.path),
                };
                if json {
                    println!("{}", serde_json::to_string(&stats)?);
                } else {
                    let m = &stats.metrics;
                    println!(
                        "{:<16} {:>9} {:>8.3} {:>10.3} {:>10.3} {:>10.3} {:>10.3} {:>10.3}",
                        stats.world,
                        stats.cylinders,
                        stats.occupied_fraction,
                        m.distance_to_closest_obstacle,
                        m.average_visibility,
                        m.dispersion,
                        m.characteristic_dimension,
                        m.tortuosity
                    );
                }
            }
            Ok(())
        }
        WorldsCommand::Export { worlds, out } => {
            let spec: WorldSpec = worlds.parse()?;
            for (k, source) in spec.sources.iter().enumerate() {
                let w = source.load()?;
                write_atomic(&out.join(format!("grid_{k}.npy")), &appl_world::npy::write_grid(&w.grid))?;
                write_atomic(&out.join(format!("path_{k}.npy")), &appl_world::npy::write_path(&w.path))?;
                println!("{} -> {}", w.name, out.join(format!("grid_{k}.npy")).display());
            }
            Ok(())
        }
    }
}

/// Parses `X,Y,YAW` (metres, metres, radians), all finite.
fn parse_pose(s: &str) -> Result<Pose2, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("`{s}` is not X,Y,YAW (three comma-separated numbers)"));
    }
    let mut v = [0.0; 3];
    for (k, (name, part)) in ["X", "Y", "YAW"].iter().zip(&parts).enumerate() {
        v[k] = part.parse::<f64>().map_err(|_| format!("{name} = `{part}` is not a number"))?;
        if !v[k].is_finite() {
            return Err(format!("{name} = `{part}` is not a finite number"));
        }
    }
    Ok(Pose2::new(v[0], v[1], v[2]))
}

#[derive(Args)]
pub struct ScanArgs {
    /// One world: barn:N, ca:SEED or a file.
    #[arg(long)]
    pub world: String,
    /// The laser's own pose X,Y,YAW in the world frame (m, m, rad).
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pub pose: Pose2,
    /// Range noise.
    #[arg(long, value_enum, default_value = "off")]
    pub noise: Switch,
    /// Seed for the range noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print JSON: {"angles": […], "ranges": […]} with null where nothing is hit within range.
    #[arg(long)]
    pub json: bool,
}

pub fn scan(args: &ScanArgs) -> Result<()> {
    let world = parse_one_world(&args.world)?;
    let cfg = sim_config(PhysicsArg::default(), args.noise).laser;
    let laser = appl_sim::Laser::new(cfg.clone());
    let mut rng = appl_world::seed::stream(args.seed, &[appl_world::seed::label("scan")]);
    let scan = laser.scan(&world.index(), &args.pose, 0.0, &mut rng);
    let ranges: Vec<Option<f32>> = scan.ranges.iter().map(|r| r.is_finite().then_some(*r)).collect();
    if args.json {
        let angles: Vec<f64> = (0..cfg.beams).map(|i| cfg.beam_angle(i)).collect();
        let out = serde_json::json!({
            "world": world.name,
            "pose": { "x": args.pose.x, "y": args.pose.y, "yaw": args.pose.yaw },
            "angle_min": cfg.min_angle,
            "angle_max": cfg.max_angle,
            "range_min": cfg.range_min,
            "range_max": cfg.range_max,
            "angles": angles,
            "ranges": ranges,
        });
        println!("{out}");
    } else {
        let hits: Vec<f32> = scan.ranges.iter().copied().filter(|r| r.is_finite()).collect();
        let min = hits.iter().copied().fold(f32::INFINITY, f32::min);
        println!("{} beams, {} returns, nearest {:.3} m (use --json for all ranges)", ranges.len(), hits.len(), min);
    }
    Ok(())
}

#[derive(Args)]
pub struct RenderArgs {
    /// One world: barn:N, ca:SEED or a file.
    #[arg(long)]
    pub world: String,
    /// A trace written by `appl simulate --trace` (later: `appl run --trace`).
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Output file, .png or .svg.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn render(args: &RenderArgs) -> Result<()> {
    let world = parse_one_world(&args.world)?;
    let trace = match &args.trace {
        Some(path) => {
            let bytes = std::fs::read(path).with_context(|| format!("cannot read trace {}", path.display()))?;
            let trace: Trace = serde_json::from_slice(&bytes)
                .with_context(|| format!("trace {} is not a valid trace file", path.display()))?;
            if trace.samples.iter().any(|s| !(s.x.is_finite() && s.y.is_finite() && s.yaw.is_finite())) {
                bail!("trace {}: a sample has a non-finite pose", path.display());
            }
            Some(trace)
        }
        None => None,
    };
    match args.out.extension().and_then(|e| e.to_str()) {
        Some("png" | "svg") => {}
        _ => bail!("--out {}: use a .png or .svg file name", args.out.display()),
    }
    draw(&world, trace.as_ref(), &args.out)?;
    println!("{}", args.out.display());
    Ok(())
}

/// The card of a teaching session's model, browser or robot: the session log's method, library,
/// seed, world and physics, APPLE's hyperparameters; callers set what differs.
pub fn session_card(header: &appl_teach::log::Header, hyper: appl_learn::train::Hyper) -> ModelCard {
    ModelCard {
        seed: header.seed,
        worlds: header.world.clone(),
        physics: header.physics,
        ..ModelCard::new(
            format!("{}-teach", header.method),
            header.method,
            header.library.clone(),
            MethodHyper::Apple(hyper),
            crate::code_version(),
        )
    }
}

/// What a new teaching session (`appl teach`, `appl ros teach`) learns with: its method (APPLE
/// only), feedback mode (default negative-only), library and hyperparameters (teaching's, with
/// `--hyper` on top; two feedback levels).
pub fn teaching_choices(
    method: &str,
    mode: Option<&str>,
    learner: &LearnerFiles,
) -> Result<(
    appl_learn::policy::Method,
    appl_teach::protocol::Mode,
    Vec<appl_nav::params::ParamSet>,
    appl_learn::train::Hyper,
)> {
    use appl_learn::policy::Method;
    let method: Method = method.parse().map_err(anyhow::Error::msg).context("--method")?;
    if !matches!(method, Method::Discrete | Method::Continuous) {
        bail!("--method {method}: teaching trains APPLE (apple-disc or apple-cont)");
    }
    let mode: appl_teach::protocol::Mode =
        mode.unwrap_or("negative-only").parse().map_err(anyhow::Error::msg).context("--mode")?;
    let library = learner.library()?;
    let hyper = learner.hyper(appl_teach::learner::teach_hyper(method), appl_learn::train::Hyper::validate)?;
    if let Some(p) = &learner.hyper
        && (hyper.method != method || hyper.levels != appl_learn::feedback::Levels::Discrete(2))
    {
        bail!("--hyper {}: method comes from --method, and teaching feedback has 2 levels", p.display());
    }
    Ok((method, mode, library, hyper))
}

/// A session continues (or is trained from) in the physics it was driven with.
pub fn same_session_physics(header: &appl_teach::log::Header, physics: PhysicsArg, dir: &Path) -> Result<()> {
    let physics = appl_sim::Physics::from(physics);
    if header.physics != physics {
        bail!(
            "{}: the session was driven with --physics {}, this run would use --physics {physics}; pass --physics {}",
            dir.display(),
            header.physics,
            header.physics
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_parsing_names_the_bad_component() {
        assert_eq!(parse_pose("1,-2.5,0.3").unwrap(), Pose2::new(1.0, -2.5, 0.3));
        assert!(parse_pose("1,2").unwrap_err().contains("X,Y,YAW"));
        assert!(parse_pose("1,nan,0").unwrap_err().contains("Y = `nan` is not a finite"));
        assert!(parse_pose("1,2,inf").unwrap_err().contains("YAW"));
        assert!(parse_pose("a,2,0").unwrap_err().contains("X = `a`"));
    }
}
