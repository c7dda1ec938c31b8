//! `appl teach` in real headless Chromium: runs `e2e/teach.mjs` (playwright-core driving
//! Debian's chromium) against this build. Needs `/usr/bin/chromium` (or $CHROMIUM) and
//! `npm ci --prefix e2e`; without them the test says so and passes, unless
//! APPL_REQUIRE_BROWSER=1 (as `.ci/run` sets), where it fails.

use std::path::Path;
use std::process::Command;

#[test]
fn teaching_in_headless_chromium_records_a_bad_press_pauses_when_hidden_and_deploys() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    let playwright = root.join("e2e/node_modules/playwright-core");
    let required = std::env::var_os("APPL_REQUIRE_BROWSER").is_some_and(|v| v == "1");
    let missing: Vec<String> = [
        (!Path::new(&chromium).exists()).then(|| format!("{chromium} (apt-get install chromium)")),
        (!playwright.exists()).then(|| "e2e/node_modules (npm ci --prefix e2e)".to_string()),
        Command::new("node").arg("--version").output().is_err().then(|| "node".to_string()),
    ]
    .into_iter()
    .flatten()
    .collect();
    if !missing.is_empty() {
        assert!(!required, "APPL_REQUIRE_BROWSER=1 but missing: {}", missing.join(", "));
        eprintln!("skipped: missing {} (.ci/run installs them)", missing.join(", "));
        return;
    }
    let out = Command::new("node")
        .arg(root.join("e2e/teach.mjs"))
        .current_dir(root.join("e2e"))
        .env("APPL_BIN", env!("CARGO_BIN_EXE_appl"))
        .env("CHROMIUM", &chromium)
        .output()
        .expect("node runs");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "the browser test failed:\n{text}");
    assert!(text.contains("e2e: passed"), "{text}");
}
