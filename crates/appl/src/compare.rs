//! `appl compare`: a method's runs against a baseline's, world by world (Welch t-tests on
//! traversal time, failures at the time limit), as the paper's Fig. 3 counts them.

use anyhow::{Context, Result, bail};
use appl_study::compare::{Comparison, RunTime, compare};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct CompareArgs {
    /// The method's runs (`appl run --json` lines).
    pub method: PathBuf,
    /// The baseline's runs, with the same worlds and run seeds.
    pub baseline: PathBuf,
    /// Significance level of each two-sided test.
    #[arg(long, default_value_t = 0.05)]
    pub alpha: f64,
    /// Time counted for a failed run, s (BARN's limit).
    #[arg(long, default_value_t = 100.0)]
    pub time_limit: f64,
    /// Print the comparison as JSON.
    #[arg(long)]
    pub json: bool,
}

/// A run's (world, run index) and the seed it was driven with, where its line has both.
type RunSeed = ((String, u64), u64);

/// Reads `appl run --json` lines: the method's name, its physics (one per file; lines without
/// one are `ideal`), the runs and their seeds. The summary line is skipped, anything else malformed is an
/// error naming the file and line.
fn read_runs(path: &Path) -> Result<(String, String, Vec<RunTime>, Vec<RunSeed>)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let (mut method, mut runs, mut seeds) = (String::new(), Vec::new(), Vec::new());
    let mut physics: Option<String> = None;
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let at = || format!("{} line {}", path.display(), i + 1);
        let v: serde_json::Value = serde_json::from_str(line).with_context(at)?;
        if v.get("summary").is_some() {
            continue;
        }
        let world = v["world"].as_str().with_context(|| format!("{}: no `world` string", at()))?;
        let success = v["success"].as_bool().with_context(|| format!("{}: no `success` boolean", at()))?;
        let time_s =
            v["time_s"].as_f64().filter(|t| t.is_finite()).with_context(|| format!("{}: no finite `time_s`", at()))?;
        if method.is_empty() {
            method = v["method"].as_str().unwrap_or("?").to_string();
        }
        let p = crate::episodes::stored_physics(&v);
        match &physics {
            None => physics = Some(p.to_string()),
            Some(first) if first != p => {
                bail!(
                    "{}: driven with --physics {p}, earlier lines with --physics {first}; a file holds one physics",
                    at()
                )
            }
            Some(_) => {}
        }
        if let (Some(run), Some(seed)) = (v["run"].as_u64(), v["seed"].as_u64()) {
            seeds.push(((world.to_string(), run), seed));
        }
        runs.push(RunTime { world: world.to_string(), success, time_s });
    }
    let Some(physics) = physics else { bail!("{}: no runs", path.display()) };
    Ok((method, physics, runs, seeds))
}

/// The Welch tests need no pairing, but the comparison is meant to be of the same runs: how
/// many (world, run) both files hold, and those whose seeds differ.
fn pairing(a: &[RunSeed], b: &[RunSeed]) -> (usize, Vec<(String, u64)>) {
    let b: std::collections::HashMap<&(String, u64), u64> = b.iter().map(|(k, s)| (k, *s)).collect();
    let shared: Vec<(&(String, u64), u64, u64)> = a.iter().filter_map(|(k, s)| b.get(k).map(|t| (k, *s, *t))).collect();
    let differ = shared.iter().filter(|(_, s, t)| s != t).map(|(k, ..)| (*k).clone()).collect();
    (shared.len(), differ)
}

pub fn run(args: &CompareArgs) -> Result<()> {
    if !(args.alpha > 0.0 && args.alpha < 1.0) {
        bail!("--alpha is {}, expected a number in (0, 1)", args.alpha);
    }
    if !(args.time_limit.is_finite() && args.time_limit > 0.0) {
        bail!("--time-limit is {}, expected a finite number > 0", args.time_limit);
    }
    let (name_a, physics_a, a, seeds_a) = read_runs(&args.method)?;
    let (name_b, physics_b, b, seeds_b) = read_runs(&args.baseline)?;
    let (shared, differ) = pairing(&seeds_a, &seeds_b);
    if let Some((world, run)) = differ.first() {
        eprintln!(
            "warning: {} of the {shared} runs both files hold were driven with other seeds (first: {world} run {run}): \
             these are not the same runs",
            differ.len()
        );
    }
    // Comparing physics is a legitimate experiment; it is named, never silent.
    let (name_a, name_b) = if physics_a == physics_b {
        (name_a, name_b)
    } else {
        (format!("{name_a} ({physics_a} physics)"), format!("{name_b} ({physics_b} physics)"))
    };
    let c: Comparison = compare(&a, &b, args.time_limit, args.alpha).map_err(anyhow::Error::msg)?;
    if c.worlds.is_empty() {
        bail!("{} and {} share no world", args.method.display(), args.baseline.display());
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&c)?);
        return Ok(());
    }
    println!("{:<10} {:>8} {:>8} {:>9} {:>9} {:>8}  verdict", "world", "succ A", "succ B", "time A", "time B", "p");
    for w in &c.worlds {
        println!(
            "{:<10} {:>7.0}% {:>7.0}% {:>8.2}s {:>8.2}s {:>8.4}  {:?}",
            w.world,
            100.0 * w.success_a,
            100.0 * w.success_b,
            w.mean_time_a,
            w.mean_time_b,
            w.p,
            w.verdict
        );
    }
    let mean = |f: fn(&appl_study::compare::WorldComparison) -> f64| {
        c.worlds.iter().map(f).sum::<f64>() / c.worlds.len() as f64
    };
    println!(
        "{name_a} vs {name_b} on {} worlds (failures at {} s, Welch p < {}): significantly better on {:.0}%, worse on {:.0}%; success {:.1}% vs {:.1}%, mean time {:.2} s vs {:.2} s",
        c.worlds.len(),
        c.time_limit_s,
        c.alpha,
        100.0 * c.better,
        100.0 * c.worse,
        100.0 * mean(|w| w.success_a),
        100.0 * mean(|w| w.success_b),
        mean(|w| w.mean_time_a),
        mean(|w| w.mean_time_b)
    );
    if !c.unmatched.is_empty() {
        println!("({} worlds ran by only one side were left out)", c.unmatched.len());
    }
    if differ.is_empty() && shared > 0 {
        println!("({shared} runs in both files, each with the same seed in both)");
    }
    Ok(())
}
