#!/usr/bin/env python3
"""g2o's own costs for every 3-D g2o file, for `crates/pgo-core/tests/fixtures/g2o_lm.json`.

Regenerate (from the repository root, with the reference venv made by
`bash ../shared/tools/reference/setup.sh .venv-reference`):

    SLAM_DATA=../shared/datasets .venv-reference/bin/python tools/reference-fixtures/pgo_g2o_all.py \
        --out crates/pgo-core/tests/fixtures/g2o_lm.json

For every `$SLAM_DATA/g2o/3d/*.g2o` (sorted by name), with g2o's Python binding (g2opy 2.3.0):

* `SparseOptimizer.load(file)`: g2o's own reader (`VERTEX_SE3:QUAT`, `EDGE_SE3:QUAT`; quaternions
  normalised on read), so the edges are g2o's `EdgeSE3`, error `[t; q_xyz]` of
  `Z^-1 Xi^-1 Xj` with `q_w >= 0`, weighted by the file's information matrix as it stands.
* g2opy 2.3.0 normalises neither vertex nor edge quaternions on read, and inverts poses as
  isometries (transposing the rotation), so on files written with 6 digits its rotations are
  off the rotation group by up to about 4e-6 and its costs differ from the mathematically
  defined ones by about 1e-7 relative (parking-garage: loop edges' translation errors differ
  by 3e-5 m).  `normalised` therefore re-sets every vertex estimate and edge measurement from
  its file line with the quaternion normalised (what pgo-core's reader does) before
  optimising; `as_read` is g2o on its own reading, for the record.
* The gauge: the file's `FIX` vertices, or else the lowest-id vertex fixed (what pgo-core does).
* `chi2_initial`: `active_chi2()` after `initialize_optimization()` and `compute_active_errors()`,
  at the file's vertices.
* Levenberg-Marquardt (`OptimizationAlgorithmLevenberg`, `BlockSolverX` with
  `LinearSolverEigenX`, g2o's defaults), `optimize(MAX_ITERATIONS)`: g2o runs until an
  iteration fails to lower chi2 (or the limit); `chi2_final` is `active_chi2()` then.

pgo-core's cost is `1/2 sum r^T Omega r`, so `cost = chi2 / 2` (`slam optimize --g2o-error`,
`pgo_core::Se3EdgeError::G2o`).  2-D files are left out: g2o's `EdgeSE2` error is
`t2v(Z^-1 Xi^-1 Xj)`, not the SE(2) logarithm pgo-core and GTSAM 4.3 use.
"""
import argparse
import glob
import json
import os
import platform
import sys
import time

import g2opy as g2o
import numpy as np

MAX_ITERATIONS = 1000


def pose(fields):
    """The 4x4 pose of `x y z qx qy qz qw`, its quaternion normalised first."""
    x, y, z, qx, qy, qz, qw = map(float, fields)
    q = np.array([qw, qx, qy, qz])
    w, a, b, c = q / np.linalg.norm(q)
    rotation = np.array([
        [1 - 2 * (b * b + c * c), 2 * (a * b - c * w), 2 * (a * c + b * w)],
        [2 * (a * b + c * w), 1 - 2 * (a * a + c * c), 2 * (b * c - a * w)],
        [2 * (a * c - b * w), 2 * (b * c + a * w), 1 - 2 * (a * a + b * b)],
    ])
    return g2o.Isometry3d(rotation, np.array([[x], [y], [z]]))


def normalise(opt, path):
    """Replaces every vertex estimate and edge measurement by the pose of its file line with the
    quaternion normalised (edges matched to lines by their vertex pair, unique in these files)."""
    edges = {}
    for e in opt.edges():
        v = e.vertices()
        if (v[0].id(), v[1].id()) in edges:
            raise SystemExit(f"{path}: two edges {v[0].id()} -> {v[1].id()}")
        edges[(v[0].id(), v[1].id())] = e
    for line in open(path):
        p = line.split()
        if p and p[0] == "VERTEX_SE3:QUAT":
            opt.vertex(int(p[1])).set_estimate(pose(p[2:9]))
        elif p and p[0] == "EDGE_SE3:QUAT":
            edges[(int(p[1]), int(p[2]))].set_measurement(pose(p[3:10]))


def run(path, normalised):
    opt = g2o.SparseOptimizer()
    opt.set_algorithm(g2o.OptimizationAlgorithmLevenberg(g2o.BlockSolverX(g2o.LinearSolverEigenX())))
    if not opt.load(path):
        raise SystemExit(f"g2o could not read {path}")
    if normalised:
        normalise(opt, path)
    vertices = opt.vertices()
    ids = sorted(vertices)
    def orthogonality_error(i):
        r = np.array(opt.vertex(i).estimate().rotation_matrix())
        return float(np.abs(r.T @ r - np.eye(3)).max())

    worst = max(orthogonality_error(i) for i in ids)
    fixed = [i for i in ids if opt.vertex(i).fixed()]
    if not fixed:
        opt.vertex(ids[0]).set_fixed(True)
        fixed = [ids[0]]
    opt.initialize_optimization()
    opt.compute_active_errors()
    chi2_initial = opt.active_chi2()
    start = time.perf_counter()
    iterations = opt.optimize(MAX_ITERATIONS)
    seconds = time.perf_counter() - start
    opt.compute_active_errors()
    return {
        "vertices": len(ids),
        "edges": len(opt.edges()),
        "fixed": fixed,
        "chi2_initial": chi2_initial,
        "chi2_final": opt.active_chi2(),
        "iterations": iterations,
        "optimize_s": seconds,
        "max_vertex_orthogonality_error": worst,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    data = os.environ.get("SLAM_DATA", "../shared/datasets")
    files = sorted(glob.glob(os.path.join(data, "g2o", "3d", "*.g2o")))
    if not files:
        raise SystemExit(f"no g2o files under {data}/g2o/3d")
    results = []
    for path in files:
        rel = os.path.relpath(path, data)
        r = {"file": rel, "normalised": run(path, True), "as_read": run(path, False)}
        print(json.dumps(r), file=sys.stderr)
        results.append(r)
    out = {
        "generator": "tools/reference-fixtures/pgo_g2o_all.py",
        "command": "SLAM_DATA=../shared/datasets .venv-reference/bin/python "
        "tools/reference-fixtures/pgo_g2o_all.py --out crates/pgo-core/tests/fixtures/g2o_lm.json",
        "g2opy_version": "2.3.0",
        "machine_note": f"{platform.machine()} {platform.system()}, python {platform.python_version()}",
        "cost_convention": "chi2 = sum r^T Omega r with g2o's EdgeSE3 error [t; q_xyz]; pgo-core cost = chi2 / 2",
        "max_iterations": MAX_ITERATIONS,
        "files": results,
    }
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
