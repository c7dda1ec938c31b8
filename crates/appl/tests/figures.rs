//! `appl figures`: the README's published figures agree with the committed result files, and a
//! README that gets one wrong is refused, naming the figure, its value and the data's.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn figures(args: &[&str]) -> Output {
    let results = repo().join("docs/results");
    Command::new(env!("CARGO_BIN_EXE_appl"))
        .arg("figures")
        .arg("--results")
        .arg(&results)
        .args(args)
        .output()
        .expect("appl runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("appl-figures-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn readme() -> String {
    std::fs::read_to_string(repo().join("README.md")).unwrap()
}

#[test]
fn the_readme_agrees_with_the_committed_results() {
    let readme = repo().join("README.md");
    let out = figures(&["--check", readme.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    // Each figure is printed with its value and source file.
    let line = stdout.lines().find(|l| l.starts_with("default-dwa.success ")).expect("default-dwa.success printed");
    assert!(line.contains(" 84.9 ") && line.ends_with("default-dwa-barn-all-10runs.jsonl"), "{line}");
    assert!(stdout.contains("agrees with"), "{stdout}");
}

#[test]
fn a_doctored_readme_value_is_named_with_both_values_and_write_restores_it() {
    let dir = temp_dir("doctored");
    let path = dir.join("README.md");
    let original = readme();
    let doctored = original.replacen("success **84.9 %**", "success **85.9 %**", 1).replacen(
        "| APPLR | 40 000 steps (1 373 episodes) | 40.2 min | 87.4 % |",
        "| APPLR | 40 000 steps (1 373 episodes) | 40.2 min | 78.4 % |",
        1,
    );
    assert_ne!(doctored, original);
    std::fs::write(&path, &doctored).unwrap();
    let out = figures(&["--check", path.to_str().unwrap()]);
    assert!(!out.status.success(), "a wrong README passed");
    let stderr = text(&out.stderr);
    assert!(stderr.contains("in 2 place(s)"), "{stderr}");
    let line = |figure: &str| {
        stderr
            .lines()
            .find(|l| l.contains(&format!("figure {figure}:")))
            .unwrap_or_else(|| panic!("{figure}: {stderr}"))
    };
    let success = line("default-dwa.success");
    assert!(success.contains("`85.9`") && success.contains("`84.9`"), "{success}");
    assert!(success.contains("default-dwa-barn-all-10runs.jsonl"), "{success}");
    let applr = line("baselines-test.applr.success");
    assert!(applr.contains("`78.4`") && applr.contains("`87.4`"), "{applr}");
    // The line number points at the doctored value.
    let line_no = doctored.lines().position(|l| l.contains("**85.9 %**")).unwrap() + 1;
    assert!(success.contains(&format!("README.md:{line_no}: ")), "{success} (expected line {line_no})");

    let out = figures(&["--write", path.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("rewrote baselines-test, default-dwa"), "{}", text(&out.stdout));
    assert!(std::fs::read_to_string(&path).unwrap() == original, "--write did not restore the README");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn changed_wording_and_missing_markers_are_reported() {
    let dir = temp_dir("wording");
    let path = dir.join("README.md");
    let reworded = readme().replacen("17 worlds never solved", "17 worlds never finished", 1);
    std::fs::write(&path, &reworded).unwrap();
    let out = figures(&["--check", path.to_str().unwrap()]);
    let stderr = text(&out.stderr);
    assert!(!out.status.success() && stderr.contains("block default-dwa: the file reads `finished"), "{stderr}");

    let unmarked =
        readme().replacen("<!-- figure:quick-switching -->", "", 1).replacen("<!-- /figure:quick-switching -->", "", 1);
    std::fs::write(&path, &unmarked).unwrap();
    let out = figures(&["--check", path.to_str().unwrap()]);
    let stderr = text(&out.stderr);
    assert!(!out.status.success() && stderr.contains("no `<!-- figure:quick-switching -->`"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_missing_or_malformed_result_file_is_an_error_naming_it() {
    let dir = temp_dir("results");
    let out = Command::new(env!("CARGO_BIN_EXE_appl")).args(["figures", "--results"]).arg(&dir).output().unwrap();
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("default-dwa-barn-all-10runs.jsonl"), "{}", text(&out.stderr));

    let good = std::fs::read_to_string(repo().join("docs/results/default-dwa-barn-all-10runs.jsonl")).unwrap();
    let broken = good.replacen("\"success\":true", "\"success\":\"yes\"", 1);
    std::fs::write(dir.join("default-dwa-barn-all-10runs.jsonl"), broken).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_appl")).args(["figures", "--results"]).arg(&dir).output().unwrap();
    let stderr = text(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("default-dwa-barn-all-10runs.jsonl line 1: no `success` boolean"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
