//! Crash tests (issue 19, part 2): `appl reproduce` and `appl teach` killed (SIGKILL) at random
//! moments and started again; and writes on a full disk (a small tmpfs). After every kill each
//! file is whole — JSON parses, safetensors hold every byte their header names, JSON lines are
//! whole but for a last line cut short — nothing already saved is lost (logs keep their whole
//! lines as a prefix, model counters never go back), and the run started again finishes.
//! `appl train`'s kill tests are in `resume.rs`.
//!
//! `APPL_CRASH_KILLS` sets the kills per test (default: a few, so the suite stays short, and the
//! study's kill test, minutes long, only then; `APPL_CRASH_KILLS=20` is the long run the
//! README's figures come from). The full-disk test
//! mounts a tmpfs, which needs root; without it the test says why and passes, unless
//! `APPL_REQUIRE_TMPFS=1` (as `.ci/run` sets when root), where it fails.

mod support;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};
use support::{Server, Teacher, temp_dir};

fn appl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_appl")).args(args).output().expect("appl runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn kills(default: usize) -> usize {
    std::env::var("APPL_CRASH_KILLS").ok().and_then(|s| s.parse().ok()).unwrap_or(default)
}

/// xorshift64: the kill moments, reproducible from the seed printed.
fn next(state: &mut u64) -> u64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    *state
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else { return out };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(files(&p));
        } else {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// A temporary file a writer renames into place (its leftovers after a kill are not the file).
fn is_temp(p: &Path) -> bool {
    p.file_name().unwrap().to_string_lossy().contains(".tmp")
}

/// Whether a safetensors file holds every byte its header names.
fn safetensors_whole(bytes: &[u8]) -> Result<(), String> {
    let n = u64::from_le_bytes(bytes.get(..8).ok_or("shorter than its header length")?.try_into().unwrap()) as usize;
    let header = bytes.get(8..8 + n).ok_or("the header is cut")?;
    let v: Value = serde_json::from_slice(header).map_err(|e| format!("header: {e}"))?;
    let end = v
        .as_object()
        .ok_or("the header is not an object")?
        .iter()
        .filter(|(k, _)| *k != "__metadata__")
        .filter_map(|(_, t)| t["data_offsets"][1].as_u64())
        .max()
        .unwrap_or(0) as usize;
    if bytes.len() != 8 + n + end {
        return Err(format!("{} bytes, the header names {}", bytes.len(), 8 + n + end));
    }
    Ok(())
}

/// Every file under `dir` is a whole version of itself; returns the problems.
fn check_whole(dir: &Path) -> Vec<String> {
    let mut bad = Vec::new();
    for f in files(dir) {
        if is_temp(&f) {
            continue;
        }
        let name = f.display().to_string();
        let bytes = std::fs::read(&f).unwrap();
        let ext = f.extension().map(|e| e.to_string_lossy().into_owned()).unwrap_or_default();
        match ext.as_str() {
            "json" => {
                if let Err(e) = serde_json::from_slice::<Value>(&bytes) {
                    bad.push(format!("{name}: {e}"));
                }
            }
            "jsonl" => {
                let whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
                for (i, line) in String::from_utf8_lossy(&bytes[..whole]).lines().enumerate() {
                    if let Err(e) = serde_json::from_str::<Value>(line) {
                        bad.push(format!("{name}: line {}: {e}", i + 1));
                    }
                }
            }
            "safetensors" => {
                if let Err(e) = safetensors_whole(&bytes) {
                    bad.push(format!("{name}: {e}"));
                }
            }
            "png" if !bytes.ends_with(&[0x49, 0x45, 0x4e, 0x44, 0xae, 0x42, 0x60, 0x82]) => {
                bad.push(format!("{name}: no IEND chunk at the end"));
            }
            "svg" if !String::from_utf8_lossy(&bytes).trim_end().ends_with("</svg>") => {
                bad.push(format!("{name}: does not end with </svg>"));
            }
            _ => {}
        }
    }
    bad
}

/// The whole lines of a JSON-lines file.
fn whole_lines(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap_or_default();
    let whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    String::from_utf8(bytes[..whole].to_vec()).unwrap()
}

/// Each model card's counter under `dir` (`progress.KEY`), by card path.
fn progress(dir: &Path, key: &str) -> Vec<(PathBuf, u64)> {
    files(dir)
        .into_iter()
        .filter(|f| f.file_name().unwrap() == "model.json")
        .filter_map(|f| {
            let v: Value = serde_json::from_slice(&std::fs::read(&f).ok()?).ok()?;
            Some((f, v["progress"][key].as_u64()?))
        })
        .collect()
}

/// Nothing saved is lost: every counter `before` is still there, no smaller.
fn no_counter_went_back(before: &[(PathBuf, u64)], after: &[(PathBuf, u64)], when: &str) {
    for (f, n) in before {
        let now = after.iter().find(|(g, _)| g == f).map(|x| x.1);
        assert!(now.is_some_and(|m| m >= *n), "{when}: {} went from {n} to {now:?}", f.display());
    }
}

fn reproduce_args(out: &Path) -> Vec<String> {
    ["reproduce", "--out", out.to_str().unwrap()].iter().chain(support::TINY_STUDY).map(|a| a.to_string()).collect()
}

#[test]
fn reproduce_killed_at_random_moments_and_run_again_ends_with_the_study_of_a_run_that_never_stopped() {
    // A study, even a tiny one, takes minutes on 2 cores: this runs in the long run only.
    if std::env::var_os("APPL_CRASH_KILLS").is_none() {
        eprintln!("skipped: the study kill test runs with APPL_CRASH_KILLS=N (the README's long run)");
        return;
    }
    let n = kills(4);
    let dir = temp_dir("crash-reproduce");
    let (one, killed) = (dir.join("one"), dir.join("killed"));
    let one_args = reproduce_args(&one);
    let t0 = Instant::now();
    let o = appl(&one_args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", text(&o));
    let whole_ms = t0.elapsed().as_millis() as u64;
    let args = reproduce_args(&killed);
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let (mut landed, mut lines_before, mut counters) = (0, String::new(), Vec::new());
    // n kills that land: a try that comes after the study finished does not count (at most 2n tries).
    for attempt in 0..2 * n {
        if landed == n {
            break;
        }
        // Early moments more often: most of the study's files are written in its first part.
        let wait = 100 + next(&mut state) % (whole_ms / 2).max(200);
        let mut child = Command::new(env!("CARGO_BIN_EXE_appl"))
            .args(&args)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(wait));
        if child.try_wait().unwrap().is_some() {
            // It finished before the kill: start the study over for the next attempt.
            std::fs::remove_dir_all(&killed).unwrap();
            lines_before.clear();
            counters.clear();
            continue;
        }
        child.kill().unwrap();
        child.wait().unwrap();
        landed += 1;
        let bad = check_whole(&killed);
        assert!(bad.is_empty(), "kill {attempt} at {wait} ms: {bad:#?}");
        let lines = whole_lines(&killed.join("runs.jsonl"));
        assert!(lines.starts_with(&lines_before), "kill {attempt}: runs.jsonl lost whole lines it had");
        let now = progress(&killed, "feedback");
        no_counter_went_back(&counters, &now, &format!("kill {attempt}"));
        (lines_before, counters) = (lines, now);
    }
    let o = appl(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "after {landed} kills: {}", text(&o));
    assert!(check_whole(&killed).is_empty(), "{:#?}", check_whole(&killed));
    // The same runs (their order may differ) and the same model weights as a study that never stopped.
    let sorted = |d: &Path| {
        let mut l: Vec<String> = std::fs::read_to_string(d.join("runs.jsonl"))
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().retain(|k, _| !k.contains("wall"));
                v.to_string()
            })
            .collect();
        l.sort();
        l
    };
    assert_eq!(sorted(&killed), sorted(&one), "after {landed} kills the runs differ");
    for f in files(&one.join("models")).iter().filter(|f| f.extension().is_some_and(|e| e == "safetensors")) {
        if f.file_name().unwrap().to_string_lossy().starts_with("resume-") {
            continue;
        }
        let twin = killed.join(f.strip_prefix(&one).unwrap());
        assert!(std::fs::read(f).unwrap() == std::fs::read(&twin).unwrap(), "{} differs", twin.display());
    }
    eprintln!(
        "reproduce: {landed} of {n} kills landed (a whole study takes {whole_ms} ms); the study finished the same"
    );
    assert!(landed == n, "only {landed} of {n} kills landed in {} tries", 2 * n);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The teacher of a crash cycle: starts trials, presses `bad` and Save often, until `d` is up.
