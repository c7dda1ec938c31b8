#!/usr/bin/env bash
# Fuzzes every target with libFuzzer (cargo-fuzz, on the nightly toolchain the machine has),
# seeded from fuzz/seeds/TARGET (real files).
#   bash fuzz/run.sh smoke [SECONDS]   # CI: each target for SECONDS (default 30)
#   bash fuzz/run.sh long [RUNS]       # the README's figures: each target for RUNS inputs (default 1 000 000)
#   bash fuzz/run.sh smoke 30 protocol world_npy   # only these targets
# Fails if any target found a crash (a panic), a hang (an input over 1 s) or an input that took
# over 2 GiB; prints inputs, inputs per second, corpus size and peak memory per target.
# Findings stay in $APPL_FUZZ_OUT/TARGET (default /tmp/appl-fuzz-out) as crash-*, timeout-*,
# oom-* files; replay one with `cargo run --release --bin replay TARGET FILE`.
set -euo pipefail
cd "$(dirname "$0")"
mode="${1:-smoke}"; shift || true
amount="${1:-}"; [ $# -gt 0 ] && shift
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  targets=(world_npy world_json world_spec params library hyper nav_config model samples session_log runs protocol)
fi
case "$mode" in
  smoke) limit=("-max_total_time=${amount:-30}") ;;
  long) limit=("-runs=${amount:-1000000}") ;;
  *) echo "usage: run.sh smoke|long [SECONDS|RUNS] [TARGET…]"; exit 2 ;;
esac
toolchain="${APPL_FUZZ_TOOLCHAIN:-nightly}"
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
# No sanitizer (the targets are safe Rust; it doubles the speed), debug assertions and overflow
# checks on (an overflow on user input is a bug even where release builds would wrap).
flags=(--sanitizer none --debug-assertions --features libfuzzer)
cargo "+$toolchain" fuzz build "${flags[@]}" fuzz
out="${APPL_FUZZ_OUT:-/tmp/appl-fuzz-out}"
# Targets that read files write each input to a scratch file first: on a tmpfs that costs
# microseconds, on the disk milliseconds (14 411 against 164 inputs a second for `params`).
if [ -d /dev/shm ] && [ -w /dev/shm ]; then export TMPDIR=/dev/shm; fi
failed=0
printf '%-12s %12s %10s %8s %9s %s\n' target inputs inputs/s corpus "peak MiB" findings
for t in "${targets[@]}"; do
  rm -rf "${out:?}/$t"; mkdir -p "$out/$t/corpus"
  # -timeout=1: an input running over 1 s is a hang; memory capped at 2 GiB, in total and per malloc.
  status=0
  APPL_FUZZ_TARGET="$t" cargo "+$toolchain" fuzz run "${flags[@]}" fuzz "$out/$t/corpus" "seeds/$t" -- \
    "${limit[@]}" -timeout=1 -rss_limit_mb=2048 -malloc_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$out/$t/" >"$out/$t/fuzz.log" 2>&1 || status=$?
  stat() { awk -v k="stat::$1:" '$1==k {print $2}' "$out/$t/fuzz.log" | tail -1; }
  findings=$(find "$out/$t" -maxdepth 1 -type f \( -name 'crash-*' -o -name 'timeout-*' -o -name 'oom-*' -o -name 'leak-*' \) | wc -l)
  printf '%-12s %12s %10s %8s %9s %s\n' "$t" "$(stat number_of_executed_units)" "$(stat average_exec_per_sec)" \
    "$(find "$out/$t/corpus" -type f | wc -l)" "$(stat peak_rss_mb)" "$findings"
  if [ "$status" -ne 0 ] || [ "$findings" -ne 0 ]; then
    echo "  $t: libFuzzer exited $status with $findings finding(s) in $out/$t; its log ends:"
    tail -25 "$out/$t/fuzz.log" | sed 's/^/    /'
    failed=1
  fi
done
exit $failed
