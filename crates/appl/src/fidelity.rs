//! `appl fidelity`: does the fast tier drive like the faithful one? The same (set, world, run)
//! jobs, with the same seeds, in both tiers; a table per parameter set (θ1…θ7 and seeded random θ
//! from the paper's box) judged by `appl_study::fidelity`.
//!
//! Runs are appended to `OUT/runs.jsonl` as they finish, and a re-run skips the jobs already
//! there, so a long comparison can run in pieces.

use crate::episodes::{Chooser, RunLine, run_one, run_seed};
use crate::files::write_atomic;
use anyhow::{Context, Result, bail};
use appl_nav::move_base::Tier;
use appl_nav::params::{PARAMS, ParamSet};
use appl_study::fidelity::{Limits, PairedRun, Table, judge};
use appl_world::spec::WorldSpec;
use clap::Args;
use rand::Rng;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

#[derive(Args)]
pub struct FidelityArgs {
    /// World spec(s).
    #[arg(long, default_value = "barn:test")]
    pub world: String,
    /// Runs per world and set (at least 2: the per-world test needs them).
    #[arg(long, default_value_t = 10)]
    pub runs: u64,
    /// Random parameter sets drawn from the paper's box, besides θ1…θ7.
    #[arg(long, default_value_t = 10)]
    pub random_sets: usize,
    /// Base seed of the runs (as `appl run --seed`) and of the random sets.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Directory for runs.jsonl (appended, resumable) and the table (table.md, table.json).
    #[arg(long, default_value = "appl-results/fidelity")]
    pub out: PathBuf,
    /// Exit with an error when the table does not pass.
    #[arg(long)]
    pub check: bool,
    #[command(flatten)]
    pub stack: crate::commands::StackArgs,
}

/// One finished job, as stored in runs.jsonl.
#[derive(serde::Serialize, serde::Deserialize)]
struct JobLine {
    set: String,
    tier: String,
    /// The simulator's physics (lines from before it was recorded: `ideal`).
    #[serde(default = "ideal")]
    physics: String,
    world: String,
    run: u64,
    success: bool,
    collided: bool,
    time_s: f64,
    plan_switches: u64,
}

/// θ1…θ7, then `n` sets drawn uniformly from the paper's box (integers truncated when applied,
/// as dynamic_reconfigure does).
pub fn parameter_sets(n: usize, seed: u64) -> Vec<ParamSet> {
    let mut sets = ParamSet::library_all();
    let mut rng = appl_world::seed::stream(seed, &[appl_world::seed::label("fidelity-sets")]);
    for k in 0..n {
        let mut values = [0.0; 8];
        for (v, spec) in values.iter_mut().zip(PARAMS.iter()) {
            *v = rng.random_range(spec.min..=spec.max);
        }
        sets.push(ParamSet { name: format!("random{}", k + 1), values });
    }
    sets
}

fn ideal() -> String {
    "ideal".into()
}

