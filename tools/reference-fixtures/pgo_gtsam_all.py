#!/usr/bin/env python3
"""GTSAM 4.3.0 reference costs for every g2o file, for `crates/pgo-core/tests/fixtures/gtsam_lm.json`.

Regenerate (from the repository root, with the reference venv made by
`bash ../shared/tools/reference/setup.sh .venv-reference`):

    SLAM_DATA=../shared/datasets .venv-reference/bin/python tools/reference-fixtures/pgo_gtsam_all.py \
        --repeat 5 --repeat-tight 1 --out crates/pgo-core/tests/fixtures/gtsam_lm.json

For every `$SLAM_DATA/g2o/{2d,3d}/*.g2o` (sorted by name) it does what
`../shared/tools/reference/pgo_gtsam.py` does, with the same settings:

* `gtsam.readG2o(file, is3d)` (3D when the file has `VERTEX_SE3`/`EDGE_SE3` lines); the 3D
  information matrix is only permuted from g2o's (t, q) order to GTSAM's (R, t) order, not rescaled.
* A `PriorFactorPose2/3` on the lowest key at its initial value, isotropic sigma 1e-6.
* LevenbergMarquardt and GaussNewton with `maxIterations=100`, `relativeErrorTol=1e-5`,
  `absoluteErrorTol=1e-5` and every other parameter at GTSAM's default (LM: lambdaInitial 1e-5,
  lambdaFactor 10, lambdaUpperBound 1e5, diagonalDamping false; MULTIFRONTAL_CHOLESKY, COLAMD).
* In addition LM "tight": relativeErrorTol=1e-12, absoluteErrorTol=1e-12, maxIterations=1000.

Costs are GTSAM's `graph.error()` of the edges only (the prior excluded):
`cost = 1/2 sum r^T Omega r`, `r = Log(Z^-1 Xi^-1 Xj)` (true SE(2)/SE(3) log, Pose3 tangent
[omega; v]).  `chi2 = 2 cost`.

Initial guess.  A file with VERTEX lines starts from them (`initial_guess: "file"`).  A file with
EDGE lines only starts from a guess built here, in Python, from the measurements as GTSAM parsed
them (`BetweenFactor.measured()`), composed with GTSAM's own `Pose2/Pose3.compose`:
* `"odometry-chain"`: the ids are contiguous from the lowest id `f`, and for every i there is an
  edge i -> i+1 (the first such edge in file order is used); X_f = identity, X_{i+1} = X_i * Z_{i,i+1}.
* `"spanning-tree"` (only when the chain is broken): breadth-first search from X_f = identity over
  the edges in either direction (an edge j -> i traversed from i gives X_j = X_i * Z_ij^-1). The
  queue is processed level by level, each level in ascending id order; the edges incident to a
  pose are scanned in file order, and the first edge reaching a new pose fixes it.  A graph that
  is not connected is an error.
(GTSAM 4.3's `readG2o` itself also fills in missing 2D vertices, by composing each edge onto its
source in file order; the JSON records how far that guess is from ours, `readg2o_guess_max_abs_diff`.)

Timing: `optimize_s` is the median over `--repeat` runs of the wall time of `optimize()` alone,
each run on a fresh optimizer from the same initial values; `construct_s` likewise for the
constructor (ordering + initial error).  The wheel is single-threaded (no TBB).  Every repeat must
give bit-identical costs; `deterministic` records that.

Output: one JSON object (keys documented in tools/reference-fixtures/README.md); floats are
written with Python's repr, which round-trips float64 exactly.
"""
import argparse
import json
import math
import os
import statistics
import sys
import time
from collections import defaultdict
from importlib.metadata import version as _version

import gtsam
import numpy as np

PRIOR_SIGMA = 1e-6
DEFAULT = {"max_iters": 100, "rel_tol": 1e-5, "abs_tol": 1e-5}
TIGHT = {"max_iters": 1000, "rel_tol": 1e-12, "abs_tol": 1e-12}
CANONICAL_OUT = "crates/pgo-core/tests/fixtures/gtsam_lm.json"


