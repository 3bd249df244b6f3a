#!/usr/bin/env python3
"""Stone Soup GM-PHD reference numbers on the Vo 2009 linear scenario, for `crates/slam-cli/tests/track.rs`.

Regenerate (from the repository root; VENV is the reference venv, default `.venv-reference`):

    python3 tools/reference-fixtures/tracking_fixtures.py

For every (seed, clutter rate) below it runs `../shared/tools/reference/cbmember_stonesoup.py
--seed S --clutter L --scenario-out F --out G` once and writes, under
crates/slam-cli/tests/fixtures/tracking/:
  vo2009_seed<S>_c<L>.json   the truth-and-measurement scenario (the script's own --scenario-out
                             file, re-dumped with compact separators: the same values, Python's
                             float repr round-trips)
  gmphd_stonesoup.json       per scenario: the exact command, Stone Soup's version, GM-PHD's mean
                             OSPA(100, 1), the per-step OSPA and cardinality, and the filter wall time

Runs: seeds 1-4 at lambda = 10 (seed 0 at lambda = 10 is `$SLAM_DATA/tracking/vo2009_seed0.json`,
read in place) and seeds 0-4 at lambda = 30.
"""

import json
import os
import subprocess
import sys
import tempfile

OUT = "crates/slam-cli/tests/fixtures/tracking"
SHARED = os.environ.get("SHARED_TOOLS", "../shared/tools/reference")
VENV = os.environ.get("VENV", ".venv-reference")
PY = os.path.join(VENV, "bin", "python")
RUNS = [(s, 10) for s in range(1, 5)] + [(s, 30) for s in range(0, 5)]


def main():
    os.makedirs(OUT, exist_ok=True)
    results = []
    for seed, clutter in RUNS:
        name = f"vo2009_seed{seed}_c{clutter}.json"
        path = os.path.join(OUT, name)
        with tempfile.TemporaryDirectory() as tmp:
            gout = os.path.join(tmp, "gmphd.json")
            sout = os.path.join(tmp, "scenario.json")
            cmd = [PY, os.path.join(SHARED, "cbmember_stonesoup.py"), "--seed", str(seed),
                   "--clutter", str(clutter), "--scenario-out", sout, "--out", gout]
            print(" ".join(cmd), file=sys.stderr)
            subprocess.run(cmd, check=True, capture_output=True, text=True)
            with open(sout) as fh:
                sc = json.load(fh)
            with open(gout) as fh:
                g = json.load(fh)
        with open(path, "w") as fh:
            json.dump(sc, fh, separators=(",", ":"))
            fh.write("\n")
        run = g["runs"][0]
        results.append({
            "scenario": name, "seed": seed, "clutter_rate": clutter,
            "command": f"{os.path.join('../shared/tools/reference', 'cbmember_stonesoup.py')} --seed {seed} "
                       f"--clutter {clutter} --scenario-out {name} --out gmphd.json",
            "mean_ospa": run["mean_ospa"],
            "filter_s": run["filter_s"],
            "ospa_check_max_diff": run["ospa_check_max_diff"],
            "ospa": [s["ospa"] for s in run["per_step"]],
            "n_est": [s["n_est"] for s in run["per_step"]],
            "n_truth": [s["n_truth"] for s in run["per_step"]],
        })
    out = {"generator": "tools/reference-fixtures/tracking_fixtures.py", "tool": "stonesoup",
           "stonesoup_version": g["stonesoup_version"], "filter": g["filter"], "metric": g["metric"],
           "filter_params": g["filter_params"], "machine_note": f"nproc {os.cpu_count()}, load {os.getloadavg()}",
           "runs": results}
    with open(os.path.join(OUT, "gmphd_stonesoup.json"), "w") as fh:
        json.dump(out, fh, indent=1)
        fh.write("\n")
    for r in results:
        print(f"{r['scenario']}: GM-PHD mean OSPA {r['mean_ospa']:.3f} m, {r['filter_s']:.2f} s")


if __name__ == "__main__":
    sys.exit(main())
