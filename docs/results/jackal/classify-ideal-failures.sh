#!/usr/bin/env bash
# Replays every failed run of a published ideal-physics pass (e.g. Default DWA on barn:all × 10)
# with --physics ideal, so that each gets its failure kind; the replay must give the published
# run line (checked field by field: seed, outcome, time, path length, score, plans, plan
# failures, recoveries — a time of 100 s alone would pass any timeout). Resumable: runs already
# in OUT are skipped. Paths are relative to the repository root.
#   docs/results/jackal/classify-ideal-failures.sh PUBLISHED.jsonl PARAMS OUT.jsonl [WORLD_MIN]
set -euo pipefail
published=$1; params=$2; out=$3; min=${4:-0}
cd "$(dirname "$0")/../../.."
appl=${APPL:-./target/release/appl}
touch "$out"
python3 - "$published" "$out" "$min" <<'PY' | while read -r world run; do
import json, sys
done = {(l["world"], l["run"]) for l in map(json.loads, open(sys.argv[2])) if "world" in l}
for line in open(sys.argv[1]):
    l = json.loads(line)
    if "world" in l and not l["success"] and int(l["world"].split(":")[1]) >= int(sys.argv[3]) \
            and (l["world"], l["run"]) not in done:
        print(l["world"], l["run"])
PY
  line=$("$appl" run --world "$world" --first-run "$run" --runs 1 --params "$params" --physics ideal --json --threads 1 | sed -n 1p)
  python3 - "$published" "$line" <<'PY' || exit 1
import json, sys
got = json.loads(sys.argv[2])
same = ["seed", "success", "collided", "timeout", "time_s", "path_length_m", "nav_metric", "plans",
        "plan_failures", "recoveries"]
for line in open(sys.argv[1]):
    l = json.loads(line)
    if (l.get("world"), l.get("run")) == (got["world"], got["run"]):
        differ = [k for k in same if k in l and l[k] != got[k]]
        if differ:
            sys.exit(f"{got['world']} run {got['run']}: the replay differs in {differ}")
        sys.exit(0)
sys.exit(f"{got['world']} run {got['run']}: not in {sys.argv[1]}")
PY
  echo "$line" >> "$out"
done
