//! `appl reproduce --slurm`: the same study as Slurm jobs on a shared filesystem.
//!
//! One job per model still short of its budget (training uses all of the job's CPUs), then a
//! job array whose tasks each run one shard of the missing (method, world, run) test jobs into
//! a file of their own, then a report job that merges the shards and tests, draws and reports
//! exactly as a local `appl reproduce` does — it *is* one, finding every model trained and
//! every run done. afterok dependencies chain them (`--kill-on-invalid-dep`, so a failed job
//! cancels what waits on it instead of leaving it pending). Submitting again resumes: finished
//! models and runs (in runs.jsonl or a shard's file) are not submitted again.
//!
//! Inside the jobs `appl reproduce` runs with the hidden `--slurm-stage train:MODEL` or
//! `--slurm-stage runs:I/N` (shard I of N: the jobs whose index in the study's canonical order
//! is I modulo N), and the report job with no stage at all.

use super::{Plan, ReproduceArgs, jobs, runs_so_far};
use crate::files::write_atomic;
use anyhow::{Context, Result, bail};
use appl_learn::checkpoint;
use appl_world::spec::WorldSpec;
use clap::{Args, ValueEnum};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Where a study's Slurm shards write their runs, relative to its directory.
pub const SHARDS: &str = "slurm/shards";
/// The job ids of the study's last submission, relative to its directory.
const SUBMITTED: &str = "slurm/submitted";

/// `--slurm` and its options.
#[derive(Args, Clone, Debug, Default)]
pub struct SlurmArgs {
    /// Submit the study as Slurm jobs (the output directory must be on a filesystem every node
    /// sees) instead of running it here: a job per model to train, a job array of test-run
    /// shards, a report job; afterok dependencies. Submitting again resumes.
    #[arg(long)]
    pub slurm: bool,
    /// sbatch --partition for every job.
    #[arg(long, requires = "slurm")]
    pub partition: Option<String>,
    /// sbatch --account for every job.
    #[arg(long, requires = "slurm")]
    pub account: Option<String>,
    /// CPUs of every job (sbatch --cpus-per-task); training and test runs use them all, and
    /// the study's `--threads` is this number.
    #[arg(long, requires = "slurm")]
    pub cpus_per_task: Option<usize>,
    /// sbatch --time for every job (minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS).
    #[arg(long, requires = "slurm")]
    pub time: Option<String>,
    /// sbatch --mem for every job (e.g. 8G).
    #[arg(long, requires = "slurm")]
    pub mem: Option<String>,
    /// Tasks of the test-run job array (each runs every N-th missing run).
    #[arg(long, default_value_t = 32, requires = "slurm")]
    pub shards: usize,
    /// Any other sbatch option for every job, one per flag (e.g. --sbatch-option=--qos=long).
    #[arg(long = "sbatch-option", value_name = "OPTION", requires = "slurm", allow_hyphen_values = true)]
    pub sbatch_options: Vec<String>,
    /// Print the sbatch scripts and how each would be submitted; write and submit nothing.
    #[arg(long, requires = "slurm")]
    pub dry_run: bool,
    /// After submitting, wait until the report job has ended; fails unless it completed.
    #[arg(long, requires = "slurm")]
    pub wait: bool,
    /// Inside a Slurm job: the part of the study this job does.
    #[arg(long, hide = true, conflicts_with = "slurm")]
    pub slurm_stage: Option<String>,
}

/// What one invocation of `appl reproduce` does.
pub enum Stage {
    /// The whole study (train, merge shards, run, report): a local run or the report job.
    All,
    /// One model's training job.
    Train(String),
    /// One task of the test-run array.
    Shard(Shard),
}

/// Shard `index` of `of`: the test jobs whose canonical index is `index` modulo `of`.
#[derive(Clone, Copy, Debug)]
pub struct Shard {
    pub index: usize,
    pub of: usize,
}

