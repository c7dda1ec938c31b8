//! One AFL++ entry point for every target: `APPL_FUZZ_TARGET=NAME cargo afl fuzz … target/release/fuzz`.
//! (One binary instead of twelve keeps the instrumented build to one link.)

fn main() {
    let name = std::env::var("APPL_FUZZ_TARGET").expect("set APPL_FUZZ_TARGET to one of appl_fuzz::TARGETS");
    let target = appl_fuzz::target(&name).unwrap_or_else(|| panic!("unknown target {name}"));
    afl::fuzz!(|data: &[u8]| {
        target(data);
    });
}
