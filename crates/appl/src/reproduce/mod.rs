//! `appl reproduce`: the paper's simulated study in one command. Trains APPLE (disc. and cont.)
//! at every feedback resolution and the baselines APPLI and APPLR on the training worlds, runs
//! every method and Default on the test worlds with the same seeds per (world, run), compares
//! them world by world (Welch t-tests, failures at the time limit) and writes runs.jsonl,
//! summary.json, figure3.png/.svg and report.md.
//!
//! Resumable: a model whose checkpoint has its budget is not retrained, a partly trained one
//! continues from its checkpoint, and runs already in runs.jsonl are not run again. Every file
//! but runs.jsonl is written atomically; runs.jsonl is appended one whole line per run, and a
//! line cut short by an interruption is removed on the next start.

mod slurm;

use crate::episodes::{Chooser, RunLine, Summary, run_one, run_seed};
use crate::files::{with_atomic, write_atomic};
use crate::train::TrainArgs;
use anyhow::{Context, Result, bail};
use appl_learn::checkpoint;
use appl_nav::move_base::NavConfig;
use appl_nav::params::ParamSet;
use appl_sim::EpisodeRecord;
use appl_study::claims::{self, ClaimCheck, ClaimVerdict};
use appl_study::compare::{Comparison, RunTime, compare};
use appl_world::World;
use appl_world::spec::WorldSpec;
use clap::{Args, ValueEnum};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use slurm::{Shard, Stage};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// A smoke run of the whole study in under 15 minutes on 2 cores: small budgets, 8 test
    /// worlds × 2 runs.
    Quick,
    /// The paper's budgets: 2.5 M feedback signals per APPLE model, 50 test worlds × 20 runs.
    Paper,
}

#[derive(Args)]
pub struct ReproduceArgs {
    #[arg(long, value_enum, default_value = "quick")]
    pub profile: Profile,
    /// Output directory (default appl-results/reproduce-PROFILE).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Threads for training collectors and for the runs (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Feedback resolutions, comma-separated.
    #[arg(long, default_value = "2,3,5,10,inf")]
    pub levels: String,
    /// Feedback bins of every APPLE model, as `appl train --bins` takes them: `equal` (the
    /// default), `equal-top`, `quantile` or explicit edges (`0,0.3,0.6,2`).
    #[arg(long)]
    pub bins: Option<String>,
    /// Override the profile's feedback budget of each APPLE model.
    #[arg(long)]
    pub apple_budget: Option<u64>,
    /// Override the profile's labelled-scan budget of APPLI.
    #[arg(long)]
    pub appli_budget: Option<u64>,
    /// Override the profile's environment-step budget of APPLR.
    #[arg(long)]
    pub applr_budget: Option<u64>,
    /// Override the profile's test worlds (a world spec).
    #[arg(long)]
    pub worlds: Option<String>,
    /// Override the profile's runs per test world.
    #[arg(long)]
    pub runs: Option<u64>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Navigation tier the models train in (`appl fidelity` says whether `fast` drives like
    /// `faithful`); every test run is faithful.
    #[arg(long, value_enum, default_value = "faithful")]
    pub train_tier: crate::commands::TierArg,
    /// How continuous APPLE picks θ in the test runs: `sample` (θ ∼ π, the paper's) or `mean`.
    #[arg(long, value_enum, default_value = "sample")]
    pub deploy: crate::commands::DeployArg,
    /// The simulator's physics for training and test runs: `jackal` (skid-steer, the stack reads
    /// the EKF estimate) or `ideal` (unicycle, true pose: the studies before issue 22).
    #[arg(long, value_enum, default_value = "jackal")]
    pub physics: crate::commands::PhysicsArg,
    #[command(flatten)]
    pub slurm: slurm::SlurmArgs,
}

/// Everything the study depends on (saved in summary.json).
#[derive(Clone, Debug, Serialize)]
pub struct Plan {
    pub profile: Profile,
    pub levels: Vec<String>,
    /// `--bins` for every APPLE model (`None`: the hyperparameters' default, equal bins).
    pub bins: Option<String>,
    pub apple_budget: u64,
    pub appli_budget: u64,
    pub applr_budget: u64,
    pub train_worlds: String,
    pub test_worlds: String,
    pub runs: u64,
    pub seed: u64,
    pub threads: usize,
    pub time_limit_s: f64,
    pub alpha: f64,
    pub train_tier: &'static str,
    /// Continuous APPLE's deployment mode in the test runs.
    pub deploy: &'static str,
    /// The simulator's physics (`--physics`).
    pub physics: &'static str,
}

impl Plan {
    fn new(args: &ReproduceArgs) -> Result<Plan> {
        let threads = match args.slurm.slurm {
            // Training's result depends on its thread count, so it is fixed when submitting.
            true => args.slurm.cpus(args.threads)?,
            false => args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        };
        if threads == 0 {
            bail!("--threads must be at least 1");
        }
        let levels: Vec<String> = args.levels.split(',').map(|s| s.trim().to_string()).collect();
        for l in &levels {
            l.parse::<appl_learn::feedback::Levels>().map_err(anyhow::Error::msg).context("--levels")?;
        }
        if let Some(spec) = &args.worlds {
            let worlds = spec.parse::<WorldSpec>().context("--worlds")?.load().context("--worlds")?;
            let names: BTreeSet<&str> = worlds.iter().map(|w| w.name.as_str()).collect();
            if names.len() != worlds.len() {
                bail!("--worlds {spec}: a world is listed twice");
            }
        }
        if let Some(b) = &args.bins {
            b.parse::<appl_learn::feedback::BinsChoice>().map_err(anyhow::Error::msg).context("--bins")?;
        }
        if levels.iter().collect::<BTreeSet<_>>().len() != levels.len() {
            bail!("--levels {}: a resolution is listed twice", args.levels);
        }
        let (apple, appli, applr, worlds, runs) = match args.profile {
            // Every seventh of the 50 test worlds (barn::TEST_WORLDS[0, 7, …, 49]). Until
            // 2026-12-16 this was barn:250, 256, …, 292, seven of them training worlds.
            Profile::Quick => {
                (1_000, 1_000, 2_500, "barn:0,barn:47,barn:88,barn:129,barn:168,barn:214,barn:256,barn:294", 2)
            }
            Profile::Paper => (2_500_000, 15_000, 2_500_000, "barn:test", 20),
        };
        let plan = Plan {
            profile: args.profile,
            levels,
            bins: args.bins.clone(),
            apple_budget: args.apple_budget.unwrap_or(apple),
            appli_budget: args.appli_budget.unwrap_or(appli),
            applr_budget: args.applr_budget.unwrap_or(applr),
            train_worlds: "barn:train".into(),
            test_worlds: args.worlds.clone().unwrap_or_else(|| worlds.to_string()),
            runs: args.runs.unwrap_or(runs),
            seed: args.seed,
            threads,
            time_limit_s: 100.0,
            alpha: 0.05,
            train_tier: appl_nav::move_base::Tier::from(args.train_tier).name(),
            deploy: appl_learn::policy::Deployment::from(args.deploy).name(),
            physics: appl_sim::Physics::from(args.physics).name(),
        };
        for (name, v) in [
            ("--apple-budget", plan.apple_budget),
            ("--appli-budget", plan.appli_budget),
            ("--applr-budget", plan.applr_budget),
            ("--runs", plan.runs),
        ] {
            if v == 0 {
                bail!("{name} must be at least 1");
            }
        }
        Ok(plan)
    }

