#!/usr/bin/env bash
# Issue 15 item 3 (transfer), discrete APPLE (3 levels), 20 000 signals, ideal physics as the
# seed-0 faithful model in docs/results/apple/disc-l3: one model trained in the fast tier (seed 0),
# a second faithful-tier model (seed 1), each evaluated in the faithful tier on barn:test × 10,
# and the seed-0 model re-evaluated with this binary (it must reproduce its committed runs).
#   docs/results/transfer/run.sh            (APPL=path/to/appl to choose the binary)
set -euo pipefail
cd "$(dirname "$0")/../../.."
appl=${APPL:-./target/release/appl}
out=docs/results/transfer
train() { # name tier seed
  [ -f "$out/$1/model.json" ] && grep -q '"feedback": 20000' "$out/$1/model.json" && return
  "$appl" train --method apple-disc --levels 3 --feedback 20000 --seed "$3" --threads 2 --tier "$2" \
    --physics ideal --quiet --out "$out/$1" $( [ -d "$out/$1" ] && echo --resume )
}
evaluate() { # model-dir result
  [ -f "$out/$2" ] && return
  "$appl" run --world barn:test --runs 10 --policy "$1" --physics ideal --threads 2 --json > "$out/$2.part"
  mv "$out/$2.part" "$out/$2"
}
train disc-l3-fast-seed0 fast 0
evaluate "$out/disc-l3-fast-seed0" disc-l3-fast-seed0-barn-test-10runs.jsonl
train disc-l3-faithful-seed1 faithful 1
evaluate "$out/disc-l3-faithful-seed1" disc-l3-faithful-seed1-barn-test-10runs.jsonl
evaluate docs/results/apple/disc-l3 disc-l3-faithful-seed0-barn-test-10runs.jsonl
