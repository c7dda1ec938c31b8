//! `appl run`: drive the navigation stack with a fixed parameter set over worlds × runs, in
//! parallel, with results identical to a single-threaded run.

use crate::episodes::{Chooser, RunLine, run_one, run_seed, summarize};
use crate::files::write_atomic;
use anyhow::{Context, Result, bail};
use appl_nav::params::ParamSet;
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
    /// How a continuous APPLE policy picks θ: `mean` (deterministic, the default for driving)
    /// or `sample` (θ ∼ π, as the paper deploys; drawn from a stream of the run's seed).
    /// Discrete APPLE and the baselines act the same either way.
    #[arg(long, value_enum, default_value = "mean", requires = "policy")]
    pub deploy: crate::commands::DeployArg,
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

pub fn run(args: &RunArgs) -> Result<()> {
    let spec: WorldSpec = args.world.parse()?;
    let worlds = spec.load()?;
    let chooser = match &args.policy {
        Some(path) => Chooser::load_policy(path, args.deploy.into())?,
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
                        .map_err(anyhow::Error::from)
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