    fn profile_name(&self) -> &'static str {
        match self.profile {
            Profile::Quick => "quick",
            Profile::Paper => "paper",
        }
    }

    /// The models to train: (name, --method, --levels, budget).
    fn models(&self) -> Vec<(String, &'static str, String, u64)> {
        let mut m = Vec::new();
        for l in &self.levels {
            m.push((claims::disc(l), "apple-disc", l.clone(), self.apple_budget));
            m.push((claims::cont(l), "apple-cont", l.clone(), self.apple_budget));
        }
        m.push(("appli".into(), "appli", "3".into(), self.appli_budget));
        m.push(("applr".into(), "applr", "3".into(), self.applr_budget));
        m
    }
}

/// One model's training, for the report.
#[derive(Clone, Debug, Serialize)]
pub struct Trained {
    pub name: String,
    pub budget: u64,
    pub progress: u64,
    pub episodes: u64,
    pub wall_s: f64,
    /// Trained (or continued) by this invocation, rather than found finished.
    pub trained_now: bool,
    /// APPLE's feedback bin scheme and its edges, from the card (None for the baselines).
    pub bin_scheme: Option<String>,
    pub bins: Option<String>,
}

pub fn reproduce(args: &ReproduceArgs) -> Result<()> {
    let stage = args.slurm.stage()?;
    let plan = Plan::new(args)?;
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| crate::default_results_dir().join(format!("reproduce-{}", plan.profile_name())));
    if args.slurm.slurm {
        return slurm::submit(args, &plan, &dir);
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let study = Study { args, plan: &plan, dir: &dir };
    match stage {
        Stage::All => study.everything(),
        Stage::Train(name) => {
            let models = plan.models();
            let i = models
                .iter()
                .position(|m| m.0 == name)
                .with_context(|| format!("--slurm-stage train:{name}: this plan has no model {name}"))?;
            study.train_model(i, &models)?;
            Ok(())
        }
        Stage::Shard(shard) => {
            // Its own file (this task alone writes it, so a partial line is cut), runs.jsonl, and
            // the shards of submissions with another shard count, read-only; this submission's
            // other shards hold other jobs by construction (and may be mid-write).
            let file = shard.file(&dir);
            let mut done = read_runs(&file, &plan, Partial::Cut)?;
            done.extend(read_runs(&dir.join("runs.jsonl"), &plan, Partial::Ignore)?);
            let same_count = format!("-of-{}.jsonl", shard.of);
            for f in shard_files(&dir)? {
                if !f.to_string_lossy().ends_with(&same_count) {
                    done.extend(read_runs(&f, &plan, Partial::Ignore)?);
                }
            }
            study.test_runs(&mut done, Some(shard), &file)?;
            Ok(())
        }
    }
}

