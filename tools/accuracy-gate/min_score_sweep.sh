#!/usr/bin/env bash
# The loop-closure threshold sweep of issue #17: `slam run` (lloa-pgo, default configuration but
# `[lidar.loop_closure] min_score`) on the shared CARMEN logs for each threshold, scored with
# `slam eval relations`; prints a Markdown table (mean translation / rotation per log).
#
#   cargo build --release -p slam-cli && bash tools/accuracy-gate/min_score_sweep.sh [SCORES...]
#
# Default scores: 0.60 0.65 0.70 0.75 0.80. Runs are deterministic; two run side by side.
set -euo pipefail
cd "$(dirname "$0")/../.."
slam="${SLAM_BIN:-target/release/slam}"
data="${SLAM_DATA:-$(cd .. && pwd)/shared/datasets}"
scores=("$@")
[ ${#scores[@]} -gt 0 ] || scores=(0.60 0.65 0.70 0.75 0.80)
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
run() { # LOG SCORE
    local dir="$out/$1-$2"
    mkdir -p "$dir"
    printf '[lidar.loop_closure]\nmin_score = %s\n' "$2" > "$dir/config.in.toml"
    "$slam" --json run "$data/carmen/$1.clf.bz2" --config "$dir/config.in.toml" --out "$dir" \
        > "$dir/run.json" 2> "$dir/stderr.txt"
    "$slam" --json eval relations "$data/carmen/$1.relations" "$dir/trajectory.tum" \
        > "$dir/relations.json"
}
for s in "${scores[@]}"; do
    run intel "$s" &
    run aces "$s" &
    wait
done
python3 - "$out" "${scores[@]}" <<'PY'
import json, sys
out, scores = sys.argv[1], sys.argv[2:]
print("| loop `min_score` | Intel trans (m) | Intel rot (°) | Intel closures | ACES trans (m) | ACES rot (°) | ACES closures |")
print("|---|---|---|---|---|---|---|")
for s in scores:
    row = [s]
    for log in ("intel", "aces"):
        r = json.load(open(f"{out}/{log}-{s}/relations.json"))
        run = json.load(open(f"{out}/{log}-{s}/run.json"))
        row += [f"{r['trans_mean']:.4f}", f"{r['rot_mean_deg']:.3f}", str(run["loop_closures"])]
    print("| " + " | ".join(row) + " |")
PY
