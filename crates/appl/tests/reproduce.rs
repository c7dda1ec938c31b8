//! `appl reproduce` end to end on a tiny plan: every stage, the files, resuming, bad flags.

mod support;

use std::process::{Command, Output};

fn appl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_appl")).args(args).output().expect("appl runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn reproduce_trains_runs_compares_reports_and_resumes_without_redoing_anything() {
    let dir = std::env::temp_dir().join(format!("appl-reproduce-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let args: Vec<&str> = ["reproduce", "--out", d].iter().chain(support::TINY_STUDY).copied().collect();
    let o = appl(&args);
    assert!(o.status.success(), "{}", text(&o));
    let out = text(&o);
    let claims_line = out.lines().find(|l| l.contains("claims reproduced; report:")).unwrap_or_else(|| panic!("{out}"));
    for f in [
        "runs.jsonl",
        "summary.json",
        "figure3.png",
        "figure3.svg",
        "report.md",
        "models/apple-cont-linf/model.json",
        "models/appli/model.json",
    ] {
        assert!(dir.join(f).exists(), "{f} written");
    }
    // 7 methods (Default, 4 APPLE, APPLI, APPLR) × 1 world × 2 runs, same seeds for every method.
    let runs = std::fs::read_to_string(dir.join("runs.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = runs.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 14);
    let seeds = |m: &str| {
        let mut s: Vec<u64> = lines.iter().filter(|l| l["method"] == m).map(|l| l["seed"].as_u64().unwrap()).collect();
        s.sort();
        s
    };
    assert_eq!(seeds("theta1"), seeds("apple-disc-l2"));
    assert_eq!(seeds("theta1"), seeds("applr"));
    // Continuous APPLE is deployed by sampling θ ∼ π, as the paper does; the line and the report say so.
    assert!(lines.iter().filter(|l| l["method"] == "apple-cont-linf").all(|l| l["deploy"] == "sample"), "{runs}");
    assert!(lines.iter().filter(|l| l["method"] == "theta1").all(|l| l.get("deploy").is_none()), "{runs}");
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("continuous APPLE's θ: `sample`"), "{report}");
    // The Jackal physics by default, on every line and in the report.
    assert!(lines.iter().all(|l| l["physics"] == "jackal"), "{runs}");
    assert!(report.contains("Simulator physics: `jackal`"), "{report}");
    // The report names the feedback bin scheme, and each APPLE model's edges.
    assert!(report.contains("split into L levels by the `equal` bin scheme"), "{report}");
    assert!(report.contains("| equal: edges 0.000 / 1.000 / 2.000 m/s |"), "{report}");
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["methods"].as_array().unwrap().len(), 7);
    let claims = summary["claims"].as_array().unwrap();
    assert_eq!(claims.len(), 11);
    let verdicts: Vec<&str> = claims.iter().map(|c| c["verdict"].as_str().unwrap()).collect();
    assert!(verdicts.iter().all(|v| ["reproduced", "not_reproduced", "not_tested"].contains(v)), "{verdicts:?}");
    let count = |v: &str| verdicts.iter().filter(|&&x| x == v).count();
    // The closing line counts the verdicts the summary holds, whatever they are.
    let reproduced = count("reproduced");
    assert!(claims_line.contains(&format!(": {reproduced} of 11 claims reproduced")), "{claims_line} vs {verdicts:?}");
    assert!(
        summary["comparisons"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c["method"] == "apple-cont-linf" && c["baseline"] == "applr")
    );
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for s in [
        "## What was run",
        "## Training",
        "## Test runs",
        "## The paper's claims",
        "outperforms APPLR in 29 %",
        "![Fig. 3](figure3.png)",
    ] {
        assert!(report.contains(s), "report has {s}");
    }
    // The report's claims table gives each claim the summary's verdict, in the same order.
    let table = report.split("## The paper's claims").nth(1).unwrap().split("\n## ").next().unwrap();
    let rows: Vec<&str> = table.lines().filter(|l| l.starts_with("| ") && !l.starts_with("| claim")).collect();
    assert_eq!(rows.len(), 11, "{table}");
    for (row, v) in rows.iter().zip(&verdicts) {
        let shown = match *v {
            "reproduced" => "| **reproduced** |",
            "not_reproduced" => "| **not reproduced** |",
            _ => "| not tested |",
        };
        assert!(row.ends_with(shown), "{row} vs {v}");
    }

    // Interrupted mid-write: a partial line. The next run removes it, trains and runs nothing.
    std::fs::write(dir.join("runs.jsonl"), format!("{runs}{{\"method\":\"theta1\",\"wor")).unwrap();
    let o = appl(&args);
    assert!(o.status.success(), "{}", text(&o));
    let out = text(&o);
    assert!(out.contains("removing a partial last line"), "{out}");
    assert_eq!(out.matches(": trained (").count(), 6, "{out}");
    assert!(out.contains("runs: all 14 done, skipping"), "{out}");
    assert_eq!(std::fs::read_to_string(dir.join("runs.jsonl")).unwrap(), runs);

    // The stored runs were sampled: continuing them by the mean would mix two policies.
    let mut mean = args.to_vec();
    mean.extend(["--deploy", "mean"]);
    let o = appl(&mean);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("deployed with --deploy sample, this study uses --deploy mean"), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(dir.join("runs.jsonl")).unwrap(), runs, "nothing written");
    // Nor may it continue in the other physics.
    let mut ideal = args.to_vec();
    ideal.extend(["--physics", "ideal"]);
    let o = appl(&ideal);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("trained with --physics jackal"), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(dir.join("runs.jsonl")).unwrap(), runs, "nothing written");
    // Nor with other feedback bins: the trained models have equal bins.
    let mut quantile = args.to_vec();
    quantile.extend(["--bins", "quantile"]);
    let o = appl(&quantile);
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("was trained with equal bins"), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(dir.join("runs.jsonl")).unwrap(), runs, "nothing written");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn reproduce_refuses_bad_plans_naming_the_flag() {
    for (args, expect) in [
        (vec!["--levels", "2,2"], "listed twice"),
        (vec!["--levels", "2,seven"], "--levels"),
        (vec!["--runs", "0"], "--runs must be at least 1"),
        (vec!["--apple-budget", "0"], "--apple-budget must be at least 1"),
        (vec!["--threads", "0"], "--threads must be at least 1"),
        (vec!["--bins", "median"], "--bins"),
        (vec!["--bins", "0,x,2"], "--bins"),
    ] {
        let mut a = vec!["reproduce", "--out", "/nonexistent/never-created"];
        a.extend(args);
        let o = appl(&a);
        assert!(!o.status.success());
        assert!(text(&o).contains(expect), "{expect}: {}", text(&o));
    }
}

