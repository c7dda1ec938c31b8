//! Episodes as every appl command drives them: the seed of a (world, run), what picks θ, the
//! [`Episode`] step API (one 1 s parameter period at a time), one episode's line and the summary
//! of many. `appl run`, `appl reproduce`, `appl fidelity` and the Python package all drive
//! episodes through [`Episode`], so an episode is the same function of (world, run, seed, the θ
//! of each period, configuration) wherever it is driven.

use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Drive, NavObservation, Navigator, Planner};
use appl_nav::params::{ParamError, ParamSet};
use appl_sim::{EpisodeRecord, Sim, SimConfig, Status, Trace};
use appl_world::World;
use appl_world::seed::{derive, label};
use std::path::PathBuf;

/// Why an episode cannot be driven. Each names what was wrong.
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    #[error("simulator configuration: {0}")]
    Sim(#[from] appl_sim::ConfigError),
    #[error(transparent)]
    Params(#[from] ParamError),
    #[error("--policy {}", path.display())]
    LoadPolicy {
        path: PathBuf,
        #[source]
        source: appl_learn::checkpoint::CheckpointError,
    },
    #[error("policy {name}: {message}")]
    Policy { name: String, message: String },
    #[error("the episode has ended: reset it before stepping again")]
    Ended,
    #[error("the episode has not ended yet")]
    Running,
}

/// One run's line.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RunLine {
    pub method: String,
    pub run: u64,
    #[serde(flatten)]
    pub record: EpisodeRecord,
    pub plans: u64,
    pub plan_failures: u64,
    /// New global plans passing a known obstacle on the other side than the one before.
    pub plan_switches: u64,
    pub recoveries: u64,
    pub goal_status: appl_nav::move_base::GoalStatus,
    /// How continuous APPLE chose θ (only on its lines).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deploy: Option<appl_learn::policy::Deployment>,
    /// The simulator's physics (`jackal`, `ideal`, or `custom` for other model pairs); lines
    /// without it were driven before the Jackal physics existed, i.e. `ideal`.
    pub physics: &'static str,
    /// What a failed run was doing at the end (`appl_sim::FailureKind`: collision, spin, stalled,
    /// back-and-forth, slow); absent for successes and for lines from before it was recorded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<&'static str>,
}

/// What a run line's `physics` says for `cfg`.
pub fn physics_name(cfg: &SimConfig) -> &'static str {
    cfg.physics().map_or("custom", appl_sim::Physics::name)
}

/// The `physics` of a stored line (`ideal` if it predates the field).
pub fn stored_physics(line: &serde_json::Value) -> &str {
    line["physics"].as_str().unwrap_or("ideal")
}

/// The seed of run `run` in `world` (the same for every method).
pub fn run_seed(base: u64, world: &World, run: u64) -> u64 {
    derive(base, &[label(&world.name), run])
}

/// The name a status has in run lines and in the Python package.
pub fn status_name(status: Status) -> &'static str {
    match status {
        Status::Running => "running",
        Status::Success => "success",
        Status::Collision => "collision",
        Status::Timeout => "timeout",
    }
}

/// What picks θ during a run.
pub enum Chooser {
    /// One parameter set for the whole run.
    Fixed(ParamSet),
    /// A learned policy, asked at 1 Hz.
    Policy(Box<appl_learn::policy::Deployed>),
}

impl Chooser {
    pub fn name(&self) -> &str {
        match self {
            Chooser::Fixed(p) => &p.name,
            Chooser::Policy(l) => &l.name,
        }
    }

    /// θ before the first choice.
    pub fn initial(&self) -> &ParamSet {
        match self {
            Chooser::Fixed(p) => p,
            Chooser::Policy(l) => &l.library[0],
        }
    }

    /// Loads `--policy PATH`, continuous APPLE deployed in `mode`.
    pub fn load_policy(path: &std::path::Path, mode: appl_learn::policy::Deployment) -> Result<Chooser, EpisodeError> {
        let loaded = appl_learn::checkpoint::load(path)
            .map_err(|source| EpisodeError::LoadPolicy { path: path.to_path_buf(), source })?;
        Ok(Chooser::Policy(Box::new(loaded.deployed(mode))))
    }

