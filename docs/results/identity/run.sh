#!/usr/bin/env bash
# Identities that last, the baseline: 20 runs × 1000 steps per geometry of
# docs/results/lasting, the default loop (greedy with the loss test, the
# search term and re-initialisation). Writes one JSON per geometry beside
# this file, then table.md.
# Usage: docs/results/identity/run.sh [path/to/activesense]
set -euo pipefail
cd "$(dirname "$0")/../../.."
exe="${1:-target/release/activesense}"
out=docs/results/identity
scratch="$(mktemp -d)"
mapfile -t geometries < <(awk '!/^#/ && NF { print $1 }' docs/results/geometries.txt)
for g in "${geometries[@]}"; do
  "$exe" simulate "scenarios/$g.json" --policy greedy --runs 20 --steps 1000 --seed 1 --backend cpu \
    --out "$scratch/$g" --quiet --json > "$out/$g-greedy.json"
done
python3 "$out/table.py" > "$out/table.md"
cat "$out/table.md"