impl Shard {
    pub fn holds(&self, job: usize) -> bool {
        job % self.of == self.index
    }

    /// The file this shard appends its runs to.
    pub fn file(&self, dir: &Path) -> PathBuf {
        dir.join(SHARDS).join(format!("runs-{}-of-{}.jsonl", self.index, self.of))
    }
}

impl SlurmArgs {
    pub fn stage(&self) -> Result<Stage> {
        let Some(s) = &self.slurm_stage else { return Ok(Stage::All) };
        let bad = || anyhow::anyhow!("--slurm-stage {s}: expected train:MODEL or runs:I/N");
        if let Some(model) = s.strip_prefix("train:") {
            return Ok(Stage::Train(model.to_string()));
        }
        let (i, n) = s.strip_prefix("runs:").and_then(|r| r.split_once('/')).ok_or_else(bad)?;
        let (index, of) = (i.parse::<usize>().map_err(|_| bad())?, n.parse::<usize>().map_err(|_| bad())?);
        if index >= of {
            bail!("--slurm-stage {s}: shard {index} of {of} does not exist");
        }
        Ok(Stage::Shard(Shard { index, of }))
    }

    /// The CPUs of every job, which are the study's threads: training's result depends on
    /// its thread count, so it is fixed at submission.
    pub fn cpus(&self, threads: Option<usize>) -> Result<usize> {
        let cpus = match (self.cpus_per_task, threads) {
            (Some(c), Some(t)) if c != t => bail!(
                "--threads {t} and --cpus-per-task {c} differ: with --slurm every job uses all of its CPUs (training's result depends on their number); give one of them"
            ),
            (Some(c), _) | (None, Some(c)) => c,
            (None, None) => {
                bail!("--slurm needs --cpus-per-task: the CPUs of each job (training and the test runs use them all)")
            }
        };
        if cpus == 0 {
            bail!("{} must be at least 1", if self.cpus_per_task.is_some() { "--cpus-per-task" } else { "--threads" });
        }
        Ok(cpus)
    }

    /// The #SBATCH lines every job shares. Values go into the scripts verbatim, so anything
    /// that could end a line or split a word is refused, naming the flag.
    fn common_lines(&self, cpus: usize) -> Result<Vec<String>> {
        let mut lines = vec!["--nodes=1".to_string(), "--ntasks=1".into(), format!("--cpus-per-task={cpus}")];
        for (flag, value) in [
            ("--partition", &self.partition),
            ("--account", &self.account),
            ("--time", &self.time),
            ("--mem", &self.mem),
        ] {
            if let Some(v) = value {
                plain(flag, v)?;
                lines.push(format!("{flag}={v}"));
            }
        }
        if let Some(t) = &self.time {
            slurm_time(t).with_context(|| format!("--time {t}"))?;
        }
        for o in &self.sbatch_options {
            plain("--sbatch-option", o)?;
            if !o.starts_with('-') {
                bail!("--sbatch-option {o}: an sbatch option starts with - (e.g. --qos=long)");
            }
            // Options the study's jobs depend on are set by appl itself.
            const OWN: [&str; 13] = [
                "--cpus-per-task",
                "--array",
                "--output",
                "--error",
                "--job-name",
                "--dependency",
                "--ntasks",
                "--nodes",
                "--wait",
                "--hold",
                "--parsable",
                "--kill-on-invalid-dep",
                "--open-mode",
            ];
            let name = o.split('=').next().unwrap_or(o);
            let short = !o.starts_with("--")
                && ["-c", "-a", "-o", "-e", "-J", "-d", "-n", "-N", "-W", "-H"].iter().any(|f| o.starts_with(f));
            if OWN.contains(&name) || short {
                bail!("--sbatch-option {o}: appl sets this option itself (--cpus-per-task has its own flag)");
            }
            lines.push(o.clone());
        }
        Ok(lines)
    }
}

