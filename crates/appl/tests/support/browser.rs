//! An `e2e/*.mjs` script (playwright-core driving Debian's headless Chromium) run by a test.
//! Needs `/usr/bin/chromium` (or $CHROMIUM), `npm ci --prefix e2e` and node; without them the
//! test says what is missing and passes, unless APPL_REQUIRE_BROWSER=1 (as `.ci/run` sets),
//! where it fails.

use std::path::{Path, PathBuf};
use std::process::Command;

/// What a script prints on stdout and stderr together, once it exited successfully and printed
/// `passed`; `None` when the browser's prerequisites are missing (and not required).
pub fn run_e2e(script: &str, args: &[&str], env: &[(&str, &str)], passed: &str) -> Option<String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    let missing: Vec<String> = [
        (!Path::new(&chromium).exists()).then(|| format!("{chromium} (apt-get install chromium)")),
        (!root.join("e2e/node_modules/playwright-core").exists())
            .then(|| "e2e/node_modules (npm ci --prefix e2e)".to_string()),
        Command::new("node").arg("--version").output().is_err().then(|| "node".to_string()),
    ]
    .into_iter()
    .flatten()
    .collect();
    if !missing.is_empty() {
        let required = std::env::var_os("APPL_REQUIRE_BROWSER").is_some_and(|v| v == "1");
        assert!(!required, "APPL_REQUIRE_BROWSER=1 but missing: {}", missing.join(", "));
        eprintln!("the browser part skipped: missing {} (.ci/run installs them)", missing.join(", "));
        return None;
    }
    let e2e: PathBuf = root.join("e2e");
    let out = Command::new("node")
        .arg(e2e.join(script))
        .args(args)
        .current_dir(&e2e)
        .env("CHROMIUM", &chromium)
        .envs(env.iter().copied())
        .output()
        .expect("node runs");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "e2e/{script} failed:\n{text}");
    assert!(text.contains(passed), "e2e/{script} did not print {passed:?}:\n{text}");
    Some(text)
}
