#!/usr/bin/env bash
# Issue 20 item 2: discrete and continuous APPLE at L = 2, 3, 5 feedback levels under each bin
# scheme (equal over [0, 2] m/s, quantile, equal over [0, v_top]), 20 000 signals, seed 0, on
# barn:train with the Jackal physics in the faithful tier (as the published models), each
# evaluated on barn:test × 10 runs (continuous APPLE deployed by sampling, as in the study) and
# compared with Default (θ1) on the same runs (the test worlds' lines of docs/results/jackal/pieces/theta1/).
# Order: what decides the paper's level claims first (discrete, equal vs quantile), then the
# continuous models, then discrete equal-top (for θ1…θ7 v_top = 1.91, so its edges are within
# 4.5 % of equal's; for continuous APPLE v_top = 2 m/s and equal-top is equal). Discrete L = 3 with equal bins is issue 22's published model, shared with
# docs/results/jackal/remeasure.sh. Every step resumes: training continues its checkpoint, an
# evaluation is appended world by world and renamed once its 500 runs are in.
#   docs/results/bins/run.sh [THREADS]          (APPL=path/to/appl pins the binary)
set -euo pipefail
threads=${1:-2}
cd "$(dirname "$0")/../../.."
appl=${APPL:-./target/release/appl}
dir=docs/results/bins
jackal=docs/results/jackal
runs=10
# The 50 test worlds of the 250/50 split (shared/barn/README.md), in the order barn:test runs them.
mapfile -t test_worlds < <("$appl" worlds stats barn:test | awk 'NR > 1 { print $1 }')
[ "${#test_worlds[@]}" -eq 50 ]
train() { # OUT METHOD LEVELS BINS
  local out=$1 resume=()
  if [ -f "$out/model.json" ]; then
    # A model of another method, resolution or scheme in OUT is an error, not a resume.
    python3 - "$out/model.json" "$2" "$3" "$4" <<'PY' && return 0
import json, sys
card, method, levels, bins = json.load(open(sys.argv[1])), *sys.argv[2:]
h = card["hyper"]
levels_of = str(h["levels"]["discrete"]) if isinstance(h["levels"], dict) else "inf"  # "continuous"
have = (h["method"], levels_of, h["scale"]["scheme"])
if have != (method, levels, bins):
    sys.exit(f"{sys.argv[1]} is {have}, expected {(method, levels, bins)}")
sys.exit(0 if card["progress"]["feedback"] >= 20000 else 3)
PY
    [ $? -eq 3 ] || exit 1
    resume=(--resume)
  fi
  "$appl" train --method "$2" --levels "$3" --bins "$4" --feedback 20000 --seed 0 --threads "$threads" \
    --world barn:train --physics jackal --tier faithful --quiet --out "$out" "${resume[@]}"
}
evaluate() { # MODEL FILE [ARGS…]
  local model=$1 file=$2
  shift 2
  [ -f "$file" ] && return 0
  local part=$file.part
  touch "$part"
  local whole=$(( $(wc -l < "$part") / runs ))
  head -n $((whole * runs)) "$part" > "$part.tmp" && mv "$part.tmp" "$part"
  for w in "${test_worlds[@]:whole}"; do
    "$appl" run --world "$w" --runs "$runs" --seed 0 --policy "$model" --threads "$threads" \
      --json --physics jackal "$@" | grep -v '^{"summary"' >> "$part"
  done
  [ "$(wc -l < "$part")" -eq $((${#test_worlds[@]} * runs)) ] && mv "$part" "$file"
}
model() { # KIND LEVELS BINS
  local method=apple-$1 name=$1-l$2-$3 model file deploy=()
  [ "$1" = cont ] && deploy=(--deploy sample)
  if [ "$name" = disc-l3-equal ]; then
    # Issue 22's published model: docs/results/jackal/remeasure.sh trains and evaluates it
    # (two scripts appending to one .part file could mix it).
    model=$jackal/models/disc-l3 file=$jackal/apple-disc-l3-20k-barn-test-10runs.jsonl
    [ -f "$file" ] || echo "$file: not evaluated yet (docs/results/jackal/remeasure.sh does it); skipped" >&2
    return 0
  else
    model=$dir/models/$name file=$dir/$name-barn-test-10runs.jsonl
  fi
  train "$model" "$method" "$2" "$3"
  evaluate "$model" "$file" "${deploy[@]}"
}
for bins in equal quantile; do for levels in 3 2 5; do model disc "$levels" "$bins"; done; done
for bins in equal quantile; do for levels in 3 2 5; do model cont "$levels" "$bins"; done; done
# Continuous APPLE's v_top is the box's top max_vel_x, 2 m/s: its equal-top bins are equal's
# ([0, 2] m/s), so only the discrete models are trained with equal-top.
for levels in 3 2 5; do model disc "$levels" equal-top; done
