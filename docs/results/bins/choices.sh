#!/usr/bin/env bash
# What the discrete bins models drive: the share of controller ticks per library set in run 0 of
# the first 10 test worlds (barn:test order), from `appl run --trace`, and the mean time taken.
#   docs/results/bins/choices.sh [MODEL_DIR…]      (APPL=path/to/appl pins the binary)
set -euo pipefail
cd "$(dirname "$0")/../../.."
appl=${APPL:-./target/release/appl}
models=("$@")
[ ${#models[@]} -gt 0 ] || models=(docs/results/jackal/models/disc-l3 docs/results/bins/models/disc-l2-equal
  docs/results/bins/models/disc-l5-equal docs/results/bins/models/disc-l3-quantile)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mapfile -t worlds < <("$appl" worlds stats barn:test | awk 'NR > 1 { print $1 }' | head -10)
for m in "${models[@]}"; do
  for w in "${worlds[@]}"; do
    "$appl" run --world "$w" --runs 1 --seed 0 --policy "$m" --physics jackal --trace "$tmp/$(basename "$m")@$w.json" > /dev/null
  done
done
python3 - "$tmp" "${models[@]}" <<'PY'
import collections, glob, json, os, sys
tmp, models = sys.argv[1], sys.argv[2:]
print("| model | mean time, 10 worlds | ticks per set |")
print("|---|---|---|")
for m in models:
    name = os.path.basename(m)
    ticks, total, files = collections.Counter(), 0.0, sorted(glob.glob(f"{tmp}/{name}@*.json"))
    for f in files:
        samples = json.load(open(f))["samples"]
        ticks.update(s["params"] for s in samples)
        total += samples[-1]["t"]
    n = sum(ticks.values())
    shares = ", ".join(f"{k} {100 * v / n:.0f} %" for k, v in sorted(ticks.items()))
    print(f"| `{m}` | {total / len(files):.1f} s | {shares} |")
PY