/// One study directory and the plan it follows.
struct Study<'a> {
    args: &'a ReproduceArgs,
    plan: &'a Plan,
    dir: &'a Path,
}

/// Canonical order of a study's test jobs (method, world, run); a Slurm shard holds every
/// job whose index in it is its number modulo the shard count.
fn jobs(methods: usize, worlds: usize, runs: u64) -> impl Iterator<Item = (usize, usize, u64)> {
    (0..methods).flat_map(move |m| (0..worlds).flat_map(move |w| (0..runs).map(move |r| (m, w, r))))
}

impl Study<'_> {
    /// The whole study, as `appl reproduce` without `--slurm` runs it: train what is not
    /// trained, merge finished Slurm shards, run what is not run, then test, draw and report.
    fn everything(&self) -> Result<()> {
        let (plan, dir) = (self.plan, self.dir);
        let started = Instant::now();
        println!(
            "reproducing the simulated study ({} profile) in {}: {} APPLE models × {} feedback, APPLI {} scans, APPLR {} steps, {} test runs per method",
            plan.profile_name(),
            dir.display(),
            2 * plan.levels.len(),
            plan.apple_budget,
            plan.appli_budget,
            plan.applr_budget,
            plan.runs * plan.test_worlds.parse::<WorldSpec>()?.load()?.len() as u64
        );

        // Stage 1: models.
        let models = plan.models();
        let trained = (0..models.len()).map(|i| self.train_model(i, &models)).collect::<Result<Vec<_>>>()?;

        // Stage 2: runs.
        let runs_file = dir.join("runs.jsonl");
        merge_shards(dir, plan)?;
        let mut done = read_runs(&runs_file, plan, Partial::Cut)?;
        let runs_started = Instant::now();
        self.test_runs(&mut done, None, &runs_file)?;
        let runs_wall_s = runs_started.elapsed().as_secs_f64();
        self.conclude(&trained, &done, started, runs_wall_s)
    }

    /// Trains model `i` of `models` to its budget unless its checkpoint has it already.
    fn train_model(&self, i: usize, models: &[(String, &'static str, String, u64)]) -> Result<Trained> {
        let (plan, args) = (self.plan, self.args);
        let (name, method, levels, budget) = &models[i];
        let out = self.dir.join("models").join(name);
        let card_file = out.join("model.json");
        let done = card_file.exists().then(|| checkpoint::load(&card_file)).transpose()?;
        if let Some(l) = &done {
            crate::train::same_physics(&l.card, args.physics).with_context(|| format!("model {name}"))?;
            crate::train::same_bins(plan.bins.as_deref(), &l.card).with_context(|| format!("model {name}"))?;
        }
        if let Some(l) = &done
            && l.card.progress.feedback >= *budget
        {
            println!(
                "[{}/{}] {name}: trained ({} of {budget}), skipping",
                i + 1,
                models.len(),
                l.card.progress.feedback
            );
            return Ok(trained_of(name, *budget, l, false));
        }
        println!(
            "[{}/{}] {name}: training to {budget}{}",
            i + 1,
            models.len(),
            if done.is_some() { " (continuing its checkpoint)" } else { "" }
        );
        let train_args = TrainArgs {
            method: method.to_string(),
            levels: levels.clone(),
            // The baselines have no feedback levels to bin.
            bins: plan.bins.clone().filter(|_| method.starts_with("apple")),
            feedback: Some(*budget),
            seed: plan.seed,
            out: Some(out.clone()),
            world: plan.train_worlds.clone(),
            learner: Default::default(),
            threads: Some(plan.threads),
            resume: done.is_some(),
            checkpoint_every: None,
            stack: crate::commands::StackArgs {
                tier: Some(args.train_tier),
                physics: args.physics,
                ..Default::default()
            },
            quiet: false,
            from_samples: None,
            from_session: None,
            from_rosbag: None,
            config: None,
            mode: None,
            params: None,
            updates: None,
        };
        crate::train::train(&train_args).with_context(|| format!("training {name}"))?;
        let l = checkpoint::load(&card_file)?;
        Ok(trained_of(name, *budget, &l, true))
    }

    /// Runs the test jobs missing from `done` — all of them, or those of one Slurm shard —
    /// appending one whole line per run to `out` and recording it in `done`.
    fn test_runs(&self, done: &mut Runs, shard: Option<Shard>, out: &Path) -> Result<()> {
        let (plan, args) = (self.plan, self.args);
        let models = plan.models();
        let worlds = plan.test_worlds.parse::<WorldSpec>()?.load()?;
        let mut methods: Vec<(String, Chooser)> = vec![("theta1".into(), Chooser::Fixed(ParamSet::default_dwa()))];
        for (name, _, _, budget) in &models {
            let dir = self.dir.join("models").join(name);
            if shard.is_some() {
                // A shard runs after the training jobs: a short model means one of them failed.
                let card = checkpoint::load(&dir.join("model.json")).with_context(|| format!("model {name}"))?.card;
                if card.progress.feedback < *budget {
                    bail!(
                        "model {name} has {} of its {budget}: its training job has not finished",
                        card.progress.feedback
                    );
                }
            }
            methods.push((name.clone(), Chooser::load_policy(&dir, args.deploy.into())?));
        }
        let sim = crate::commands::sim_config(args.physics, crate::commands::Switch::On);
        let nav = NavConfig::default();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(plan.threads).build()?;
        // One pass over every method's missing runs, so no core idles between methods.
        let mine: Vec<(usize, usize, u64)> = jobs(methods.len(), worlds.len(), plan.runs)
            .enumerate()
            .filter(|(k, _)| shard.is_none_or(|s| s.holds(*k)))
            .map(|(_, j)| j)
            .collect();
        let todo: Vec<(usize, usize, u64)> = mine
            .iter()
            .copied()
            .filter(|&(m, w, r)| !done.contains_key(&(methods[m].0.clone(), worlds[w].name.clone(), r)))
            .collect();
        let scope = match shard {
            Some(s) => format!(
                "shard {} of {} ({} of the {} jobs)",
                s.index,
                s.of,
                mine.len(),
                (methods.len() * worlds.len()) as u64 * plan.runs
            ),
            None => format!("{} methods × {} worlds × {} runs", methods.len(), worlds.len(), plan.runs),
        };
        if todo.is_empty() {
            println!("runs: all {} done, skipping ({scope})", mine.len());
            return Ok(());
        }
        println!("runs: {} to do of {} ({scope})", todo.len(), mine.len());
        if let Some(parent) = out.parent() {
            std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
        }
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(out)
            .with_context(|| format!("cannot open {}", out.display()))?;
        let bar = crate::train::progress_bar(false, todo.len() as u64, "runs");
        let (tx, rx) = std::sync::mpsc::channel::<Result<RunLine>>();
        let mut failure = None;
        std::thread::scope(|scope| {
            let (todo, worlds, sim, nav, pool, methods) = (&todo, &worlds, &sim, &nav, &pool, &methods);
            scope.spawn(move || {
                pool.install(|| {
                    todo.par_iter().for_each_with(tx, |tx, &(m, w, r)| {
                        let world: &World = &worlds[w];
                        let line = run_one(world, sim, nav, &methods[m].1, run_seed(plan.seed, world, r), false)
                            .map(|(mut l, _)| {
                                l.run = r;
                                l
                            })
                            .with_context(|| format!("a run of {}", methods[m].0));
                        let _ = tx.send(line);
                    })
                })
            });
            for line in rx {
                // After a failed write nothing more is appended: the cut-off line stays the
                // file's last, which the next reader removes.
                if failure.is_some() {
                    continue;
                }
                match line.and_then(|l| {
                    let text = serde_json::to_string(&l)?;
                    file.write_all(format!("{text}\n").as_bytes())?;
                    Ok(l)
                }) {
                    Ok(l) => {
                        bar.inc(1);
                        bar.set_message(format!("{} {} run {}", l.method, l.record.world, l.run));
                        let stored = StoredRun { record: l.record.clone(), plan_switches: Some(l.plan_switches) };
                        done.insert((l.method.clone(), l.record.world.clone(), l.run), stored);
                    }
                    Err(e) => {
                        failure.get_or_insert(e);
                    }
                }
            }
        });
        bar.finish();
        if let Some(e) = failure {
            return Err(e);
        }
        // Network filesystems may report a failed write only here.
        file.sync_data().with_context(|| format!("cannot write {}", out.display()))
    }

    /// Stage 3: statistics, figure, report.
    fn conclude(&self, trained: &[Trained], done: &Runs, started: Instant, runs_wall_s: f64) -> Result<()> {
        let (plan, dir) = (self.plan, self.dir);
        let worlds = plan.test_worlds.parse::<WorldSpec>()?.load()?;
        let methods: Vec<String> =
            std::iter::once("theta1".to_string()).chain(plan.models().into_iter().map(|m| m.0)).collect();
        let wanted: BTreeSet<String> = worlds.iter().map(|w| w.name.clone()).collect();
        let by_method = |m: &str| -> Vec<RunTime> {
            done.iter()
                .filter(|((method, world, r), _)| method == m && wanted.contains(world) && *r < plan.runs)
                .map(|((_, world, _), v)| RunTime {
                    world: world.clone(),
                    success: v.record.success,
                    time_s: v.record.time_s,
                })
                .collect()
        };
        let mut comparisons: BTreeMap<(String, String), Comparison> = BTreeMap::new();
        for (a, b) in claims::pairs(&plan.levels) {
            let c =
                compare(&by_method(&a), &by_method(&b), plan.time_limit_s, plan.alpha).map_err(anyhow::Error::msg)?;
            comparisons.insert((a, b), c);
        }
        let get = |a: &str, b: &str| {
            comparisons.get(&(a.to_string(), b.to_string())).cloned().filter(|c| !c.worlds.is_empty())
        };
        let switches = |m: &str, w: &str| mean_switches(done, m, |x| x == w, plan.runs);
        let checks = claims::check(&plan.levels, &get, &switches);
        let summaries: Vec<Summary> = methods.iter().map(|m| summary_of(m, done, &wanted, plan.runs)).collect();
        let switches_per_run: Vec<Option<f64>> =
            methods.iter().map(|m| mean_switches(done, m, |w| wanted.contains(w), plan.runs)).collect();
        let figure = fig3(plan, &get);
        for ext in ["png", "svg"] {
            let path = dir.join(format!("figure3.{ext}"));
            with_atomic(&path, |tmp| appl_render::bars_to_file(&figure, tmp).map_err(Into::into))?;
        }
        let wall_s = started.elapsed().as_secs_f64();
        let summary = serde_json::json!({
            "plan": plan,
            "models": trained,
            "methods": summaries,
            "runs_wall_s_this_invocation": runs_wall_s,
            "comparisons": comparisons.iter().map(|((a, b), c)| serde_json::json!({"method": a, "baseline": b, "better": c.better, "worse": c.worse, "worlds": c.worlds})).collect::<Vec<_>>(),
            "claims": checks,
            "wall_s_this_invocation": wall_s,
        });
        write_atomic(&dir.join("summary.json"), &serde_json::to_vec_pretty(&summary)?)?;
        let rows: Vec<(&Summary, Option<f64>)> = summaries.iter().zip(switches_per_run).collect();
        let report = report(plan, trained, &rows, &get, &checks, runs_wall_s, wall_s);
        write_atomic(&dir.join("report.md"), report.as_bytes())?;
        let reproduced = checks.iter().filter(|c| c.verdict == ClaimVerdict::Reproduced).count();
        println!(
            "done in {:.1} min: {reproduced} of {} claims reproduced; report: {}",
            wall_s / 60.0,
            checks.len(),
            dir.join("report.md").display()
        );
        Ok(())
    }
}

fn trained_of(name: &str, budget: u64, l: &checkpoint::Loaded, now: bool) -> Trained {
    Trained {
        name: name.into(),
        budget,
        progress: l.card.progress.feedback,
        episodes: l.card.progress.episodes,
        wall_s: l.card.wall_s,
        trained_now: now,
        bin_scheme: l.card.hyper.apple().map(|h| h.scale.scheme.to_string()),
        bins: l.card.hyper.apple().map(|h| h.scale.describe(h.levels)),
    }
}

/// A finished run as the study reads it back.
#[derive(Clone, Debug)]
struct StoredRun {
    record: EpisodeRecord,
    /// Global path switches (absent in runs written before they were counted).
    plan_switches: Option<u64>,
}

/// A test run's identity: (method, world, run).
type RunKey = (String, String, u64);

type Runs = BTreeMap<RunKey, StoredRun>;

/// What to do with a partial last line (a write cut short by an interruption).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Partial {
    /// Remove it from the file: only for a file this process alone writes.
    Cut,
    /// Leave the file alone and skip it: another job may be writing the file right now.
    Ignore,
}

