//! `appl run`: drive the navigation stack with a fixed parameter set over worlds × runs, in
//! parallel, with results identical to a single-threaded run.

use crate::files::write_atomic;
use anyhow::{Context, Result, bail};
use appl_nav::move_base::NavConfig;
use appl_nav::navigator::{Navigator, run_episode};
use appl_nav::params::ParamSet;
use appl_sim::{EpisodeRecord, Sim, SimConfig};
use appl_world::World;
use appl_world::seed::{derive, label};
use appl_world::spec::WorldSpec;
use clap::Args;
use rayon::prelude::*;
use std::path::PathBuf;

#[derive(Args)]
pub struct RunArgs {
    /// World spec(s), e.g. barn:test, barn:0..10, ca:0..5.
    #[arg(long, default_value = "barn:test")]
    pub world: String,
    /// Parameter set: default, theta1..theta7, a library name, key=value,… or a .toml/.json file.
    #[arg(long, default_value = "default", conflicts_with = "policy")]
    pub params: String,
    /// Drive with a learned parameter policy instead (a model directory or its model.json),
    /// re-choosing θ at 1 Hz without exploration.
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Runs per world.
    #[arg(long, default_value_t = 1)]
    pub runs: u64,
    /// Index of each world's first run: runs K … K + runs − 1. Seeds are per (world, run), so
    /// `--first-run 9 --runs 1` replays run 9 of a pass alone (e.g. to `--trace` it).
    #[arg(long, default_value_t = 0)]
    pub first_run: u64,
    /// Base seed; run r in world w uses a seed derived from (seed, w, r).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print one JSON line per run, then a summary line.
    #[arg(long)]
    pub json: bool,
    /// Also write the BARN harness's per-run lines: `world success collided timeout time nav_metric`.
    #[arg(long)]
    pub barn_out: Option<PathBuf>,
    /// Write the trajectory of the (single) run for `appl render --trace`.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    #[command(flatten)]
    pub stack: crate::commands::StackArgs,
}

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

    /// Loads `--policy PATH`.
    pub fn load_policy(path: &std::path::Path) -> Result<Chooser> {
        let loaded = appl_learn::checkpoint::load(path).with_context(|| format!("--policy {}", path.display()))?;
        Ok(Chooser::Policy(Box::new(loaded.deployed())))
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
        Chooser::Fixed(p) => run_episode(world, &mut sim, &mut nav, seed, &p.name, trace, &mut |_| None)?,
        Chooser::Policy(l) => {
            run_episode(world, &mut sim, &mut nav, seed, &l.name, trace, &mut |obs| match l.decide(obs) {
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
    let line = RunLine {
        method: chooser.name().to_string(),
        run: 0,
        record: out.record,
        plans: mb.plans_made,
        plan_failures: mb.plans_failed,
        plan_switches: mb.plan_switches,
        recoveries: mb.recoveries_run,
        goal_status: mb.goal_status(),
    };
    Ok((line, out.trace))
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

pub fn run(args: &RunArgs) -> Result<()> {
    let spec: WorldSpec = args.world.parse()?;
    let worlds = spec.load()?;
    let chooser = match &args.policy {
        Some(path) => Chooser::load_policy(path)?,
        None => Chooser::Fixed(ParamSet::parse(&args.params).with_context(|| format!("--params {}", args.params))?),
    };
    if args.runs == 0 {
        bail!("--runs must be at least 1");
    }
    let last_run = args.first_run.checked_add(args.runs).context("--first-run + --runs overflows")?;
    let jobs: Vec<(usize, u64)> =
        (0..worlds.len()).flat_map(|w| (args.first_run..last_run).map(move |r| (w, r))).collect();
    if args.trace.is_some() && jobs.len() != 1 {
        bail!(
            "--trace records one run: give one world and --runs 1, with --first-run K for run K (got {} runs)",
            jobs.len()
        );
    }
    let sim_cfg = args.stack.sim();
    let nav_cfg = args.stack.nav()?;
    let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if threads == 0 {
        bail!("--threads must be at least 1");
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let want_trace = args.trace.is_some();
    // Workers take jobs roughly in order; lines are printed in job order as soon as each is ready,
    // so output streams and is identical for every thread count.
    let (tx, rx) = std::sync::mpsc::channel::<(usize, Result<(RunLine, Option<appl_sim::Trace>)>)>();
    let mut lines: Vec<RunLine> = Vec::with_capacity(jobs.len());
    let mut trace = None;
    let mut failure = None;
    std::thread::scope(|scope| -> Result<()> {
        let jobs = &jobs;
        let (worlds, sim_cfg, nav_cfg, chooser) = (&worlds, &sim_cfg, &nav_cfg, &chooser);
        scope.spawn(move || {
            pool.install(|| {
                jobs.iter().enumerate().par_bridge().for_each_with(tx, |tx, (i, &(w, r))| {
                    let world = &worlds[w];
                    let result = run_one(world, sim_cfg, nav_cfg, chooser, run_seed(args.seed, world, r), want_trace)
                        .map(|(mut line, t)| {
                            line.run = r;
                            (line, t)
                        });
                    let _ = tx.send((i, result));
                })
            })
        });
        let mut pending = std::collections::BTreeMap::new();
        let mut next = 0;
        for (i, result) in rx {
            pending.insert(i, result);
            while let Some(result) = pending.remove(&next) {
                next += 1;
                match result {
                    Ok((line, t)) => {
                        if args.json {
                            println!("{}", serde_json::to_string(&line)?);
                        } else {
                            let l = &line;
                            let outcome = l.record.outcome();
                            println!(
                                "{:<10} run {:>2}  {:<9} {:>6.2} s  {:>5.2} m  score {:.4}",
                                l.record.world,
                                l.run,
                                outcome,
                                l.record.time_s,
                                l.record.path_length_m,
                                l.record.nav_metric
                            );
                        }
                        trace = trace.take().or(t);
                        lines.push(line);
                    }
                    Err(e) => {
                        failure.get_or_insert(e);
                    }
                }
            }
        }
        Ok(())
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    let summary = summarize(chooser.name(), &lines);
    if args.json {
        println!("{}", serde_json::to_string(&serde_json::json!({ "summary": summary }))?);
    } else {
        let mean_time = if summary.success_rate > 0.0 {
            format!("{:.2} s", summary.mean_time_success_s)
        } else {
            "n/a (no successes)".into()
        };
        println!(
            "{}: {} runs, success {:.1}%, collision {:.1}%, timeout {:.1}%, mean time (successes) {mean_time}, mean score {:.4}",
            summary.method,
            summary.runs,
            100.0 * summary.success_rate,
            100.0 * summary.collision_rate,
            100.0 * summary.timeout_rate,
            summary.mean_nav_metric
        );
    }
    if let Some(path) = &args.barn_out {
        let mut text = String::new();
        for l in &lines {
            let world = l.record.world.strip_prefix("barn:").unwrap_or(&l.record.world);
            text += &format!(
                "{} {} {} {} {:.4} {:.4}\n",
                world,
                l.record.success as u8,
                l.record.collided as u8,
                l.record.timeout as u8,
                l.record.time_s,
                l.record.nav_metric
            );
        }
        write_atomic(path, text.as_bytes())?;
    }
    if let (Some(path), Some(trace)) = (&args.trace, trace) {
        write_atomic(path, &serde_json::to_vec(&trace)?)?;
    }
    Ok(())
}
