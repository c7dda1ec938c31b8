#!/usr/bin/env bash
# APPLI with six contexts (θ2…θ7) and the gate at the authors' Dirichlet strength (appli-six.toml),
# 15 000 context scans, seed 0, on barn:train with the Jackal physics, evaluated on barn:test × 10
# like the four-context APPLI of remeasure.sh (issue 20 item 3). Resumes: a trained model is kept,
# the evaluation file is written once its 500 runs are in.
#   docs/results/jackal/appli-six.sh [THREADS]          (APPL=path/to/appl pins the binary)
set -euo pipefail
threads=${1:-2}
cd "$(dirname "$0")/../../.."
appl=${APPL:-./target/release/appl}
dir=docs/results/jackal
model=$dir/models/appli-six
file=$dir/appli-six-barn-test-10runs.jsonl
[ -f "$model/model.json" ] || "$appl" train --method appli --feedback 15000 --seed 0 --threads "$threads" \
  --world barn:train --physics jackal --hyper "$dir/appli-six.toml" --out "$model" --quiet
[ -f "$file" ] && exit 0
"$appl" run --world barn:test --runs 10 --seed 0 --policy "$model" --threads "$threads" \
  --json --physics jackal | grep -v '^{"summary"' > "$file.part"
[ "$(wc -l < "$file.part")" -eq 500 ] && mv "$file.part" "$file"
