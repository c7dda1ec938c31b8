//! Exact resume of training (issue 16, item 5), as a user meets it: real processes, real files,
//! `kill -9` at random moments. A resumed run ends with the model a run that never stopped
//! writes, byte for byte.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn appl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_appl")).args(args).output().expect("appl runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("appl-resume-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Small rounds and warm-up so a few hundred signals exercise every part of a run.
fn hyper_file(dir: &Path) -> String {
    let f = dir.join("hyper.toml");
    std::fs::write(&f, "warmup_samples = 32\nbatch_size = 32\nround_periods = 10\n").unwrap();
    f.to_string_lossy().into_owned()
}

fn train_args(method: &str, levels: &str, hyper: &str, feedback: u64, out: &Path) -> Vec<String> {
    [
        "train",
        "--method",
        method,
        "--levels",
        levels,
        "--world",
        "barn:0,barn:7",
        "--seed",
        "3",
        "--threads",
        "2",
        "--hyper",
        hyper,
        "--checkpoint-every",
        "40",
        "--quiet",
        "--feedback",
        &feedback.to_string(),
        "--out",
        &out.to_string_lossy(),
    ]
    .map(String::from)
    .to_vec()
}

/// Kill attempts per test: `default`, or `APPL_CRASH_KILLS` (the long run: 20).
fn attempts(default: usize) -> usize {
    std::env::var("APPL_CRASH_KILLS").ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

/// A budget long enough for `attempts(6)` kills to land: 200 signals, more for the long run.
fn budget() -> u64 {
    200 * (attempts(6) as u64 / 6).max(1)
}

fn train(args: &[String], resume: bool) -> Output {
    let mut a: Vec<&str> = args.iter().map(String::as_str).collect();
    if resume {
        a.push("--resume");
    }
    appl(&a)
}

fn model(dir: &Path) -> Vec<u8> {
    std::fs::read(dir.join("model.safetensors")).unwrap()
}

fn card(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("model.json")).unwrap()).unwrap()
}