fn teach_for(t: &mut Teacher, d: Duration, state: &mut u64) {
    let mut last = Instant::now();
    t.pump(d, |t| {
        if t.state == "ready" || t.state == "between_trials" || t.state == "paused" {
            t.control("start");
            t.state = "starting".into();
        }
        if last.elapsed() >= Duration::from_millis(150) {
            last = Instant::now();
            if next(state).is_multiple_of(3) {
                t.control("save");
            } else if t.state == "teaching" {
                t.press_bad();
            }
        }
    });
}

#[test]
fn teach_killed_at_random_moments_then_resumed_keeps_every_saved_line_and_goes_on_teaching() {
    let n = kills(5);
    let dir = temp_dir("crash-teach");
    let session = dir.join("session");
    let s = session.to_str().unwrap().to_string();
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let (mut log_before, mut trials_before, mut cut_lines) = (String::new(), Vec::new(), 0);
    for k in 0..n {
        let base = ["--speed", "4", "--world", "barn:266", "--seed", "1"];
        let mut args: Vec<&str> = base.to_vec();
        args.extend(if k == 0 { ["--out", &s] } else { ["--resume", &s] });
        let mut server = Server::start(&args, &dir.join(format!("stderr-{k}.txt")));
        if k > 0 {
            let err = server.stderr_text();
            cut_lines += err.matches("was cut short").count();
        }
        let mut t = Teacher::connect(&server.addr);
        let wait = 300 + next(&mut state) % 2700;
        teach_for(&mut t, Duration::from_millis(wait), &mut state);
        server.child.kill().unwrap(); // SIGKILL
        server.child.wait().unwrap();
        let bad = check_whole(&session);
        assert!(bad.is_empty(), "kill {k} after {wait} ms: {bad:#?}");
        let log = whole_lines(&session.join("session.jsonl"));
        assert!(log.starts_with(&log_before), "kill {k}: session.jsonl lost lines it had");
        let now = progress(&session, "episodes");
        no_counter_went_back(&trials_before, &now, &format!("kill {k}"));
        // The model on disk loads (the card and its weights agree) or none was saved yet.
        if session.join("model.json").exists() {
            let run = appl(&["run", "--world", "barn:266", "--runs", "1", "--policy", &s, "--json"]);
            assert!(run.status.success() || text(&run).contains("the card expects"), "kill {k}: {}", text(&run));
        }
        (log_before, trials_before) = (log, now);
    }
    // Resumed once more: it says what it recovered, teaches a new label, saves, and the model deploys.
    let mut server = Server::start(
        &["--speed", "4", "--world", "barn:266", "--seed", "1", "--resume", &s],
        &dir.join("stderr-end.txt"),
    );
    let mut t = Teacher::connect(&server.addr);
    let trials_logged =
        log_before.lines().filter(|l| serde_json::from_str::<Value>(l).unwrap()["kind"] == "trial").count();
    t.control("start");
    let before = t.labels.len();
    t.until("a label after the last resume", Duration::from_secs(20), |v| v["type"] == "label");
    assert!(t.labels.len() > before);
    t.control("save");
    t.until("saved", Duration::from_secs(20), |v| v["type"] == "saved");
    assert!(server.alive(), "{}", server.stderr_text());
    drop(server);
    let log = whole_lines(&session.join("session.jsonl"));
    assert!(log.starts_with(&log_before), "the last resume lost lines");
    let resumes = log.lines().filter(|l| l.contains(r#""what":"resume""#)).count();
    assert_eq!(resumes, n, "one resume line per start after a kill");
    let run = appl(&["run", "--world", "barn:266", "--runs", "1", "--policy", &s, "--json"]);
    assert!(run.status.success(), "{}", text(&run));
    eprintln!(
        "teach: {n} kills survived, {trials_logged} trials and {} log lines kept, {cut_lines} cut last lines removed on resume",
        log_before.lines().count()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A tmpfs of `size` mounted on a fresh directory, unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(name: &str, size: &str) -> Result<Tmpfs, String> {
        let d = temp_dir(name);
        let o = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&d)
            .output()
            .map_err(|e| format!("mount: {e}"))?;
        if !o.status.success() {
            return Err(format!("mount -t tmpfs failed: {}", text(&o).trim()));
        }
        Ok(Tmpfs(d))
    }

    /// Fills the disk but for `leave` bytes.
    fn fill(&self, leave: u64) -> PathBuf {
        let filler = self.0.join("filler");
        let free = {
            let o = Command::new("df").args(["-B1", "--output=avail"]).arg(&self.0).output().unwrap();
            String::from_utf8_lossy(&o.stdout).lines().nth(1).unwrap().trim().parse::<u64>().unwrap()
        };
        // As much as fits, up to `free - leave` (the last page may not).
        let mut f = std::fs::File::create(&filler).unwrap();
        let (mut left, chunk) = (free.saturating_sub(leave), vec![0u8; 4096]);
        while left > 0 {
            let n = left.min(4096) as usize;
            if std::io::Write::write_all(&mut f, &chunk[..n]).is_err() {
                break;
            }
            left -= n as u64;
        }
        filler
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn tmpfs_or_skip(name: &str, size: &str) -> Option<Tmpfs> {
    let required = std::env::var_os("APPL_REQUIRE_TMPFS").is_some_and(|v| v == "1");
    match Tmpfs::mount(name, size) {
        Ok(t) => Some(t),
        Err(e) => {
            assert!(!required, "APPL_REQUIRE_TMPFS=1 but no tmpfs could be mounted: {e}");
            eprintln!("skipped: mounting a tmpfs needs root ({e})");
            None
        }
    }
}

#[test]
fn training_on_a_full_disk_fails_saying_so_and_leaves_the_previous_checkpoint_whole() {
    let Some(disk) = tmpfs_or_skip("full-train", "16m") else { return };
    let out = disk.0.join("m");
    let hyper = disk.0.join("hyper.toml");
    std::fs::write(&hyper, "warmup_samples = 32\nbatch_size = 32\nround_periods = 10\n").unwrap();
    let args = |feedback: &str| {
        [
            "train",
            "--method",
            "apple-disc",
            "--levels",
            "3",
            "--world",
            "barn:0",
            "--seed",
            "3",
            "--threads",
            "2",
            "--hyper",
            hyper.to_str().unwrap(),
            "--checkpoint-every",
            "40",
            "--quiet",
            "--feedback",
            feedback,
            "--out",
            out.to_str().unwrap(),
        ]
        .map(String::from)
        .to_vec()
    };
    let run = |a: Vec<String>, resume: bool| {
        let mut a: Vec<&str> = a.iter().map(String::as_str).collect::<Vec<_>>().clone();
        if resume {
            a.push("--resume");
        }
        appl(&a)
    };
    let first = run(args("80"), false);
    assert!(first.status.success(), "{}", text(&first));
    let snapshot = |d: &Path| -> Vec<(PathBuf, Vec<u8>)> {
        files(d).into_iter().filter(|f| !is_temp(f)).map(|f| (f.clone(), std::fs::read(&f).unwrap())).collect()
    };
    let before = snapshot(&out);
    let filler = disk.fill(2048);
    let full = run(args("200"), true);
    assert!(!full.status.success(), "training on a full disk succeeded: {}", text(&full));
    assert!(text(&full).contains("No space left on device"), "the failure does not say why: {}", text(&full));
    // The checkpoint on disk is the one before, byte for byte, and it still deploys and resumes.
    let card =
        snapshot(&out).into_iter().filter(|(f, _)| f.ends_with("model.json") || f.ends_with("model.safetensors"));
    for (f, bytes) in card {
        let old = before.iter().find(|(g, _)| *g == f).unwrap_or_else(|| panic!("{} is new", f.display()));
        assert!(old.1 == bytes, "{} changed on a full disk", f.display());
    }
    assert!(check_whole(&out).is_empty(), "{:#?}", check_whole(&out));
    let leftovers: Vec<_> = files(&disk.0).into_iter().filter(|f| is_temp(f)).collect();
    assert!(leftovers.is_empty(), "a failed write left its temporary file, holding the space: {leftovers:?}");
    std::fs::remove_file(filler).unwrap();
    let deploy = appl(&["run", "--world", "barn:0", "--runs", "1", "--policy", out.to_str().unwrap(), "--json"]);
    assert!(deploy.status.success(), "{}", text(&deploy));
    let rest = run(args("200"), true);
    assert!(rest.status.success(), "with space again the resume fails: {}", text(&rest));
}

#[test]
fn teaching_on_a_full_disk_says_so_keeps_the_last_checkpoint_and_the_log_stays_readable() {
    let Some(disk) = tmpfs_or_skip("full-teach", "16m") else { return };
    let session = disk.0.join("s");
    let s = session.to_str().unwrap().to_string();
    let base = ["--speed", "4", "--world", "barn:266", "--seed", "1"];
    let mut args = base.to_vec();
    args.extend(["--out", &s]);
    let err = disk.0.join("stderr.txt");
    let mut server = Server::start(&args, &err);
    let mut t = Teacher::connect(&server.addr);
    t.control("start");
    t.until("teaching", Duration::from_secs(10), |v| v["type"] == "state" && v["state"] == "teaching");
    t.until("a label", Duration::from_secs(10), |v| v["type"] == "label");
    t.control("save");
    t.until("saved", Duration::from_secs(10), |v| v["type"] == "saved");
    let card = std::fs::read(session.join("model.json")).unwrap();
    let weights = std::fs::read(session.join("model.safetensors")).unwrap();
    let filler = disk.fill(0);
    // Presses and labels keep coming; their lines cannot be written, and the page is told.
    for _ in 0..10 {
        t.pump(Duration::from_millis(150), |_| {});
        t.press_bad();
    }
    let log_error = |v: &Value| {
        v["type"] == "error" && v["message"].as_str().unwrap_or("").contains("the session log cannot be written")
    };
    if !t.errors.iter().any(log_error) {
        t.until("the log error", Duration::from_secs(10), log_error);
    }
    let save = t.control("save");
    let e = t.until("the save's reply", Duration::from_secs(10), |v| v["seq"] == save);
    assert_eq!(e["type"], "error", "saving on a full disk: {e}");
    assert!(e["message"].as_str().unwrap().contains("No space left on device"), "{e}");
    assert!(std::fs::read(session.join("model.json")).unwrap() == card, "the card changed on a full disk");
    assert!(std::fs::read(session.join("model.safetensors")).unwrap() == weights, "the weights changed");
    // Space again: teaching goes on, and the log it wrote reads back whole.
    std::fs::remove_file(filler).unwrap();
    t.pump(Duration::from_millis(1500), |t| {
        if t.state == "teaching" {
            t.press_bad();
        }
    });
    t.control("save");
    t.until("saved", Duration::from_secs(10), |v| v["type"] == "saved");
    assert!(server.alive(), "{}", server.stderr_text());
    server.child.kill().unwrap();
    server.child.wait().unwrap();
    drop(server);
    assert!(check_whole(&session).is_empty(), "{:#?}", check_whole(&session));
    let mut args = base.to_vec();
    args.extend(["--resume", &s]);
    let mut server = Server::start(&args, &disk.0.join("stderr-resume.txt"));
    let t = Teacher::connect(&server.addr);
    assert_eq!(t.role, "teacher");
    assert!(server.alive(), "{}", server.stderr_text());
}

#[test]
fn a_teaching_checkpoint_cut_between_its_weights_and_its_card_is_learned_again_from_the_log() {
    // A kill between the two renames of a save leaves new weights beside the old card.
    let dir = temp_dir("crash-teach-cut");
    let session = dir.join("s");
    let s = session.to_str().unwrap().to_string();
    let base = ["--speed", "4", "--world", "barn:266", "--seed", "1"];
    let mut args = base.to_vec();
    args.extend(["--out", &s]);
    let mut server = Server::start(&args, &dir.join("stderr.txt"));
    let mut t = Teacher::connect(&server.addr);
    t.control("start");
    t.until("a label", Duration::from_secs(20), |v| v["type"] == "label");
    t.control("save");
    t.until("saved", Duration::from_secs(20), |v| v["type"] == "saved");
    server.child.kill().unwrap();
    server.child.wait().unwrap();
    drop(server);
    let weights = session.join("model.safetensors");
    let mut bytes = std::fs::read(&weights).unwrap();
    let n = bytes.len();
    bytes[n - 5] ^= 0x01;
    std::fs::write(&weights, &bytes).unwrap();
    let mut args = base.to_vec();
    args.extend(["--resume", &s]);
    let server = Server::start(&args, &dir.join("stderr-resume.txt"));
    let err = server.stderr_text();
    assert!(err.contains("the model is learned again from the log's"), "{err}");
    let t = Teacher::connect(&server.addr);
    assert_eq!(t.role, "teacher");
    drop(server);
    std::fs::remove_dir_all(&dir).unwrap();
}