def file_info(path):
    is3d = None
    has_vertices = False
    with open(path) as f:
        for line in f:
            tok = line.split(None, 1)
            if not tok:
                continue
            t = tok[0]
            if t.startswith("VERTEX"):
                has_vertices = True
            if is3d is None:
                if t.startswith("VERTEX_SE3") or t.startswith("EDGE_SE3"):
                    is3d = True
                elif t.startswith("VERTEX_SE2") or t.startswith("EDGE_SE2"):
                    is3d = False
    return bool(is3d), has_vertices


def between_edges(graph, is3d):
    """(i, j, Z_ij) for every factor, in file order (readG2o keeps file order)."""
    cls = gtsam.BetweenFactorPose3 if is3d else gtsam.BetweenFactorPose2
    out = []
    for k in range(graph.size()):
        f = graph.at(k)
        if not isinstance(f, cls):
            raise RuntimeError("factor %d is %s, expected %s" % (k, type(f).__name__, cls.__name__))
        i, j = (int(x) for x in f.keys())
        out.append((i, j, f.measured()))
    return out


def identity(is3d):
    return gtsam.Pose3() if is3d else gtsam.Pose2()


def chain_guess(edges, is3d):
    ids = sorted({i for i, j, _ in edges} | {j for i, j, _ in edges})
    first = ids[0]
    if ids != list(range(first, first + len(ids))):
        return None
    step = {}
    for i, j, z in edges:
        if j == i + 1 and i not in step:
            step[i] = z
    if any(i not in step for i in ids[:-1]):
        return None
    poses = {first: identity(is3d)}
    for i in ids[:-1]:
        poses[i + 1] = poses[i].compose(step[i])
    return poses


def spanning_tree_guess(edges, is3d):
    ids = sorted({i for i, j, _ in edges} | {j for i, j, _ in edges})
    incident = defaultdict(list)  # id -> [(neighbour, Z from id to neighbour)] in file order
    for i, j, z in edges:
        incident[i].append((j, z, False))
        incident[j].append((i, z, True))
    poses = {ids[0]: identity(is3d)}
    level = [ids[0]]
    while level:
        nxt = []
        for u in sorted(level):
            for v, z, backwards in incident[u]:
                if v in poses:
                    continue
                poses[v] = poses[u].compose(z.inverse() if backwards else z)
                nxt.append(v)
        level = nxt
    if len(poses) != len(ids):
        raise RuntimeError("graph not connected: %d of %d poses reached" % (len(poses), len(ids)))
    return poses


def to_values(poses, is3d):
    v = gtsam.Values()
    for k in sorted(poses):
        v.insert(k, poses[k])
    return v


def pose_vec(values, k, is3d):
    if is3d:
        return np.asarray(values.atPose3(k).matrix()).ravel()
    p = values.atPose2(k)
    return np.array([p.x(), p.y(), p.theta()])


def _cmp(a, b, k, is3d):
    if is3d:
        return np.asarray(a.atPose3(k).matrix()) - np.asarray(b.atPose3(k).matrix())
    pa, pb = a.atPose2(k), b.atPose2(k)
    return np.array([pa.x() - pb.x(), pa.y() - pb.y(),
                     math.atan2(math.sin(pa.theta() - pb.theta()), math.cos(pa.theta() - pb.theta()))])


def make_params(kind, s):
    p = gtsam.LevenbergMarquardtParams() if kind == "lm" else gtsam.GaussNewtonParams()
    p.setMaxIterations(s["max_iters"])
    p.setRelativeErrorTol(s["rel_tol"])
    p.setAbsoluteErrorTol(s["abs_tol"])
    return p


def params_record(kind, s):
    """The settings as GTSAM reports them back (so that defaults are read, not assumed)."""
    p = make_params(kind, s)
    r = {"max_iters": p.getMaxIterations(), "rel_tol": p.getRelativeErrorTol(),
         "abs_tol": p.getAbsoluteErrorTol(), "error_tol": p.getErrorTol(),
         "linear_solver": str(p.getLinearSolverType()).split(".")[-1],
         "ordering": str(p.getOrderingType()).split(".")[-1]}
    if kind == "lm":
        r.update({"lambda_initial": p.getlambdaInitial(), "lambda_factor": p.getlambdaFactor(),
                  "lambda_lower_bound": p.getlambdaLowerBound(), "lambda_upper_bound": p.getlambdaUpperBound(),
                  "diagonal_damping": bool(p.getDiagonalDamping()),
                  "use_fixed_lambda_factor": bool(p.getUseFixedLambdaFactor())})
    return r


