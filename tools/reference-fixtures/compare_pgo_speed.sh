#!/usr/bin/env bash
# Side-by-side speed of pgo-core and GTSAM 4.3 LM on the g2o benchmarks, in one session on one
# machine (timings are only comparable within a run: the machines are shared).
#
# Both run GTSAM's Levenberg-Marquardt: its stopping rule (relative and absolute error decrease
# 1e-5, at most 100 iterations) and its lambda schedule (1e-5, divided or multiplied by 10):
# GTSAM's defaults, which pgo_gtsam.py uses, and pgo-core's `OptimizerOptions::gtsam()` (the
# bench's `gtsam_stopping` entry), so both take the same iterations to the same cost; the last
# column is pgo-core with its own defaults (Nielsen's damping, relative decrease 1e-7).
#
# usage (from the repository root):
#   bash tools/reference-fixtures/compare_pgo_speed.sh [RUNS]
# needs .venv-reference (bash ../shared/tools/reference/setup.sh .venv-reference) and
# $SLAM_DATA (default ../shared/datasets). Prints a Markdown table: file, our optimize_s
# (median of RUNS after a warm-up, `cargo xtask bench pgo`; it includes our structure analysis,
# while GTSAM's excludes its COLAMD ordering, done in the optimiser's constructor), GTSAM's
# (median of RUNS, pgo_gtsam.py), the ratio, both iteration counts and final costs.
set -euo pipefail
RUNS=${1:-5}
DATA=${SLAM_DATA:-../shared/datasets}
PY=.venv-reference/bin/python
OURS=$(cargo xtask bench pgo --json --runs "$RUNS" | tail -n 1)
echo "| file | pgo-core optimize_s | GTSAM LM optimize_s | ratio | iterations (ours / GTSAM) | pgo-core final cost | GTSAM final cost | pgo-core, default tolerances: optimize_s, iterations, final cost |"
echo "|---|---:|---:|---:|---:|---:|---:|---:|"
for f in 2d/M3500 2d/intel 3d/sphere2500 3d/parking-garage 3d/torus3D; do
  G=$("$PY" ../shared/tools/reference/pgo_gtsam.py "$DATA/g2o/$f.g2o" --optimizer lm --repeat "$RUNS")
  name=$(basename "$f")
  python3 - "$name" "$OURS" "$G" <<'PYEOF'
import json, sys
name, ours, g = sys.argv[1], json.loads(sys.argv[2]), json.loads(sys.argv[3])
o = next(x for x in ours["files"] if x["file"] == name)
same = o["gtsam_stopping"]
lm = g["results"]["lm"]
gs = lm["optimize_s"]
print(f"| {name} | {same['optimize_s']:.4f} | {gs:.4f} | {same['optimize_s']/gs:.3f} "
      f"| {same['iterations']} / {lm['iterations']} | {same['final_cost']:.10g} "
      f"| {lm['final_error_edges']:.10g} "
      f"| {o['optimize_s']:.4f} s, {o['iterations']}, {o['final_cost']:.10g} |")
PYEOF
done