    /// The `deploy` field of this chooser's lines.
    pub fn deployment(&self) -> Option<appl_learn::policy::Deployment> {
        match self {
            Chooser::Policy(l) if matches!(l.policy, appl_learn::policy::Policy::Continuous(_)) => Some(l.mode),
            _ => None,
        }
    }
}

/// The generator a sampling policy draws θ from in the run with `seed`: a stream of its own, so
/// a run stays a function of (world, run, seed) and the simulator's streams are untouched.
pub fn deploy_rng(seed: u64) -> appl_world::seed::StreamRng {
    appl_world::seed::stream(seed, &[label("deploy")])
}

/// One episode of the navigation stack in a world, advanced one parameter period (1 s, 20
/// controller periods) at a time. Between periods the caller may hand in a new θ, which the
/// stack adopts as dynamic_reconfigure would at the start of the next period.
pub struct Episode {
    sim: Sim,
    nav: Navigator,
    drive: Drive,
    method: String,
    physics: &'static str,
    periods: u64,
    /// Set once the episode has ended: its line and trace.
    end: Option<(RunLine, Trace)>,
}

impl Episode {
    /// A fresh simulator and stack in `world`, reset with `seed`, holding θ = `initial` until the
    /// first [`Episode::step`] with a θ. The episode is always traced (a failure's kind is read
    /// from its last 30 s).
    pub fn start(
        world: &World,
        sim_cfg: &SimConfig,
        nav_cfg: &NavConfig,
        initial: &ParamSet,
        seed: u64,
        method: &str,
    ) -> Result<Episode, EpisodeError> {
        let mut sim = Sim::new(sim_cfg.clone())?;
        let mut nav = Navigator::new(nav_cfg.clone(), initial, &sim_cfg.laser)?;
        let drive = Drive::start(world, &mut sim, &mut nav, seed, method, true);
        let mut ep = Episode {
            sim,
            nav,
            drive,
            method: method.to_string(),
            physics: physics_name(sim_cfg),
            periods: 0,
            end: None,
        };
        ep.check_end();
        Ok(ep)
    }

    /// What the parameter policy sees now (after the end: the last observation).
    pub fn observation(&self) -> NavObservation<'_> {
        self.drive.observation(&self.nav)
    }

    /// Runs one parameter period, first adopting `theta` if given (`None` keeps the θ in
    /// force). Returns whether the episode has ended. A θ outside the dynamic_reconfigure
    /// ranges is an error naming the field, and nothing is driven.
    pub fn step(&mut self, theta: Option<&ParamSet>) -> Result<bool, EpisodeError> {
        if self.end.is_some() {
            return Err(EpisodeError::Ended);
        }
        if let Some(theta) = theta {
            self.nav.set_params(theta)?;
        }
        self.drive.run_period(&mut self.sim, &mut self.nav);
        self.periods += 1;
        Ok(self.check_end())
    }

    fn check_end(&mut self) -> bool {
        if self.end.is_none() && self.sim.status().is_done() {
            let out = self.drive.clone().finish(&self.sim, &self.nav);
            let trace = out.trace.expect("episodes are traced");
            let failure = appl_sim::FailureKind::of(&out.record, &trace.samples).map(appl_sim::FailureKind::name);
            let mb = &self.nav.move_base;
            let line = RunLine {
                method: self.method.clone(),
                run: 0,
                record: out.record,
                plans: mb.plans_made,
                plan_failures: mb.plans_failed,
                plan_switches: mb.plan_switches,
                recoveries: mb.recoveries_run,
                goal_status: mb.goal_status(),
                deploy: None,
                physics: self.physics,
                failure,
            };
            self.end = Some((line, trace));
        }
        self.end.is_some()
    }

    /// Whether the episode has ended (success, collision or the time limit).
    pub fn is_done(&self) -> bool {
        self.end.is_some()
    }

    /// The simulator's status.
    pub fn status(&self) -> Status {
        self.sim.status()
    }

    /// Parameter periods driven so far.
    pub fn periods(&self) -> u64 {
        self.periods
    }

    /// The simulator (true pose, time, …).
    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    /// The navigation stack (θ in force, plan, counters, …).
    pub fn navigator(&self) -> &Navigator {
        &self.nav
    }

    /// The latest simulator observation (odometry estimate, scan).
    pub fn latest(&self) -> &appl_sim::Observation {
        self.drive.latest()
    }

    /// The global plan the stack follows now, in world coordinates (x, y).
    pub fn plan_world(&self) -> Vec<[f64; 2]> {
        self.nav.move_base.latest_plan().iter().map(|p| self.nav.to_world([p[0], p[1]])).collect()
    }

    /// The episode's line (with `run` 0 and no `deploy`: the caller knows them), once ended.
    pub fn line(&self) -> Option<&RunLine> {
        self.end.as_ref().map(|(l, _)| l)
    }

    /// The line and the trace, once ended.
    pub fn finish(self) -> Result<(RunLine, Trace), EpisodeError> {
        self.end.ok_or(EpisodeError::Running)
    }
}

