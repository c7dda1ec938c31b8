//! `appl fidelity` in miniature: both tiers on two easy worlds, the table per set, resuming from
//! runs.jsonl (also after a line cut short), and bad input named.

use std::path::PathBuf;
use std::process::{Command, Output};

fn fidelity(out: &PathBuf, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_appl"))
        .args(["fidelity", "--world", "barn:251,barn:257", "--runs", "2", "--random-sets", "1", "--threads", "2"])
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .expect("appl runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn both_tiers_are_compared_per_set_and_a_rerun_resumes() {
    let out = std::env::temp_dir().join(format!("appl-fidelity-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let first = fidelity(&out, &[]);
    assert!(first.status.success(), "{}", text(&first.stderr));
    let table: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("table.json")).unwrap()).unwrap();
    let rows = table["rows"].as_array().unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r["set"].as_str().unwrap()).collect();
    assert_eq!(names, ["theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "theta7", "random1"]);
    for r in rows {
        assert_eq!((r["runs"].as_u64(), r["worlds"].as_u64()), (Some(4), Some(2)), "{r}");
        for q in ["success", "collision", "time_s", "switches"] {
            let p = r[q]["p"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&p), "{q}: {r}");
        }
    }
    // 8 sets × 2 worlds × 2 runs × 2 tiers, one line each.
    let runs = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    assert_eq!(runs.lines().count(), 64);
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert_eq!(md, text(&first.stdout));
    assert!(md.contains("| theta4 | 4 |") && md.contains("- random1: "), "{md}");

    // A re-run runs nothing and gives the same table.
    let again = fidelity(&out, &[]);
    assert!(again.status.success());
    assert!(text(&again.stderr).contains("0 jobs to run, 64 already"), "{}", text(&again.stderr));
    assert_eq!(text(&again.stdout), md);

    // A last line cut short by an interruption is dropped and its job run again, identically.
    let cut = &runs[..runs.len() - 10];
    std::fs::write(out.join("runs.jsonl"), cut).unwrap();
    let resumed = fidelity(&out, &[]);
    assert!(resumed.status.success(), "{}", text(&resumed.stderr));
    assert!(text(&resumed.stderr).contains("1 jobs to run, 63 already"), "{}", text(&resumed.stderr));
    assert_eq!(text(&resumed.stdout), md);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn too_few_runs_and_a_damaged_run_file_are_refused() {
    let out = std::env::temp_dir().join(format!("appl-fidelity-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let one = Command::new(env!("CARGO_BIN_EXE_appl")).args(["fidelity", "--runs", "1"]).output().unwrap();
    assert!(!one.status.success() && text(&one.stderr).contains("--runs"), "{}", text(&one.stderr));
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("runs.jsonl"), "{\"set\": 1}\n{}\n").unwrap();
    let bad = fidelity(&out, &[]);
    assert!(!bad.status.success() && text(&bad.stderr).contains("runs.jsonl line 1"), "{}", text(&bad.stderr));
    let _ = std::fs::remove_dir_all(&out);
}
