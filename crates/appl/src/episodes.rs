//! Episodes as every command drives them: the seed of a (world, run), what picks θ, one
//! episode's line and the summary of many.

use anyhow::{Context, Result, bail};
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Navigator, run_episode};
use appl_nav::params::ParamSet;
use appl_sim::{EpisodeRecord, Sim, SimConfig};
use appl_world::World;
use appl_world::seed::{derive, label};

/// One run's line.
#[derive(serde::Serialize)]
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
    fn initial(&self) -> &ParamSet {
        match self {
            Chooser::Fixed(p) => p,
            Chooser::Policy(l) => &l.library[0],
        }
    }

    /// Loads `--policy PATH`, continuous APPLE deployed in `mode`.
    pub fn load_policy(path: &std::path::Path, mode: appl_learn::policy::Deployment) -> Result<Chooser> {
        let loaded = appl_learn::checkpoint::load(path).with_context(|| format!("--policy {}", path.display()))?;
        Ok(Chooser::Policy(Box::new(loaded.deployed(mode))))
    }
}

/// Runs one episode, θ fixed or chosen by a learned policy.
pub fn run_one(
    world: &World,
    sim_cfg: &SimConfig,
    nav_cfg: &NavConfig,
    chooser: &Chooser,
    seed: u64,
    trace: bool,
) -> Result<(RunLine, Option<appl_sim::Trace>)> {
    let mut sim = Sim::new(sim_cfg.clone())?;
    let mut nav = Navigator::new(nav_cfg.clone(), chooser.initial(), &sim_cfg.laser)?;
    let mut choice_error = None;
    let out = match chooser {
        // Always traced: a failure's kind is read from its last 30 s.
        Chooser::Fixed(p) => run_episode(world, &mut sim, &mut nav, seed, &p.name, true, &mut |_| None)?,
        Chooser::Policy(l) => {
            // A sampling policy draws from its own stream of the run's seed: a run stays a
            // function of (world, run, seed), and the simulator's streams are untouched.
            let mut rng = appl_world::seed::stream(seed, &[label("deploy")]);
            run_episode(world, &mut sim, &mut nav, seed, &l.name, true, &mut |obs| match l.decide(obs, &mut rng) {
                Ok(theta) => Some(theta),
                Err(e) => {
                    choice_error.get_or_insert(e);
                    None
                }
            })?
        }
    };
    if let Some(e) = choice_error {
        bail!("policy {}: {e}", chooser.name());
    }
    let mb = &nav.move_base;
    let failure = out
        .trace
        .as_ref()
        .and_then(|t| appl_sim::FailureKind::of(&out.record, &t.samples))
        .map(appl_sim::FailureKind::name);
    let line = RunLine {
        method: chooser.name().to_string(),
        run: 0,
        record: out.record,
        plans: mb.plans_made,
        plan_failures: mb.plans_failed,
        plan_switches: mb.plan_switches,
        recoveries: mb.recoveries_run,
        goal_status: mb.goal_status(),
        deploy: match chooser {
            Chooser::Policy(l) if matches!(l.policy, appl_learn::policy::Policy::Continuous(_)) => Some(l.mode),
            _ => None,
        },
        physics: physics_name(sim_cfg),
        failure,
    };
    Ok((line, out.trace.filter(|_| trace)))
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
