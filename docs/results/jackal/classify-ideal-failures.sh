#!/usr/bin/env bash
# Replays every failed run of a published ideal-physics pass (e.g. Default DWA on barn:all × 10)
# with --physics ideal, so that each gets its failure kind; the replay must give the published
# outcome (checked). Resumable: runs already in OUT are skipped.
#   docs/results/jackal/classify-ideal-failures.sh PUBLISHED.jsonl PARAMS OUT.jsonl [WORLD_MIN]
set -euo pipefail
published=$1; params=$2; out=$3; min=${4:-0}
appl=${APPL:-./target/release/appl}
touch "$out"
python3 - "$published" "$out" "$min" <<'PY' | while read -r world run time; do
import json, sys
done = {(l["world"], l["run"]) for l in map(json.loads, open(sys.argv[2])) if "world" in l}
for line in open(sys.argv[1]):
    l = json.loads(line)
    if "world" in l and not l["success"] and int(l["world"].split(":")[1]) >= int(sys.argv[3]) \
            and (l["world"], l["run"]) not in done:
        print(l["world"], l["run"], l["time_s"])
PY
  line=$("$appl" run --world "$world" --first-run "$run" --runs 1 --params "$params" --physics ideal --json --threads 1 | sed -n 1p)
  got=$(python3 -c 'import json,sys; print(json.loads(sys.argv[1])["time_s"])' "$line")
  [ "$got" = "$time" ] || { echo "$world run $run: replay gave $got s, published $time s" >&2; exit 1; }
  echo "$line" >> "$out"
done
