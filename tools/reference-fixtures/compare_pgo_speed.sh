#!/usr/bin/env bash
# Side-by-side speed of pgo-core and GTSAM 4.3 LM on the g2o benchmarks, in one session on one
# machine (timings are only comparable within a run: the machines are shared).
#
# usage (from the repository root):
#   bash tools/reference-fixtures/compare_pgo_speed.sh [RUNS]
# needs .venv-reference (bash ../shared/tools/reference/setup.sh .venv-reference) and
# $SLAM_DATA (default ../shared/datasets). Prints a Markdown table: file, our optimize_s
# (median of RUNS after a warm-up, `cargo xtask bench pgo`), GTSAM's (median of RUNS,
# pgo_gtsam.py), and the ratio; then our time without the structure analysis (block pattern,
# AMD ordering, symbolic factorisation: `analysis_s`), since GTSAM's optimize_s excludes its
# COLAMD ordering (computed in the optimiser's constructor), and that ratio.
set -euo pipefail
RUNS=${1:-5}
DATA=${SLAM_DATA:-../shared/datasets}
PY=.venv-reference/bin/python
OURS=$(cargo xtask bench pgo --json --runs "$RUNS" | tail -n 1)
echo "| file | pgo-core optimize_s | GTSAM LM optimize_s | ratio | pgo-core without analysis | ratio | pgo-core final cost | GTSAM final cost |"
echo "|---|---:|---:|---:|---:|---:|---:|---:|"
for f in 2d/M3500 2d/intel 3d/sphere2500 3d/parking-garage 3d/torus3D; do
  G=$("$PY" ../shared/tools/reference/pgo_gtsam.py "$DATA/g2o/$f.g2o" --optimizer lm --repeat "$RUNS")
  name=$(basename "$f")
  python3 - "$name" "$OURS" "$G" <<'PYEOF'
import json, sys
name, ours, g = sys.argv[1], json.loads(sys.argv[2]), json.loads(sys.argv[3])
o = next(x for x in ours["files"] if x["file"] == name)
lm = g["results"]["lm"]
gs = lm["optimize_s"]
gc = lm["final_error_edges"]
net = o["optimize_s"] - o["analysis_s"]
print(f"| {name} | {o['optimize_s']:.4f} | {gs:.4f} | {o['optimize_s']/gs:.3f} | {net:.4f} | {net/gs:.3f} | {o['final_cost']:.10g} | {gc:.10g} |")
PYEOF
done
