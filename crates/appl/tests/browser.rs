//! `appl teach` in real headless Chromium: runs `e2e/teach.mjs` (playwright-core driving
//! Debian's chromium) against this build. Needs `/usr/bin/chromium` (or $CHROMIUM) and
//! `npm ci --prefix e2e`; without them the test says so and passes, unless
//! APPL_REQUIRE_BROWSER=1 (as `.ci/run` sets), where it fails.

#[path = "support/browser.rs"]
mod browser_support;

#[test]
fn teaching_in_headless_chromium_records_a_bad_press_pauses_when_hidden_and_deploys() {
    browser_support::run_e2e("teach.mjs", &[], &[("APPL_BIN", env!("CARGO_BIN_EXE_appl"))], "e2e: passed");
}