/// The test runs stored in `path` (none if it does not exist). Continuous APPLE's lines must
/// have been deployed as the plan deploys (lines from before `--deploy` existed were deployed
/// by the mean), and every line driven with its physics (lines from before `--physics`
/// existed: `ideal`).
fn read_runs(path: &Path, plan: &Plan, partial: Partial) -> Result<Runs> {
    Ok(read_run_lines(path, plan, partial)?.into_iter().map(|(key, run, _)| (key, run)).collect())
}

/// `read_runs`, keeping each line's text.
fn read_run_lines(path: &Path, plan: &Plan, partial: Partial) -> Result<Vec<(RunKey, StoredRun, String)>> {
    let (deploy, physics) = (plan.deploy, plan.physics);
    let mut runs = Vec::new();
    let Ok(bytes) = std::fs::read(path) else { return Ok(runs) };
    let whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    if whole < bytes.len() && partial == Partial::Cut {
        eprintln!(
            "note: {}: removing a partial last line ({} bytes) left by an interruption",
            path.display(),
            bytes.len() - whole
        );
        let f = std::fs::OpenOptions::new().write(true).open(path)?;
        f.set_len(whole as u64)?;
    }
    let text = std::str::from_utf8(&bytes[..whole]).with_context(|| format!("{}: not UTF-8", path.display()))?;
    for (i, line) in text.lines().enumerate() {
        let at = || format!("{} line {}", path.display(), i + 1);
        let v: serde_json::Value = serde_json::from_str(line).with_context(at)?;
        let run = v["run"].as_u64().with_context(|| format!("{}: no `run`", at()))?;
        let method = v["method"].as_str().with_context(|| format!("{}: no `method`", at()))?.to_string();
        let plan_switches = v["plan_switches"].as_u64();
        let stored = crate::episodes::stored_physics(&v);
        if stored != physics {
            bail!(
                "{}: driven with --physics {stored}, this study uses --physics {physics}; pass --physics {stored} to continue it, or choose another --out",
                at()
            );
        }
        if method.starts_with("apple-cont") {
            let stored = v["deploy"].as_str().unwrap_or("mean");
            if stored != deploy {
                bail!(
                    "{}: {method} was deployed with --deploy {stored}, this study uses --deploy {deploy}; pass --deploy {stored} to continue it, or choose another --out",
                    at()
                );
            }
        }
        let record: EpisodeRecord = serde_json::from_value(v).with_context(at)?;
        let key = (method, record.world.clone(), run);
        runs.push((key, StoredRun { record, plan_switches }, line.to_string()));
    }
    Ok(runs)
}