fn plain(flag: &str, v: &str) -> Result<()> {
    if v.is_empty() || v.chars().any(|c| c.is_whitespace() || c.is_control() || "'\"\\`$".contains(c)) {
        bail!("{flag} {v:?}: must be one word without quotes, backslashes or $ (it goes into an #SBATCH line)");
    }
    Ok(())
}

/// Checks Slurm's time formats: minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM, D-HH:MM:SS.
fn slurm_time(t: &str) -> Result<()> {
    if ["UNLIMITED", "INFINITE"].contains(&t.to_ascii_uppercase().as_str()) {
        return Ok(());
    }
    let number = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    let (days, rest) = match t.split_once('-') {
        Some((d, rest)) => (Some(d), rest),
        None => (None, t),
    };
    let parts: Vec<&str> = rest.split(':').collect();
    let ok = days.is_none_or(number) && parts.iter().all(|p| number(p)) && parts.len() <= 3;
    if !ok {
        bail!("not a Slurm time (minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS)");
    }
    Ok(())
}

/// A job to submit.
struct Job {
    /// Slurm's job name and the script's file name.
    name: String,
    what: String,
    script: String,
    /// Indices of earlier jobs it waits for (afterok).
    after: Vec<usize>,
}

/// Writes and submits (or with `--dry-run` prints) the study's jobs.
pub fn submit(args: &ReproduceArgs, plan: &Plan, dir: &Path) -> Result<()> {
    let opts = &args.slurm;
    if opts.shards == 0 || opts.shards > 1000 {
        bail!("--shards must be between 1 and 1000 (Slurm's default MaxArraySize is 1001)");
    }
    let common = opts.common_lines(plan.threads)?;
    let dir = std::path::absolute(dir).with_context(|| format!("--out {}", dir.display()))?;
    let appl = std::env::current_exe().context("cannot find the appl executable")?;
    // The directory goes into #SBATCH --output lines, where Slurm also expands %.
    plain("--out", &dir.to_string_lossy())?;
    if dir.to_string_lossy().contains('%') {
        bail!("--out {}: Slurm would read its % as a filename pattern", dir.display());
    }
    let study_args = forward(args, plan, &dir, &appl);

    // What is left: models short of their budget, shards with a missing run.
    let models = plan.models();
    let mut train = Vec::new();
    for (name, _, _, budget) in &models {
        let card = dir.join("models").join(name).join("model.json");
        if card.exists() {
            let l = checkpoint::load(&card)?;
            crate::train::same_physics(&l.card, args.physics).with_context(|| format!("model {name}"))?;
            if l.card.progress.feedback >= *budget {
                continue;
            }
        }
        train.push(name.clone());
    }
    let worlds = plan.test_worlds.parse::<WorldSpec>()?.load()?;
    let done = runs_so_far(&dir, plan)?;
    let names: Vec<&str> = std::iter::once("theta1").chain(models.iter().map(|m| m.0.as_str())).collect();
    let missing: Vec<usize> = jobs(names.len(), worlds.len(), plan.runs)
        .enumerate()
        .filter(|(_, (m, w, r))| !done.contains_key(&(names[*m].to_string(), worlds[*w].name.clone(), *r)))
        .map(|(k, _)| k)
        .collect();
    let shards: BTreeSet<usize> = missing.iter().map(|k| k % opts.shards).collect();
    let missing_runs = missing.len();

    let logs = dir.join("slurm").join("logs");
    let script = |name: &str, what: &str, extra: &[String], log: &str, stage: Option<&str>| {
        let mut s = String::from("#!/bin/bash\n");
        s += &format!("#SBATCH --job-name={name}\n");
        for l in common.iter().chain(extra) {
            s += &format!("#SBATCH {l}\n");
        }
        s += &format!("#SBATCH --output={}/{log}\n", logs.display());
        s += &format!(
            "# Written by `appl reproduce --slurm` for the study in {}: {what}.\n# Submitting that command again resumes the study.\nset -euo pipefail\nexec {}",
            dir.display(),
            study_args.join(" ")
        );
        if let Some(stage) = stage {
            s += &format!(" --slurm-stage {stage}");
        }
        s.push('\n');
        s
    };
    let mut jobs = Vec::new();
    for model in &train {
        let name = format!("appl-train-{model}");
        let what = format!(
            "train {model} to its budget on {} thread{}",
            plan.threads,
            if plan.threads == 1 { "" } else { "s" }
        );
        let script = script(&name, &what, &[], "%x-%j.out", Some(&format!("train:{model}")));
        jobs.push(Job { name, what, script, after: Vec::new() });
    }
    let trainers: Vec<usize> = (0..jobs.len()).collect();
    if !shards.is_empty() {
        let name = "appl-runs".to_string();
        let what = format!(
            "the {missing_runs} missing test runs in {} of {} shards (task I runs every job whose index is I modulo {})",
            shards.len(),
            opts.shards,
            opts.shards
        );
        let array = format!("--array={}", ranges(&shards));
        let stage = format!("runs:\"$SLURM_ARRAY_TASK_ID\"/{}", opts.shards);
        let script = script(&name, &what, &[array], "%x-%A_%a.out", Some(&stage));
        jobs.push(Job { name, what, script, after: trainers.clone() });
    }
    let after: Vec<usize> = (0..jobs.len()).collect();
    let what =
        "merge the shards, test, draw and report (a local `appl reproduce` that finds everything done)".to_string();
    let script = script("appl-report", &what, &[], "%x-%j.out", None);
    jobs.push(Job { name: "appl-report".into(), what, script, after });

    println!(
        "{} the study in {} as {} Slurm jobs: {} of {} models to train, {missing_runs} test runs missing, then the report",
        if opts.dry_run { "would submit" } else { "submitting" },
        dir.display(),
        jobs.len(),
        train.len(),
        models.len()
    );
    if opts.dry_run {
        println!("# submitted held, then released together: scontrol release ${{ALL_OF_THEM}}");
        for j in &jobs {
            let deps: Vec<String> = j.after.iter().map(|&a| format!("${{{}}}", id_var(&jobs[a].name))).collect();
            println!("\n# ==== {} ({})", script_path(&dir, &j.name).display(), j.what);
            println!("# {}={}", id_var(&j.name), sbatch_line(&script_path(&dir, &j.name), &deps));
            print!("{}", j.script);
        }
        return Ok(());
    }
    let running = still_queued(&dir)?;
    if !running.is_empty() {
        bail!(
            "jobs {} of an earlier submission of this study are still queued or running; wait for them (squeue -j {}) or cancel them (scancel {}) first",
            running.join(", "),
            running.join(","),
            running.join(" ")
        );
    }
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    // Every job is submitted held and released only once all are accepted: a refused sbatch
    // (a site limit, a bad option) cancels the ones before it instead of leaving them running.
    let mut ids: Vec<String> = Vec::new();
    for j in &jobs {
        let path = script_path(&dir, &j.name);
        let deps: Vec<String> = j.after.iter().map(|&a| ids[a].clone()).collect();
        let submitted = write_atomic(&path, j.script.as_bytes())
            .and_then(|()| sbatch(&path, &deps))
            .with_context(|| format!("submitting {}", j.name));
        match submitted {
            Ok(id) => ids.push(id),
            Err(e) => {
                if !ids.is_empty() {
                    let _ = Command::new("scancel").args(&ids).status();
                }
                return Err(e.context(format!("cancelled the {} jobs submitted before it", ids.len())));
            }
        }
    }
    write_atomic(&dir.join(SUBMITTED), (ids.join("\n") + "\n").as_bytes())?;
    let released = Command::new("scontrol").arg("release").arg(ids.join(",")).output();
    match released {
        Ok(o) if o.status.success() => {}
        Ok(o) => bail!("scontrol release {}: {}", ids.join(","), String::from_utf8_lossy(&o.stderr).trim()),
        Err(e) => bail!("cannot run scontrol (is Slurm's client installed and on PATH?): {e}"),
    }
    for (id, j) in ids.iter().zip(&jobs) {
        println!("  {id}  {}  ({})", j.name, j.what);
    }
    let report = dir.join("report.md");
    let report_id = ids.last().cloned().unwrap_or_default();
    if !opts.wait {
        println!(
            "watch with: squeue -j {}; logs in {}; the report will be {}",
            ids.join(","),
            logs.display(),
            report.display()
        );
        return Ok(());
    }
    println!("waiting for the report job {report_id}…");
    while queued(&ids)?.contains(&report_id) {
        std::thread::sleep(std::time::Duration::from_secs(2));
    }
    // A job cancelled because one it waits for failed ends with exit code 0, so its state is
    // what tells success.
    match job_state(&report_id) {
        Some(state) if state == "COMPLETED" => println!("done: report {}", report.display()),
        Some(state) => bail!(
            "the report job {report_id} ended {state}: a job it waits for failed or was cancelled (logs in {})",
            logs.display()
        ),
        None => {
            bail!("Slurm no longer knows the report job {report_id}; see {} and {}", logs.display(), report.display())
        }
    }
    Ok(())
}