def run(kind, s, graph, edges_only, initial, repeat):
    opt_t, cons_t, costs, iters_all = [], [], [], []
    result = None
    try:
        for _ in range(max(1, repeat)):
            params = make_params(kind, s)
            t0 = time.perf_counter()
            if kind == "lm":
                opt = gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
            else:
                opt = gtsam.GaussNewtonOptimizer(graph, initial, params)
            t1 = time.perf_counter()
            result = opt.optimize()
            t2 = time.perf_counter()
            cons_t.append(t1 - t0)
            opt_t.append(t2 - t1)
            costs.append((float(edges_only.error(result)), float(graph.error(result))))
            iters_all.append(int(opt.iterations()))
    except RuntimeError as e:  # e.g. IndeterminateLinearSystemException
        return {"optimizer": "LevenbergMarquardt" if kind == "lm" else "GaussNewton",
                "error": str(e).strip().splitlines()[0][:300]}
    fe, ft = costs[0]
    it = iters_all[0]
    init = float(edges_only.error(initial))
    return {
        "optimizer": "LevenbergMarquardt" if kind == "lm" else "GaussNewton",
        "final_cost": fe,
        "final_chi2": 2 * fe,
        "final_cost_with_prior": ft,
        "iterations": it,
        "hit_max_iters": it >= s["max_iters"],
        "cost_increased": fe > init,
        "optimize_s": statistics.median(opt_t),
        "optimize_s_all": opt_t,
        "construct_s": statistics.median(cons_t),
        "deterministic": all(c == costs[0] for c in costs) and all(i == it for i in iters_all),
    }


def process(data_root, rel, repeat, repeat_tight, log):
    path = os.path.join(data_root, rel)
    is3d, has_vertices = file_info(path)
    graph, read_values = gtsam.readG2o(path, is3d)
    edges_only, _ = gtsam.readG2o(path, is3d)
    edges = between_edges(edges_only, is3d)
    rec = {"file": rel, "dim": 3 if is3d else 2}
    extra = {}
    if has_vertices:
        initial = read_values
        guess = "file"
    else:
        poses = chain_guess(edges, is3d)
        guess = "odometry-chain"
        if poses is None:
            poses = spanning_tree_guess(edges, is3d)
            guess = "spanning-tree"
        initial = to_values(poses, is3d)
        if read_values.size() == initial.size():
            extra["readg2o_guess_max_abs_diff"] = max(
                float(np.max(np.abs(_cmp(initial, read_values, k, is3d)))) for k in poses)
            extra["readg2o_guess_cost"] = float(edges_only.error(read_values))
        else:
            extra["readg2o_guess_max_abs_diff"] = None
    keys = sorted(int(k) for k in initial.keys())
    first = keys[0]
    d = 6 if is3d else 3
    noise = gtsam.noiseModel.Isotropic.Sigma(d, PRIOR_SIGMA)
    if is3d:
        graph.add(gtsam.PriorFactorPose3(first, initial.atPose3(first), noise))
    else:
        graph.add(gtsam.PriorFactorPose2(first, initial.atPose2(first), noise))
    init_cost = float(edges_only.error(initial))
    rec.update({
        "vertices": len(keys),
        "edges": int(edges_only.size()),
        "has_vertices": has_vertices,
        "initial_guess": guess,
        "prior_key": first,
        "initial_cost": init_cost,
        "initial_chi2": 2 * init_cost,
    })
    rec.update(extra)
    log("%s: %s, %d poses, %d edges, initial cost %.17g" % (rel, guess, len(keys), rec["edges"], init_cost))
    lm = run("lm", DEFAULT, graph, edges_only, initial, repeat)
    log("  lm    %s" % {k: lm.get(k) for k in ("final_cost", "iterations", "optimize_s", "error")})
    tight = run("lm", TIGHT, graph, edges_only, initial, repeat_tight)
    log("  tight %s" % {k: tight.get(k) for k in ("final_cost", "iterations", "optimize_s", "error")})
    gn = run("gn", DEFAULT, graph, edges_only, initial, repeat)
    log("  gn    %s" % {k: gn.get(k) for k in ("final_cost", "iterations", "optimize_s", "error")})
    # flat LM (default settings) keys, then the three runs in full
    for k in ("final_cost", "iterations", "hit_max_iters", "optimize_s", "error"):
        if k in lm:
            rec[k] = lm[k]
    rec["final_cost_tight"] = tight.get("final_cost")
    rec["iterations_tight"] = tight.get("iterations")
    rec["gn_final_cost"] = gn.get("final_cost")
    rec["gn_optimize_s"] = gn.get("optimize_s")
    rec["lm"] = lm
    rec["lm_tight"] = tight
    rec["gn"] = gn
    return rec