#[test]
fn a_continuous_run_to_half_its_budget_resumed_to_the_whole_writes_the_same_model() {
    let dir = temp_dir("split");
    let hyper = hyper_file(&dir);
    let (one, split) = (dir.join("one"), dir.join("split"));
    let whole = train(&train_args("apple-cont", "inf", &hyper, 200, &one), false);
    assert!(whole.status.success(), "{}", stderr(&whole));
    // 120 signals: a multiple of a round's 20, so the half run's rounds are the whole run's.
    let half = train(&train_args("apple-cont", "inf", &hyper, 120, &split), false);
    assert!(half.status.success(), "{}", stderr(&half));
    let state = &card(&split)["resume"];
    let in_flight: Vec<u64> = state["round"]["collectors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["in_flight"].as_array().unwrap().len() as u64)
        .collect();
    assert!(in_flight.iter().any(|&n| n > 0), "no episode in flight at the split: {in_flight:?}");
    assert!(state["round"]["pending_updates"].as_u64().unwrap() > 0, "{state}");
    assert_ne!(model(&split), model(&one));
    let rest = train(&train_args("apple-cont", "inf", &hyper, 200, &split), true);
    assert!(rest.status.success(), "{}", stderr(&rest));
    assert!(model(&split) == model(&one), "the resumed model differs from the one of a run that never stopped");
    // Only the newest learner state stays beside the card; every chunk it names is there.
    let states: Vec<_> = std::fs::read_dir(&split)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("resume-"))
        .collect();
    assert_eq!(states.len(), 1);
    let c = card(&split);
    let chunks = c["resume"]["chunks"].as_array().unwrap();
    let samples: u64 = chunks.iter().map(|k| k["samples"].as_u64().unwrap()).sum();
    assert_eq!(samples, c["progress"]["feedback"].as_u64().unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Runs `args` into `out`, killing it (SIGKILL) at up to `attempts` pseudo-random moments and
/// resuming each time, then lets it finish; returns how many kills landed. After each kill the
/// directory holds a complete checkpoint or none yet.
fn kill_and_resume(args: &[String], out: &Path, attempts: usize, mut state: u64) -> usize {
    let mut kills = 0;
    let mut saved = 0;
    for attempt in 0..attempts {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let wait_ms = 1500 + state % 6000;
        let mut a: Vec<&str> = args.iter().map(String::as_str).collect();
        if out.join("model.json").exists() {
            a.push("--resume");
        }
        let mut child = Command::new(env!("CARGO_BIN_EXE_appl")).args(&a).spawn().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(wait_ms));
        if child.try_wait().unwrap().is_some() {
            break;
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        kills += 1;
        if out.join("model.json").exists() {
            // Nothing saved is lost: the card's counter never goes back.
            let now = card(out)["progress"]["feedback"].as_u64().unwrap();
            assert!(now >= saved, "attempt {attempt}: the checkpoint went back from {saved} to {now} feedback");
            saved = now;
            let run = appl(&["run", "--world", "barn:0", "--runs", "1", "--policy", &out.to_string_lossy(), "--json"]);
            // The deployable weights are renamed before the card; a kill between the two leaves
            // the old card and new weights, which `run` refuses and the resume rewrites.
            let refused = stderr(&run).contains("the card expects");
            assert!(run.status.success() || refused, "attempt {attempt}: {}", stderr(&run));
        }
    }
    let end = train(args, out.join("model.json").exists());
    assert!(end.status.success(), "{}", stderr(&end));
    kills
}

#[test]
fn kill_9_at_random_moments_then_resume_ends_with_the_model_of_a_run_that_never_stopped() {
    let dir = temp_dir("kill");
    let hyper = hyper_file(&dir);
    let (one, killed) = (dir.join("one"), dir.join("killed"));
    let whole = train(&train_args("apple-disc", "3", &hyper, budget(), &one), false);
    assert!(whole.status.success(), "{}", stderr(&whole));
    let kills = kill_and_resume(
        &train_args("apple-disc", "3", &hyper, budget(), &killed),
        &killed,
        attempts(6),
        0x2545_f491_4f6c_dd1d,
    );
    eprintln!("train (discrete APPLE): {kills} of {} kills landed, the model is the same", attempts(6));
    assert!(kills >= 2, "only {kills} kills landed");
    assert!(model(&killed) == model(&one), "after {kills} kills the model differs from a run that never stopped");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn applr_killed_and_resumed_ends_with_the_model_of_a_run_that_never_stopped() {
    let dir = temp_dir("applr");
    let hyper = dir.join("applr.toml");
    std::fs::write(&hyper, "warmup_steps = 24\nround_steps = 10\n[td3]\nhidden = [32, 32]\nbatch_size = 16\n").unwrap();
    let hyper = hyper.to_string_lossy().into_owned();
    let (one, killed) = (dir.join("one"), dir.join("killed"));
    let whole = train(&train_args("applr", "3", &hyper, budget(), &one), false);
    assert!(whole.status.success(), "{}", stderr(&whole));
    let c = card(&one);
    assert!(c["resume"]["chunks"][0]["file"].as_str().unwrap().starts_with("replay/"), "{c}");
    let kills = kill_and_resume(
        &train_args("applr", "3", &hyper, budget(), &killed),
        &killed,
        attempts(4),
        0x9e37_79b9_7f4a_7c15,
    );
    eprintln!("train (APPLR): {kills} of {} kills landed, the model is the same", attempts(4));
    assert!(kills >= 1, "no kill landed");
    assert!(model(&killed) == model(&one), "after {kills} kills the APPLR model differs from a run that never stopped");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_resume_refuses_another_thread_count_and_damaged_resume_files_naming_them() {
    let dir = temp_dir("refuse");
    let hyper = hyper_file(&dir);
    let out = dir.join("m");
    let args = train_args("apple-disc", "3", &hyper, 80, &out);
    let first = train(&args, false);
    assert!(first.status.success(), "{}", stderr(&first));
    let more = |threads: &str| {
        let mut a = train_args("apple-disc", "3", &hyper, 120, &out);
        let i = a.iter().position(|x| x == "--threads").unwrap();
        a[i + 1] = threads.into();
        train(&a, true)
    };
    let other = more("1");
    assert!(!other.status.success() && stderr(&other).contains("--threads 2"), "{}", stderr(&other));
    // A damaged chunk: its length and hash no longer match the card.
    let c = card(&out);
    let chunk = out.join(c["resume"]["chunks"][0]["file"].as_str().unwrap());
    let mut bytes = std::fs::read(&chunk).unwrap();
    let n = bytes.len();
    bytes[n - 3] ^= 0x40;
    std::fs::write(&chunk, &bytes).unwrap();
    let damaged = more("2");
    assert!(
        !damaged.status.success() && stderr(&damaged).contains("chunk-000001.bin") && stderr(&damaged).contains("hash"),
        "{}",
        stderr(&damaged)
    );
    // A missing learner state names its file.
    bytes[n - 3] ^= 0x40;
    std::fs::write(&chunk, &bytes).unwrap();
    std::fs::remove_file(out.join(c["resume"]["learner"]["file"].as_str().unwrap())).unwrap();
    let missing = more("2");
    assert!(!missing.status.success() && stderr(&missing).contains("resume-"), "{}", stderr(&missing));
    std::fs::remove_dir_all(&dir).unwrap();
}