/// The ids of this study's jobs that an earlier submission left queued or running.
fn still_queued(dir: &Path) -> Result<Vec<String>> {
    let Ok(text) = std::fs::read_to_string(dir.join(SUBMITTED)) else { return Ok(Vec::new()) };
    let ids: Vec<String> = text.lines().map(str::trim).filter(|l| !l.is_empty()).map(String::from).collect();
    let queued = queued(&ids)?;
    Ok(ids.into_iter().filter(|id| queued.contains(id)).collect())
}

/// Which of `ids` (job or array job ids) squeue still lists.
fn queued(ids: &[String]) -> Result<BTreeSet<String>> {
    let o = Command::new("squeue")
        .args(["-h", "-o", "%F"])
        .output()
        .context("cannot run squeue (is Slurm's client installed and on PATH?)")?;
    if !o.status.success() {
        bail!("squeue: {}", String::from_utf8_lossy(&o.stderr).trim());
    }
    let listed: BTreeSet<String> = String::from_utf8_lossy(&o.stdout).lines().map(|l| l.trim().to_string()).collect();
    Ok(ids.iter().filter(|id| listed.contains(*id)).cloned().collect())
}

/// A finished job's state (COMPLETED, CANCELLED, FAILED, TIMEOUT, …) while slurmctld keeps its
/// record (MinJobAge, 300 s by default).
fn job_state(id: &str) -> Option<String> {
    let o = Command::new("scontrol").args(["show", "job", "-o", id]).output().ok()?;
    let text = String::from_utf8_lossy(&o.stdout);
    text.split_whitespace().find_map(|w| w.strip_prefix("JobState=")).map(String::from)
}