pub fn run(args: &FidelityArgs) -> Result<()> {
    if args.runs < 2 {
        bail!("--runs must be at least 2 (the per-world test needs two runs per tier)");
    }
    let worlds = args.world.parse::<WorldSpec>()?.load()?;
    let sets = parameter_sets(args.random_sets, args.seed);
    let sim_cfg = args.stack.sim();
    let base = args.stack.nav()?;
    let tiers = [Tier::Faithful, Tier::Fast];
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let runs_path = args.out.join("runs.jsonl");
    let mut done: BTreeMap<(String, String, String, u64), JobLine> = BTreeMap::new();
    if runs_path.exists() {
        let text =
            std::fs::read_to_string(&runs_path).with_context(|| format!("cannot read {}", runs_path.display()))?;
        let complete = text.ends_with('\n');
        let lines: Vec<&str> = text.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            match serde_json::from_str::<JobLine>(l) {
                Ok(j) => {
                    let physics = crate::episodes::physics_name(&sim_cfg);
                    if j.physics != physics {
                        bail!(
                            "{} line {}: driven with --physics {}, this run uses --physics {physics}; pass --physics {} to continue it, or choose another --out",
                            runs_path.display(),
                            i + 1,
                            j.physics,
                            j.physics
                        );
                    }
                    done.insert((j.set.clone(), j.tier.clone(), j.world.clone(), j.run), j);
                }
                // A line cut short by an interruption is the last one; anything else is damage.
                Err(_) if i + 1 == lines.len() && !complete => {}
                Err(e) => bail!("{} line {}: {e}", runs_path.display(), i + 1),
            }
        }
        if !complete && !lines.is_empty() {
            let keep: String = lines[..lines.len() - 1].iter().map(|l| format!("{l}\n")).collect();
            write_atomic(&runs_path, keep.as_bytes())?;
        }
    }
    let mut jobs = Vec::new();
    for set in &sets {
        for (w, world) in worlds.iter().enumerate() {
            for r in 0..args.runs {
                for tier in tiers {
                    if !done.contains_key(&(set.name.clone(), tier.name().into(), world.name.clone(), r)) {
                        jobs.push((set, w, r, tier));
                    }
                }
            }
        }
    }
    eprintln!(
        "fidelity: {} sets × {} worlds × {} runs × 2 tiers; {} jobs to run, {} already in {}",
        sets.len(),
        worlds.len(),
        args.runs,
        jobs.len(),
        done.len(),
        runs_path.display()
    );
    let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads.max(1)).build()?;
    let file = std::fs::OpenOptions::new().create(true).append(true).open(&runs_path)?;
    let file = std::sync::Mutex::new(file);
    let finished = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<Result<JobLine>> = pool.install(|| {
        jobs.par_iter()
            .map(|&(set, w, r, tier)| {
                let world = &worlds[w];
                let nav = appl_nav::move_base::NavConfig { tier, ..base.clone() };
                let chooser = Chooser::Fixed(set.clone());
                let (line, _): (RunLine, _) =
                    run_one(world, &sim_cfg, &nav, &chooser, run_seed(args.seed, world, r), false)?;
                let job = JobLine {
                    set: set.name.clone(),
                    tier: tier.name().into(),
                    physics: line.physics.into(),
                    world: world.name.clone(),
                    run: r,
                    success: line.record.success,
                    collided: line.record.collided,
                    time_s: line.record.time_s,
                    plan_switches: line.plan_switches,
                };
                // One whole line per job, so an interruption loses at most the line being written.
                let mut text = serde_json::to_string(&job)?;
                text.push('\n');
                file.lock().expect("no writer panics").write_all(text.as_bytes())?;
                let n = finished.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if n.is_multiple_of(100) {
                    eprintln!("fidelity: {n} of {} jobs", jobs.len());
                }
                Ok(job)
            })
            .collect()
    });
    for job in results {
        let j = job?;
        done.insert((j.set.clone(), j.tier.clone(), j.world.clone(), j.run), j);
    }
    let mut paired = Vec::new();
    for set in &sets {
        let mut runs = Vec::new();
        for world in &worlds {
            for r in 0..args.runs {
                let get = |tier: Tier| &done[&(set.name.clone(), tier.name().to_string(), world.name.clone(), r)];
                let (a, b) = (get(Tier::Faithful), get(Tier::Fast));
                let time = |j: &JobLine| if j.success { j.time_s } else { 100.0 };
                runs.push(PairedRun {
                    world: world.name.clone(),
                    success: [a.success, b.success],
                    collided: [a.collided, b.collided],
                    time_s: [time(a), time(b)],
                    switches: [a.plan_switches as f64, b.plan_switches as f64],
                });
            }
        }
        paired.push((set.name.clone(), runs));
    }
    let table = judge(&paired, &Limits::default())?;
    let text = render(&table, &sets, &args.world, args.runs);
    print!("{text}");
    write_atomic(&args.out.join("table.md"), text.as_bytes())?;
    write_atomic(&args.out.join("table.json"), &serde_json::to_vec_pretty(&table)?)?;
    if args.check && !table.pass {
        bail!("the fast tier does not drive like the faithful one (table: {})", args.out.join("table.md").display());
    }
    Ok(())
}

/// The table as Markdown.
pub fn render(table: &Table, sets: &[ParamSet], worlds: &str, runs: u64) -> String {
    let l = &table.limits;
    let mut s = format!(
        "Fast vs faithful tier on {worlds} × {runs} runs per set (same seeds). Success and collision: exact McNemar \
         test; time (failures at 100 s) and plan switches per run: paired t-test; a set passes when every p ≥ {} and \
         the differences are within {} points, {} points, {:.0} % and {:.0} % (or {} per run).\n\n",
        l.p_min,
        l.success_points,
        l.collision_points,
        100.0 * l.time_relative,
        100.0 * l.switches_relative,
        l.switches_floor
    );
    s += "| set | runs | success % (p) | collision % (p) | timeout % | time s (p) | switches/run (p) | worlds p<0.05 | pass |\n";
    s += "|---|---|---|---|---|---|---|---|---|\n";
    for r in &table.rows {
        let q = |q: &appl_study::fidelity::Quantity, digits: usize| {
            format!("{:.d$} → {:.d$} ({:.3})", q.faithful, q.fast, q.p, d = digits)
        };
        s += &format!(
            "| {} | {} | {} | {} | {:.1} → {:.1} | {} | {} | {} of {} | {} |\n",
            r.set,
            r.runs,
            q(&r.success, 1),
            q(&r.collision, 1),
            r.timeout_percent[0],
            r.timeout_percent[1],
            q(&r.time_s, 2),
            q(&r.switches, 2),
            r.worlds_differing,
            r.worlds,
            if r.pass { "yes" } else { "**no**" }
        );
    }
    s += &format!(
        "\nPooled: {:.1} % of (set, world) pairs differ at p < {} (at most {:.0} % allowed). Verdict: {}.\n",
        100.0 * table.pooled_world_share,
        l.world_alpha,
        100.0 * l.world_share,
        if table.pass { "the fast tier drives like the faithful one" } else { "**not passed**" }
    );
    s += "\nRandom sets (θ in PARAMS order):\n\n";
    for set in sets.iter().filter(|p| p.name.starts_with("random")) {
        let v: Vec<String> = set.values.iter().map(|v| format!("{v:.3}")).collect();
        s += &format!("- {}: {}\n", set.name, v.join(", "));
    }
    s
}
