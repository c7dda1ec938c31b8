//! One libFuzzer entry point for every target: `APPL_FUZZ_TARGET=NAME cargo +nightly fuzz run fuzz`
//! (run.sh). One binary instead of twelve keeps the instrumented build to one link.

#![no_main]

use std::sync::OnceLock;

static TARGET: OnceLock<appl_fuzz::Target> = OnceLock::new();

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let target = TARGET.get_or_init(|| {
        let name = std::env::var("APPL_FUZZ_TARGET").expect("set APPL_FUZZ_TARGET to one of appl_fuzz::TARGETS");
        appl_fuzz::target(&name).unwrap_or_else(|| panic!("unknown target {name}"))
    });
    target(data);
});