fn script_path(dir: &Path, name: &str) -> PathBuf {
    dir.join("slurm").join(format!("{name}.sbatch"))
}

/// A shell variable name for a job's id in the dry run's listing.
fn id_var(name: &str) -> String {
    name.replace('-', "_").to_uppercase()
}

fn sbatch_line(script: &Path, deps: &[String]) -> String {
    let mut s = String::from("$(sbatch --parsable --hold");
    if !deps.is_empty() {
        s += &format!(" --dependency=afterok:{} --kill-on-invalid-dep=yes", deps.join(":"));
    }
    s += &format!(" {})", script.display());
    s
}

/// Submits `script`, held, after `deps`; returns its job id.
fn sbatch(script: &Path, deps: &[String]) -> Result<String> {
    let mut cmd = Command::new("sbatch");
    cmd.args(["--parsable", "--hold"]);
    if !deps.is_empty() {
        cmd.arg(format!("--dependency=afterok:{}", deps.join(":"))).arg("--kill-on-invalid-dep=yes");
    }
    let out = cmd.arg(script).output().context("cannot run sbatch (is Slurm's client installed and on PATH?)")?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        bail!("sbatch {} failed: {}{}", script.display(), stdout.trim(), String::from_utf8_lossy(&out.stderr).trim());
    }
    let id = stdout.lines().find_map(|l| l.split(';').next().map(str::trim).filter(|id| id.parse::<u64>().is_ok()));
    id.map(String::from).with_context(|| format!("sbatch printed no job id: {stdout}"))
}