/// The files finished (or interrupted) Slurm shards wrote their runs to.
fn shard_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let shards = dir.join(slurm::SHARDS);
    let Ok(entries) = std::fs::read_dir(&shards) else { return Ok(Vec::new()) };
    let mut files = Vec::new();
    for e in entries {
        let path = e.with_context(|| format!("cannot list {}", shards.display()))?.path();
        if path.extension().is_some_and(|x| x == "jsonl") {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// Every run done so far, in runs.jsonl and in Slurm shards, touching no file (jobs may be
/// writing them).
fn runs_so_far(dir: &Path, plan: &Plan) -> Result<Runs> {
    let mut done = read_runs(&dir.join("runs.jsonl"), plan, Partial::Ignore)?;
    for f in shard_files(dir)? {
        done.extend(read_runs(&f, plan, Partial::Ignore)?);
    }
    Ok(done)
}

/// Appends the Slurm shards' runs that runs.jsonl lacks to it, line for line, then removes the
/// shard files. An interruption loses nothing: the shards go only once their lines are synced,
/// and a second merge skips the lines already moved.
fn merge_shards(dir: &Path, plan: &Plan) -> Result<()> {
    let files = shard_files(dir)?;
    if files.is_empty() {
        return Ok(());
    }
    let runs_file = dir.join("runs.jsonl");
    let mut have = read_runs(&runs_file, plan, Partial::Cut)?;
    let mut text = String::new();
    for f in &files {
        for (key, run, line) in read_run_lines(f, plan, Partial::Cut)? {
            if let std::collections::btree_map::Entry::Vacant(e) = have.entry(key) {
                e.insert(run);
                text += &line;
                text.push('\n');
            }
        }
    }
    let mut out = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&runs_file)
        .with_context(|| format!("cannot open {}", runs_file.display()))?;
    out.write_all(text.as_bytes())
        .and_then(|()| out.sync_data())
        .with_context(|| format!("cannot append to {}", runs_file.display()))?;
    for f in &files {
        std::fs::remove_file(f).with_context(|| format!("cannot remove {}", f.display()))?;
    }
    let _ = std::fs::remove_dir(dir.join(slurm::SHARDS));
    println!(
        "runs: merged {} runs from {} Slurm shard files into {}",
        text.lines().count(),
        files.len(),
        runs_file.display()
    );
    Ok(())
}

/// Mean global path switches per run of `method` over the worlds `keep` accepts (runs below
/// `per_world`); None if there are none or one of them did not count its switches.
fn mean_switches(runs: &Runs, method: &str, keep: impl Fn(&str) -> bool, per_world: u64) -> Option<f64> {
    let counts: Option<Vec<u64>> = runs
        .iter()
        .filter(|((m, w, r), _)| m == method && keep(w) && *r < per_world)
        .map(|(_, v)| v.plan_switches)
        .collect();
    counts.filter(|c| !c.is_empty()).map(|c| c.iter().sum::<u64>() as f64 / c.len() as f64)
}

fn summary_of(method: &str, runs: &Runs, worlds: &BTreeSet<String>, per_world: u64) -> Summary {
    crate::episodes::summarize_records(
        method,
        runs.iter()
            .filter(|((m, w, r), _)| m == method && worlds.contains(w) && *r < per_world)
            .map(|(_, v)| &v.record),
    )
}

/// The bin scheme(s) of the APPLE models, as the report names them.
fn bin_schemes(trained: &[Trained]) -> String {
    let schemes: BTreeSet<&str> = trained.iter().filter_map(|t| t.bin_scheme.as_deref()).collect();
    let names: Vec<String> = schemes.iter().map(|s| format!("`{s}`")).collect();
    format!(
        "the {} bin scheme{} (`--bins` of `appl train`, README \"Where the paper is silent\"; each model's edges are in the training table)",
        names.join(" and "),
        if names.len() > 1 { "s" } else { "" }
    )
}

fn level_name(l: &str) -> String {
    if l == "inf" { "∞".into() } else { l.into() }
}

fn fig3(plan: &Plan, get: &dyn Fn(&str, &str) -> Option<Comparison>) -> appl_render::BarChart {
    let panel = |title: &str, family: fn(&str) -> String| appl_render::BarPanel {
        title: title.into(),
        groups: plan.levels.iter().map(|l| level_name(l)).collect(),
        series: claims::BASELINES
            .iter()
            .map(|(b, shown)| {
                let v = plan
                    .levels
                    .iter()
                    .map(|l| get(&family(l), b).map_or((f64::NAN, f64::NAN), |c| (c.better, c.worse)))
                    .collect();
                (format!("vs {shown}"), v)
            })
            .collect(),
    };
    appl_render::BarChart {
        title: format!(
            "APPLE vs baselines: test worlds where APPLE is significantly better (up) / worse (down), p < {}",
            plan.alpha
        ),
        panels: vec![panel("APPLE (disc.)", claims::disc), panel("APPLE (cont.)", claims::cont)],
    }
}

fn report(
    plan: &Plan,
    trained: &[Trained],
    methods: &[(&Summary, Option<f64>)],
    get: &dyn Fn(&str, &str) -> Option<Comparison>,
    checks: &[ClaimCheck],
    runs_wall_s: f64,
    wall_s: f64,
) -> String {
    let mut r = String::new();
    let profile = plan.profile_name();
    r += "# Reproducing APPLE's simulated study\n\n";
    r += "Wang, Xiao, Warnell, Stone, *APPLE: Adaptive Planner Parameter Learning from Evaluative Feedback*, RA-L 2021, section \"Simulated Experiments\" and Fig. 3, re-run with `appl reproduce`.\n\n";
    r += "## What was run\n\n";
    r += &format!(
        "- Profile **{profile}**{}.\n",
        match plan.profile {
            Profile::Quick =>
                " — a smoke run of the whole pipeline with budgets far below the paper's; its numbers say little about the paper's claims",
            Profile::Paper => " — the paper's budgets",
        }
    );
    r += &format!(
        "- Simulator physics: `{}` (`--physics`; `jackal`: skid-steer drive, the navigation stack reads robot_localization's estimate; `ideal`: a unicycle whose true pose the stack reads).\n",
        plan.physics
    );
    r += &format!(
        "- Training on the 250 BARN training worlds (`{}`), seed {}, {} threads: APPLE (disc.) and APPLE (cont.) at feedback resolutions {} with **{} feedback signals each** (paper: 2.5 M); APPLI with {} labelled context scans; APPLR with {} environment steps of 1 s.\n",
        plan.train_worlds,
        plan.seed,
        plan.threads,
        plan.levels.iter().map(|l| level_name(l)).collect::<Vec<_>>().join(", "),
        plan.apple_budget,
        plan.appli_budget,
        plan.applr_budget
    );
    r += &format!(
        "- Feedback: the oracle e = v·cos(g) at 1 Hz, read when each 1 s period ends, split into L levels by {} (∞ = the value itself); parameters re-chosen at 1 Hz.\n- Evaluation: every method and Default DWA (θ1) on `{}` × **{} runs** each (paper: the 50 test worlds × 20), run r in world w with the same seed for every method, no exploration; continuous APPLE's θ: `{}` (`--deploy`).\n",
        bin_schemes(trained),
        plan.test_worlds,
        plan.runs,
        plan.deploy
    );
    r += &format!(
        "- Statistics: per test world, a two-sided Welch t-test on traversal time with every failed run (collision or timeout) counted as {} s; significant at p < {}. A share is the percentage of compared test worlds.\n",
        plan.time_limit_s, plan.alpha
    );
    if trained.iter().any(|t| t.trained_now) || runs_wall_s >= 1.0 {
        r += &format!(
            "- Wall time of this invocation: {:.1} min, of which the test runs took {:.1} min (each model's training wall time, earlier invocations' included, is in the table below).\n\n",
            wall_s / 60.0,
            runs_wall_s / 60.0
        );
    } else {
        r += &format!(
            "- This invocation found every model trained and every run done, and only recomputed the statistics ({:.1} s); each model's training wall time is in the table below.\n\n",
            wall_s
        );
    }
    r += "## Training\n\n| model | budget | trained | episodes | wall time | feedback bins |\n|---|---|---|---|---|---|\n";
    for t in trained {
        r += &format!(
            "| {} | {} | {} | {} | {:.1} min{} | {} |\n",
            t.name,
            t.budget,
            t.progress,
            t.episodes,
            t.wall_s / 60.0,
            if t.trained_now { "" } else { " (earlier)" },
            t.bins.as_deref().unwrap_or("—")
        );
    }
    r += "\n## Test runs\n\n| method | runs | success | collision | timeout | mean time (successes) | mean time (failures = 100 s) | BARN score | global path switches / run |\n|---|---|---|---|---|---|---|---|---|\n";
    for &(s, switches) in methods {
        let name = if s.method == "theta1" { "Default DWA (θ1)".to_string() } else { s.method.clone() };
        r += &format!(
            "| {} | {} | {:.1} % | {:.1} % | {:.1} % | {} | {:.2} s | {:.3} | {} |\n",
            name,
            s.runs,
            100.0 * s.success_rate,
            100.0 * s.collision_rate,
            100.0 * s.timeout_rate,
            if s.success_rate > 0.0 { format!("{:.2} s", s.mean_time_success_s) } else { "—".into() },
            s.mean_time_fail_as_limit_s,
            s.mean_nav_metric,
            switches.map_or("—".into(), |x| format!("{x:.1}")),
        );
    }
    r += "\n## Fig. 3: APPLE against the baselines\n\nShare of test worlds where APPLE is significantly better / worse (p < 0.05).\n\n![Fig. 3](figure3.png)\n\n";
    for (title, family) in [("APPLE (disc.)", claims::disc as fn(&str) -> String), ("APPLE (cont.)", claims::cont)] {
        r += &format!("**{title}**\n\n| levels |");
        for (_, b) in claims::BASELINES {
            r += &format!(" vs {b} (better / worse) |");
        }
        r += "\n|---|---|---|---|\n";
        for l in &plan.levels {
            r += &format!("| {} |", level_name(l));
            for (b, _) in claims::BASELINES {
                r += &match get(&family(l), b) {
                    Some(c) => format!(" {:.0} % / {:.0} % |", 100.0 * c.better, 100.0 * c.worse),
                    None => " — |".into(),
                };
            }
            r += "\n";
        }
        r += "\n";
    }
    r += "## The paper's claims\n\n| claim (paper) | our test | measured | verdict |\n|---|---|---|---|\n";
    for c in checks {
        let v = match c.verdict {
            ClaimVerdict::Reproduced => "**reproduced**",
            ClaimVerdict::NotReproduced => "**not reproduced**",
            ClaimVerdict::NotTested => "not tested",
        };
        r += &format!(
            "| {} | {} | {} | {} |\n",
            c.paper,
            c.test,
            if c.numbers.is_empty() { "—" } else { &c.numbers },
            v
        );
    }
    r += "\n## Files\n\n- `runs.jsonl`: every test run (method, world, run, seed, outcome, time, path length, BARN score, planner counters).\n- `summary.json`: the plan, training counters, per-method aggregates, every per-world comparison and the claims.\n- `figure3.png` / `.svg`: the figure above. `models/*/`: each model (`appl run --policy DIR` deploys it) with its learning curve.\n";
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: ReproduceArgs,
    }

    #[test]
    fn every_profile_evaluates_on_test_worlds_only() {
        for profile in ["quick", "paper"] {
            let cli = Cli::parse_from(["reproduce", "--profile", profile, "--threads", "1"]);
            let plan = Plan::new(&cli.args).unwrap();
            let worlds = plan.test_worlds.parse::<WorldSpec>().unwrap().load().unwrap();
            assert!(!worlds.is_empty());
            for w in &worlds {
                let i: usize = w.name.trim_start_matches("barn:").parse().unwrap();
                assert!(appl_world::barn::TEST_WORLDS.contains(&i), "{profile}: {} is a training world", w.name);
            }
        }
    }
}