#[test]
fn reproduce_slurm_dry_run_prints_every_job_and_refuses_bad_options() {
    let dir = std::env::temp_dir().join(format!("appl-reproduce-slurm-dry-{}", std::process::id()));
    let d = dir.to_str().unwrap();
    let plan = ["reproduce", "--out", d, "--levels", "2,inf", "--worlds", "barn:250,barn:251", "--runs", "3"];
    let with = |extra: &[&str]| {
        let mut a = plan.to_vec();
        a.extend(extra);
        appl(&a)
    };
    let o = with(&[
        "--slurm",
        "--cpus-per-task",
        "4",
        "--shards",
        "5",
        "--partition",
        "cpu",
        "--time",
        "1-12:00",
        "--dry-run",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    // 6 models to train, one array of 5 shards, the report: 8 scripts.
    assert!(out.contains("would submit the study in"), "{out}");
    assert!(out.contains("as 8 Slurm jobs: 6 of 6 models to train, 42 test runs missing"), "{out}");
    assert_eq!(out.matches("#!/bin/bash").count(), 8, "{out}");
    assert_eq!(out.matches("#SBATCH --cpus-per-task=4\n").count(), 8, "{out}");
    assert_eq!(out.matches("#SBATCH --partition=cpu\n").count(), 8, "{out}");
    assert_eq!(out.matches("#SBATCH --time=1-12:00\n").count(), 8, "{out}");
    assert!(out.contains("#SBATCH --array=0-4\n"), "{out}");
    // Every value of the plan is spelled out for the jobs, threads = the job's CPUs.
    assert!(out.contains("--levels 2,inf --apple-budget 1000 --appli-budget 1000 --applr-budget 2500 --worlds barn:250,barn:251 --runs 3 --seed 0 --threads 4 --train-tier faithful --deploy sample --physics jackal --slurm-stage train:apple-cont-linf\n"), "{out}");
    assert!(out.contains("--slurm-stage runs:\"$SLURM_ARRAY_TASK_ID\"/5\n"), "{out}");
    // --bins goes to every job, and only APPLE trains with it (the jobs forward the plan).
    let o = with(&["--bins", "quantile", "--slurm", "--cpus-per-task", "4", "--dry-run"]);
    assert!(o.status.success(), "{}", text(&o));
    let binned = String::from_utf8_lossy(&o.stdout);
    assert_eq!(binned.matches(" --bins quantile").count(), 8, "{binned}");
    // The array waits for every trainer; the report for them and the array.
    assert!(out.contains("--dependency=afterok:${APPL_TRAIN_APPLE_DISC_L2}:${APPL_TRAIN_APPLE_CONT_L2}:${APPL_TRAIN_APPLE_DISC_LINF}:${APPL_TRAIN_APPLE_CONT_LINF}:${APPL_TRAIN_APPLI}:${APPL_TRAIN_APPLR} --kill-on-invalid-dep=yes"), "{out}");
    assert!(out.contains(":${APPL_TRAIN_APPLR}:${APPL_RUNS} --kill-on-invalid-dep=yes"), "{out}");
    assert!(!dir.exists(), "a dry run writes nothing");

    for (extra, expect) in [
        (vec!["--slurm", "--dry-run"], "--slurm needs --cpus-per-task"),
        (
            vec!["--slurm", "--cpus-per-task", "2", "--threads", "3", "--dry-run"],
            "--threads 3 and --cpus-per-task 2 differ",
        ),
        (vec!["--slurm", "--cpus-per-task", "0", "--dry-run"], "--cpus-per-task must be at least 1"),
        (vec!["--slurm", "--cpus-per-task", "2", "--time", "2h", "--dry-run"], "--time 2h"),
        (vec!["--slurm", "--cpus-per-task", "2", "--partition", "a b", "--dry-run"], "--partition \"a b\""),
        (vec!["--slurm", "--cpus-per-task", "2", "--sbatch-option=qos", "--dry-run"], "starts with -"),
        (vec!["--slurm", "--cpus-per-task", "2", "--shards", "0", "--dry-run"], "--shards must be between 1 and 1000"),
        (
            vec!["--slurm", "--cpus-per-task", "2", "--sbatch-option=--cpus-per-task=64", "--dry-run"],
            "appl sets this option itself",
        ),
        (vec!["--slurm", "--cpus-per-task", "2", "--sbatch-option=-c8", "--dry-run"], "appl sets this option itself"),
        (vec!["--slurm", "--threads", "0", "--dry-run"], "--threads must be at least 1"),
        (vec!["--partition", "cpu"], "--slurm"),
        (vec!["--slurm-stage", "runs:3/3"], "shard 3 of 3 does not exist"),
        (vec!["--slurm-stage", "walk"], "expected train:MODEL or runs:I/N"),
    ] {
        let o = with(&extra);
        assert!(!o.status.success(), "{extra:?}: {}", text(&o));
        assert!(text(&o).contains(expect), "{extra:?}: {expect}: {}", text(&o));
    }
    let o = appl(&["reproduce", "--out", d, "--worlds", "barn:42,barn:42"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--worlds barn:42,barn:42: a world is listed twice"), "{}", text(&o));
    assert!(!dir.exists(), "a refused plan writes nothing");
}