/// `0,1,2,5,7,8` → `0-2,5,7-8`.
fn ranges(items: &BTreeSet<usize>) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut it = items.iter().copied().peekable();
    while let Some(start) = it.next() {
        let mut end = start;
        while it.peek() == Some(&(end + 1)) {
            end = it.next().unwrap_or(end);
        }
        out.push(if end == start { start.to_string() } else { format!("{start}-{end}") });
    }
    out.join(",")
}

/// The command line that makes `appl reproduce` in a job follow exactly this plan (every value
/// spelled out, so no default can change under a resumed study).
fn forward(args: &ReproduceArgs, plan: &Plan, dir: &Path, appl: &Path) -> Vec<String> {
    let name = |v: Option<clap::builder::PossibleValue>| v.map_or(String::new(), |v| v.get_name().to_string());
    let mut a: Vec<String> = vec![shell_word(&appl.display().to_string()), "reproduce".into()];
    for (flag, value) in [
        ("--out", dir.display().to_string()),
        ("--profile", plan.profile_name().to_string()),
        ("--levels", plan.levels.join(",")),
        ("--apple-budget", plan.apple_budget.to_string()),
        ("--appli-budget", plan.appli_budget.to_string()),
        ("--applr-budget", plan.applr_budget.to_string()),
        ("--worlds", plan.test_worlds.clone()),
        ("--runs", plan.runs.to_string()),
        ("--seed", plan.seed.to_string()),
        ("--threads", plan.threads.to_string()),
        ("--train-tier", name(args.train_tier.to_possible_value())),
        ("--deploy", name(args.deploy.to_possible_value())),
        ("--physics", name(args.physics.to_possible_value())),
    ] {
        a.push(flag.into());
        a.push(shell_word(&value));
    }
    if let Some(bins) = &plan.bins {
        a.extend(["--bins".into(), shell_word(bins)]);
    }
    a
}

/// `s` as one word for bash.
fn shell_word(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "_./,:=@%+-".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_indices_are_written_as_ranges() {
        let set = |v: &[usize]| v.iter().copied().collect::<BTreeSet<_>>();
        assert_eq!(ranges(&set(&[0, 1, 2, 5, 7, 8])), "0-2,5,7-8");
        assert_eq!(ranges(&set(&[3])), "3");
        assert_eq!(ranges(&set(&[])), "");
    }

    #[test]
    fn slurm_times_are_checked() {
        for ok in ["30", "30:00", "12:00:00", "2-0", "2-12:00", "1-00:00:00", "UNLIMITED", "infinite"] {
            assert!(slurm_time(ok).is_ok(), "{ok}");
        }
        for bad in ["", "1h", "1:2:3:4", "-5", "2-", "a-1", "1-1:2:3:4"] {
            assert!(slurm_time(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn shards_partition_every_job_once() {
        let n = 7;
        let count: Vec<usize> =
            (0..100).map(|k| (0..n).filter(|&i| Shard { index: i, of: n }.holds(k)).count()).collect();
        assert!(count.iter().all(|&c| c == 1));
    }

    #[test]
    fn words_are_quoted_for_bash_only_when_needed() {
        assert_eq!(shell_word("barn:250..258"), "barn:250..258");
        assert_eq!(shell_word("a b"), "'a b'");
        assert_eq!(shell_word("it's"), r"'it'\''s'");
        assert_eq!(shell_word(""), "''");
    }
}
