#!/usr/bin/env bash
# Re-measures a fixed parameter set on the 300 BARN worlds × 10 runs with the Jackal physics,
# in pieces of 25 worlds (barn:250..299 first) that can be interrupted and resumed: a piece is
# kept only once complete (written to .part, renamed when its 250 runs are in).
#   docs/results/jackal/run-pieces.sh PARAMS [THREADS]      e.g. theta1 2
set -euo pipefail
params=${1:-theta1}
threads=${2:-2}
cd "$(dirname "$0")/../../.."
out=docs/results/jackal/pieces/$params
mkdir -p "$out"
for start in 250 275 $(seq 0 25 225); do
  end=$((start + 25))
  piece=$out/barn-$start-$end.jsonl
  [ -f "$piece" ] && continue
  "${APPL:-./target/release/appl}" run --world "barn:$start..$end" --params "$params" --runs 10 --threads "$threads" \
    --json --physics jackal | grep -v '^{"summary"' > "$piece.part"
  [ "$(wc -l < "$piece.part")" -eq 250 ] && mv "$piece.part" "$piece"
done
