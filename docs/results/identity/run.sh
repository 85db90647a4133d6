#!/usr/bin/env bash
# Identities that last: 20 runs × 1000 steps per geometry, the default loop
# (greedy with the loss test, the search term and re-initialisation), under
# three association rules: `global` (the loop before JPDA), `jpda` (the
# default since) and `truth` (each detection to its own object's track: the
# bound of a loop whose association makes no mistake). The geometries are
# the ten of docs/results/lasting and the three of held_out/, which nothing
# was tuned on. Writes one JSON per geometry and rule beside this file,
# then table.md.
# Usage: docs/results/identity/run.sh [path/to/activesense]
set -euo pipefail
cd "$(dirname "$0")/../../.."
exe="${1:-target/release/activesense}"
out=docs/results/identity
scratch="$(mktemp -d)"
mapfile -t geometries < <(awk '!/^#/ && NF { print "scenarios/" $1 ".json" }' docs/results/geometries.txt)
geometries+=("$out"/held_out/*.json)
for path in "${geometries[@]}"; do
  g="$(basename "$path" .json)"
  for rule in global jpda truth; do
    "$exe" simulate "$path" --policy greedy --runs 20 --steps 1000 --seed 1 --backend cpu \
      --association "$rule" --out "$scratch/$g-$rule" --quiet --json > "$out/$g-$rule.json"
  done
done
python3 "$out/table.py" > "$out/table.md"
cat "$out/table.md"
