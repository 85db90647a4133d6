#!/usr/bin/env bash
# Tracking that lasts: 20 runs × 1000 steps per geometry, greedy with the
# tracker's loss test and search (the default), greedy in the paper's loop
# (--no-reacquire, today's Fig. 2 loop), and the truth policy, with global
# association (the tracker's default when this was measured; the default
# since, JPDA, is docs/results/identity's). Writes one JSON per geometry and
# setting beside this file, then table.md.
# Usage: docs/results/lasting/run.sh [path/to/activesense]
set -euo pipefail
cd "$(dirname "$0")/../../.."
exe="${1:-target/release/activesense}"
out=docs/results/lasting
scratch="$(mktemp -d)"
mapfile -t geometries < <(awk '!/^#/ && NF { print $1 }' docs/results/geometries.txt)
for g in "${geometries[@]}"; do
  for setting in greedy paper_loop truth; do
    case $setting in
      greedy) args=(--policy greedy) ;;
      paper_loop) args=(--policy greedy --no-reacquire) ;;
      truth) args=(--policy truth) ;;
    esac
    "$exe" simulate "scenarios/$g.json" "${args[@]}" --runs 20 --steps 1000 --seed 1 --backend cpu \
      --association global --out "$scratch/$g-$setting" --quiet --json > "$out/$g-$setting.json"
  done
done
python3 "$out/table.py" > "$out/table.md"
cat "$out/table.md"
