#!/usr/bin/env bash
# Everything the README publishes, re-measured with the Jackal physics (issue 22 item 3), as the
# ideal-physics results were made: Default, θ3, θ4 on 300 worlds × 10 runs; APPLE (disc., 3
# levels; cont., ∞) with 20 000 feedback signals, APPLI with 15 000 context scans, APPLR with
# 40 000 steps, all seed 0 on barn:train, each evaluated on barn:test × 10 runs; then the quick
# study. Every step resumes: the run pieces skip finished pieces, training continues its
# checkpoint (--resume), an evaluation file is written once complete, and `appl reproduce`
# resumes itself. Run it again after an interruption.
#   docs/results/jackal/remeasure.sh [THREADS]
set -euo pipefail
threads=${1:-2}
cd "$(dirname "$0")/../../.."
appl=${APPL:-./target/release/appl}
export APPL=$appl
dir=docs/results/jackal
for params in theta1 theta3 theta4; do
  "$dir/run-pieces.sh" "$params" "$threads"
done
train() { # NAME METHOD LEVELS BUDGET
  local out=$dir/models/$1
  local resume=()
  [ -f "$out/model.json" ] && resume=(--resume)
  "$appl" train --method "$2" --levels "$3" --feedback "$4" --seed 0 --threads "$threads" \
    --world barn:train --out "$out" --physics jackal --quiet "${resume[@]}"
}
evaluate() { # NAME FILE [ARGS…]
  local name=$1 file=$dir/$2
  shift 2
  [ -f "$file" ] && return 0
  "$appl" run --world barn:test --runs 10 --seed 0 --policy "$dir/models/$name" --threads "$threads" \
    --json --physics jackal "$@" | grep -v '^{"summary"' > "$file.part"
  [ "$(wc -l < "$file.part")" -eq 500 ] && mv "$file.part" "$file"
}
train disc-l3 apple-disc 3 20000
evaluate disc-l3 apple-disc-l3-20k-barn-test-10runs.jsonl
train cont-linf apple-cont inf 20000
evaluate cont-linf apple-cont-linf-20k-barn-test-10runs-sample.jsonl --deploy sample
evaluate cont-linf apple-cont-linf-20k-barn-test-10runs.jsonl --deploy mean
train appli appli 3 15000
evaluate appli appli-barn-test-10runs.jsonl
train applr applr 3 40000
evaluate applr applr-barn-test-10runs.jsonl
"$appl" reproduce --out "$dir/reproduce-quick" --threads "$threads" --physics jackal
