#!/usr/bin/env bash
# Training throughput against collector threads (issue 16 item 4): discrete APPLE (3 levels),
# continuous APPLE (∞) and APPLR, 1000 signals (steps) each from seed 0 on barn:train with the
# Jackal physics, at 1 and 2 threads, then the learner's update rates on one thread
# (`appl bench`). Prints one JSON line per measurement; run on an otherwise idle machine.
#   docs/results/scaling/measure.sh > docs/results/scaling/DATE.jsonl
set -euo pipefail
cd "$(dirname "$0")/../../.."
appl=${APPL:-./target/release/appl}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for method in apple-disc:3 apple-cont:inf applr:3; do
  for threads in 1 2; do
    out=$tmp/${method%%:*}-$threads
    "$appl" train --method "${method%%:*}" --levels "${method##*:}" --feedback 1000 --seed 0 --threads "$threads" \
      --world barn:train --out "$out" --quiet > /dev/null
    python3 - "$out/model.json" "${method%%:*}" "$threads" <<'PY'
import json, sys
card = json.load(open(sys.argv[1]))
p = card["progress"]
print(json.dumps({"method": sys.argv[2], "threads": int(sys.argv[3]), "signals": p["feedback"],
                  "updates": p["updates"], "wall_s": round(card["wall_s"], 2),
                  "signals_per_s": round(p["feedback"] / card["wall_s"], 2)}))
PY
  done
done
"$appl" bench --json --repeats 1 | python3 -c '
import json, sys
b = json.loads(sys.stdin.read().strip().splitlines()[-1])
print(json.dumps({k: v for k, v in b.items() if "update" in k or "train" in k or k in ("tier", "physics", "code_version", "realtime_factor")}))'
