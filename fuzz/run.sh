#!/usr/bin/env bash
# Fuzzes every target with AFL++ (cargo-afl), seeded from fuzz/seeds/TARGET (real files).
#   bash fuzz/run.sh smoke [SECONDS]   # CI: each target for SECONDS (default 30)
#   bash fuzz/run.sh long [EXECS]      # the README's figures: each target until EXECS inputs (default 1 000 000)
#   bash fuzz/run.sh smoke 30 protocol world_npy   # only these targets
# Fails if any target found a crash (a panic) or a hang (> 1 s); prints inputs tried per target.
# Findings stay in $APPL_FUZZ_OUT/TARGET (default /tmp/appl-fuzz-out): replay one with
#   APPL_FUZZ_TARGET=TARGET target/release/fuzz < FILE
set -euo pipefail
cd "$(dirname "$0")"
mode="${1:-smoke}"; shift || true
amount="${1:-}"; [ $# -gt 0 ] && shift
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  targets=(world_npy world_json world_spec params library hyper nav_config model samples session_log runs protocol)
fi
command -v cargo-afl >/dev/null 2>&1 || cargo install cargo-afl --locked
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
cargo afl build --release --features afl --bin fuzz
bin="$CARGO_TARGET_DIR/release/fuzz"
out="${APPL_FUZZ_OUT:-/tmp/appl-fuzz-out}"
export AFL_SKIP_CPUFREQ=1 AFL_I_DONT_CARE_ABOUT_MISSING_CRASHES=1 AFL_NO_UI=1 AFL_NO_AFFINITY=1 AFL_SKIP_BIN_CHECK=1
case "$mode" in
  smoke) limit=(-V "${amount:-30}") ;;
  long) limit=(-E "${amount:-1000000}") ;;
  *) echo "usage: run.sh smoke|long [SECONDS|EXECS] [TARGET…]"; exit 2 ;;
esac
failed=0
printf '%-12s %12s %10s %8s %7s %6s\n' target execs execs/s paths crashes hangs
for t in "${targets[@]}"; do
  rm -rf "${out:?}/$t"; mkdir -p "$out/$t"
  # -t 1000: an input running over 1 s is a hang; -m 2048: 2 GiB of memory at most.
  APPL_FUZZ_TARGET="$t" cargo afl fuzz "${limit[@]}" -t 1000 -m 2048 -i "seeds/$t" -o "$out/$t" -- "$bin" \
    >"$out/$t/afl.log" 2>&1 || { echo "afl-fuzz failed on $t:"; tail -30 "$out/$t/afl.log"; failed=1; continue; }
  stats="$out/$t/default/fuzzer_stats"
  get() { awk -F' *: *' -v k="$1" '$1==k {print $2}' "$stats"; }
  printf '%-12s %12s %10s %8s %7s %6s\n' "$t" "$(get execs_done)" "$(get execs_per_sec)" "$(get corpus_count)" \
    "$(get saved_crashes)" "$(get saved_hangs)"
  if [ "$(get saved_crashes)" != 0 ] || [ "$(get saved_hangs)" != 0 ]; then
    echo "  findings in $out/$t/default/crashes and hangs"; failed=1
  fi
done
exit $failed