/// Runs one episode, θ fixed or chosen by a learned policy at the start of every period.
pub fn run_one(
    world: &World,
    sim_cfg: &SimConfig,
    nav_cfg: &NavConfig,
    chooser: &Chooser,
    seed: u64,
    trace: bool,
) -> Result<(RunLine, Option<Trace>), EpisodeError> {
    let mut ep = Episode::start(world, sim_cfg, nav_cfg, chooser.initial(), seed, chooser.name())?;
    match chooser {
        Chooser::Fixed(_) => {
            while !ep.is_done() {
                ep.step(None)?;
            }
        }
        Chooser::Policy(l) => {
            let mut rng = deploy_rng(seed);
            while !ep.is_done() {
                let theta = l
                    .decide(&ep.observation(), &mut rng)
                    .map_err(|e| EpisodeError::Policy { name: l.name.clone(), message: e.to_string() })?;
                ep.step(Some(&theta))?;
            }
        }
    }
    let (mut line, t) = ep.finish()?;
    line.deploy = chooser.deployment();
    Ok((line, Some(t).filter(|_| trace)))
}

#[derive(serde::Serialize, Default, Clone, Debug)]
pub struct Summary {
    pub method: String,
    pub runs: usize,
    pub success_rate: f64,
    pub collision_rate: f64,
    pub timeout_rate: f64,
    /// Mean traversal time over successful runs, s.
    pub mean_time_success_s: f64,
    /// Mean traversal time with failures counted at the time limit (100 s), s.
    pub mean_time_fail_as_limit_s: f64,
    pub mean_nav_metric: f64,
}

pub fn summarize(method: &str, lines: &[RunLine]) -> Summary {
    summarize_records(method, lines.iter().map(|l| &l.record))
}

/// The aggregate of any episode records (failures count at the 100 s limit in the mean time).
pub fn summarize_records<'a>(method: &str, records: impl Iterator<Item = &'a EpisodeRecord>) -> Summary {
    let records: Vec<&EpisodeRecord> = records.collect();
    let n = records.len().max(1) as f64;
    let ok: Vec<&&EpisodeRecord> = records.iter().filter(|r| r.success).collect();
    Summary {
        method: method.to_string(),
        runs: records.len(),
        success_rate: ok.len() as f64 / n,
        collision_rate: records.iter().filter(|r| r.collided).count() as f64 / n,
        timeout_rate: records.iter().filter(|r| r.timeout).count() as f64 / n,
        mean_time_success_s: ok.iter().map(|r| r.time_s).sum::<f64>() / ok.len().max(1) as f64,
        mean_time_fail_as_limit_s: records.iter().map(|r| if r.success { r.time_s } else { 100.0 }).sum::<f64>() / n,
        mean_nav_metric: records.iter().map(|r| r.nav_metric).sum::<f64>() / n,
    }
}
