#!/usr/bin/env bash
# Re-measures a fixed parameter set on the 300 BARN worlds × 10 runs with the Jackal physics,
# in pieces of 25 worlds (barn:250..299 first) that can be interrupted and resumed: a piece is
# written to .part world by world and renamed when its 250 runs are in; an interrupted piece
# keeps its whole worlds (a run's line depends only on its world, run and seed) and goes on
# from the first world it lacks.
#   docs/results/jackal/run-pieces.sh PARAMS [THREADS]      e.g. theta1 2
set -euo pipefail
params=${1:-theta1}
threads=${2:-2}
runs=10
cd "$(dirname "$0")/../../.."
out=docs/results/jackal/pieces/$params
mkdir -p "$out"
for start in 250 275 $(seq 0 25 225); do
  end=$((start + 25))
  piece=$out/barn-$start-$end.jsonl
  part=$piece.part
  [ -f "$piece" ] && continue
  touch "$part"
  # Worlds are appended in order, runs in order: keep the whole worlds, drop a cut one.
  whole=$(( $(wc -l < "$part") / runs ))
  head -n $((whole * runs)) "$part" > "$part.tmp" && mv "$part.tmp" "$part"
  for ((w = start + whole; w < end; w++)); do
    "${APPL:-./target/release/appl}" run --world "barn:$w" --params "$params" --runs "$runs" --threads "$threads" \
      --json --physics jackal | grep -v '^{"summary"' >> "$part"
  done
  lines=$(wc -l < "$part")
  [ "$lines" -eq $((25 * runs)) ] || { echo "$part: $lines runs, expected $((25 * runs))" >&2; exit 1; }
  mv "$part" "$piece"
done