def machine_note(repeat, repeat_tight):
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return ("nproc=%d, CPU model '%s' (/proc/cpuinfo); gtsam wheel single-threaded; 1-min load "
            "average %.2f at start; optimize_s = median of %d runs (LM tight: %d). Timings are only comparable with "
            "other timings taken in the same session on the same machine (shared cores, other jobs "
            "may be running); re-measure side by side before comparing."
            % (os.cpu_count() or 0, cpu, load, repeat, repeat_tight))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=None, help="dataset root (default $SLAM_DATA, else ../shared/datasets)")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs of LM and GN (default 5)")
    ap.add_argument("--repeat-tight", type=int, default=1,
                    help="timed runs of LM tight (default 1: it takes minutes on torus3D)")
    ap.add_argument("--only", nargs="*", default=None, help="file names (e.g. M3500.g2o) to restrict to")
    ap.add_argument("--out", default=None, help="write the JSON here (default stdout)")
    args = ap.parse_args()
    data_root = args.data or os.environ.get("SLAM_DATA") or "../shared/datasets"
    rels = []
    for sub in ("2d", "3d"):
        d = os.path.join(data_root, "g2o", sub)
        for name in sorted(os.listdir(d)):
            if name.endswith(".g2o") and (not args.only or name in args.only):
                rels.append("g2o/%s/%s" % (sub, name))
    log = lambda s: print(s, file=sys.stderr, flush=True)

    cmd = "SLAM_DATA=../shared/datasets .venv-reference/bin/python tools/reference-fixtures/pgo_gtsam_all.py --repeat %d --repeat-tight %d" % (args.repeat, args.repeat_tight)
    if args.only:
        cmd += " --only " + " ".join(args.only)
    if args.out:
        out_rel = os.path.relpath(args.out) if os.path.isabs(args.out) else args.out
        cmd += " --out " + out_rel
    else:
        cmd += " > " + CANONICAL_OUT

    out = {
        "generator": "tools/reference-fixtures/pgo_gtsam_all.py",
        "command": cmd,
        "gtsam_version": _version("gtsam"),
        "machine_note": machine_note(args.repeat, args.repeat_tight),
        "cost_convention": "cost = 0.5*sum r^T Omega r over the file's edges (gtsam graph.error, prior excluded); "
                           "chi2 = 2*cost; r = Log(Z^-1 Xi^-1 Xj); 3D information permuted (t,q)->(R,t) by readG2o, not rescaled",
        "prior": {"key": "lowest id", "at": "its initial value", "sigma": PRIOR_SIGMA, "isotropic": True},
        "params": {"lm": params_record("lm", DEFAULT), "lm_tight": params_record("lm", TIGHT),
                   "gn": params_record("gn", DEFAULT)},
        "files": [process(data_root, r, args.repeat, args.repeat_tight, log) for r in rels],
    }
    text = json.dumps(out, indent=1) + "\n"
    if args.out:
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        with open(args.out, "w") as f:
            f.write(text)
    else:
        sys.stdout.write(text)


if __name__ == "__main__":
    sys.exit(main())
