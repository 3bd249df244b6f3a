#!/usr/bin/env python3
"""evo 1.38 APE/RPE statistics on generated TUM pairs, for `crates/eval/tests/evo.rs`.

Regenerate (from the repository root; VENV is the reference venv made by
`bash ../shared/tools/reference/setup.sh VENV`, default `.venv-reference`):

    VENV=.venv-reference .venv-reference/bin/python tools/reference-fixtures/evo_fixtures.py

It writes, under crates/eval/tests/fixtures/evo/:
  <pair>/ref.tum, <pair>/est.tum   the inputs (committed)
  evo.json                         for every pair and configuration, ape_evo.sh's JSON output
                                   (ape/rpe, without and with alignment) and the exact command

Pairs (all seeded, deterministic):
  square2d  gen_g2o.py --seed 42 (2-D square, 49 poses): ground truth vs the dead-reckoned
            initial estimate, same stamps
  grid3d    gen_g2o.py --3d --side 8 --laps 2 --seed 7 (65 poses), same
  jitter3d  reference = grid3d's ground truth; estimate = grid3d's initial estimate moved by a
            Sim(3) (scale 1.3, a rotation of 0.7 rad, a translation), every 7th pose dropped,
            stamps jittered by U(-4, 4) ms and 5 extra poses half-way between frames (which
            match nothing within evo's t_max_diff = 0.01 s)
  long3d    gen_g2o.py --3d --side 25 --laps 2 --seed 3 (201 poses), for RPE in metres

Configurations (ape_evo.sh environment and extra evo arguments; each runs evo_ape and evo_rpe
without and with -a):
  trans         EVO_R=trans_part (default)
  sim3          trans_part, extra -s (noalign runs then correct scale only; align runs Sim(3))
  angle_deg     EVO_R=angle_deg
  angle_rad_d5  EVO_R=angle_rad RPE_DELTA=5
  full          EVO_R=full
  rot_part      EVO_R=rot_part
  all_pairs_d3  trans_part RPE_DELTA=3, extra --all_pairs (evo_rpe only: evo_ape has no
                --all_pairs, so these run evo_rpe directly with ape_evo.sh's flags)
  n_to_align20  trans_part, extra --n_to_align 20 (align runs use the first 20 poses; with 10, square2d's
                first side, evo fails: "Degenerate covariance rank", which the Rust tests check too)
  meters5       long3d only: RPE_DELTA=5 RPE_UNIT=m (with evo's 10 % tolerance)
  meters5_all   long3d only: the same with --all_pairs
"""

import json
import os
import subprocess
import sys

import numpy as np

ROOT = os.getcwd()
OUT = "crates/eval/tests/fixtures/evo"
SHARED = os.environ.get("SHARED_TOOLS", "../shared/tools/reference")
VENV = os.environ.get("VENV", ".venv-reference")
PY = os.path.join(VENV, "bin", "python")


def run(cmd, env=None):
    e = dict(os.environ)
    if env:
        e.update(env)
    return subprocess.run(cmd, check=True, capture_output=True, text=True, env=e).stdout


def gen(pair, args):
    d = os.path.join(OUT, pair)
    os.makedirs(d, exist_ok=True)
    # gen_g2o.py always writes a graph too; only its TUM files are kept.
    import tempfile
    with tempfile.TemporaryDirectory() as scratch:
        run([PY, os.path.join(SHARED, "gen_g2o.py"), os.path.join(scratch, "graph.g2o"), *args,
             "--gt-tum", os.path.join(d, "ref.tum"), "--init-tum", os.path.join(d, "est.tum")])


def read_tum(path):
    return np.loadtxt(path)


def quat_to_rot(q):  # x y z w
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def rot_to_quat(R):
    sys.path.insert(0, SHARED)
    from gen_g2o import quat_from_rot
    return quat_from_rot(R)


def axis_angle(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def evo_rpe_only(ref, est, env, extra):
    """ape_evo.sh passes its extra arguments to evo_ape too, which has no --all_pairs; for the
    all-pairs configurations run evo_rpe the same way ape_evo.sh does (same flags, stats.json
    and error_array.npy from --save_results), without and with -a."""
    import io
    import tempfile
    import zipfile
    from importlib.metadata import version
    evo_bin = env["EVO_BIN"]
    r = env.get("EVO_R", "trans_part")
    d = env.get("RPE_DELTA", "1")
    u = env.get("RPE_UNIT", "f")
    out = {"tool": "evo", "evo_version": version("evo"), "ref": ref, "est": est,
           "pose_relation": r, "rpe_delta": float(d), "rpe_delta_unit": u}
    with tempfile.TemporaryDirectory() as tmp:
        for name, align in [("rpe_noalign", []), ("rpe_align", ["-a"])]:
            z = os.path.join(tmp, name + ".zip")
            run([os.path.join(evo_bin, "evo_rpe"), "tum", ref, est, "-r", r, "--t_max_diff", "0.01",
                 "-d", d, "-u", u, *align, *extra, "--save_results", z, "--no_warnings"])
            with zipfile.ZipFile(z) as zf:
                stats = json.loads(zf.read("stats.json"))
                info = json.loads(zf.read("info.json"))
                stats["n"] = int(np.load(io.BytesIO(zf.read("error_array.npy"))).size)
            stats["title"] = info.get("title")
            out[name] = stats
    return out


def make_jitter():
    rng = np.random.default_rng(2024)
    d = os.path.join(OUT, "jitter3d")
    os.makedirs(d, exist_ok=True)
    ref = read_tum(os.path.join(OUT, "grid3d", "ref.tum"))
    est = read_tum(os.path.join(OUT, "grid3d", "est.tum"))
    s, R, t = 1.3, axis_angle([0.3, -0.5, 1.0], 0.7), np.array([5.0, -2.0, 1.5])
    rows = []
    for k, row in enumerate(est):
        if k % 7 == 3:
            continue
        stamp = row[0] + rng.uniform(-0.004, 0.004)
        p = s * (R @ row[1:4]) + t
        q = rot_to_quat(R @ quat_to_rot(row[4:8]))
        rows.append((stamp, p, q))
        if k in (5, 17, 30, 44, 58):
            rows.append((row[0] + 0.5, p + 0.1, q))
    rows.sort(key=lambda r: r[0])
    with open(os.path.join(d, "est.tum"), "w") as f:
        for stamp, p, q in rows:
            f.write("%.9f %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n" % (stamp, *p, *q))
    with open(os.path.join(d, "ref.tum"), "w") as f:
        for row in ref:
            f.write("%d %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n" % (int(row[0]), *row[1:]))


CONFIGS = [
    ("trans", {}, []),
    ("sim3", {}, ["-s"]),
    ("angle_deg", {"EVO_R": "angle_deg"}, []),
    ("angle_rad_d5", {"EVO_R": "angle_rad", "RPE_DELTA": "5"}, []),
    ("full", {"EVO_R": "full"}, []),
    ("rot_part", {"EVO_R": "rot_part"}, []),
    ("all_pairs_d3", {"RPE_DELTA": "3"}, ["--all_pairs"]),
    ("n_to_align20", {}, ["--n_to_align", "20"]),
]
METER_CONFIGS = [
    ("meters5", {"RPE_DELTA": "5", "RPE_UNIT": "m"}, []),
    ("meters5_all", {"RPE_DELTA": "5", "RPE_UNIT": "m"}, ["--all_pairs"]),
]


def main():
    gen("square2d", ["--seed", "42"])
    gen("grid3d", ["--3d", "--side", "8", "--laps", "2", "--seed", "7"])
    gen("long3d", ["--3d", "--side", "25", "--laps", "2", "--seed", "3"])
    make_jitter()
    runs = []
    for pair in ["square2d", "grid3d", "jitter3d", "long3d"]:
        configs = CONFIGS + (METER_CONFIGS if pair == "long3d" else [])
        ref = os.path.join(OUT, pair, "ref.tum")
        est = os.path.join(OUT, pair, "est.tum")
        for name, env, extra in configs:
            env = dict(env)
            env["EVO_BIN"] = os.path.join(VENV, "bin")
            shown = " ".join(f"{k}={v}" for k, v in env.items() if k != "EVO_BIN")
            if "--all_pairs" in extra:
                out = evo_rpe_only(ref, est, env, extra)
                out["command"] = (f"evo_rpe tum {ref} {est} -r {env.get('EVO_R', 'trans_part')} "
                                  f"--t_max_diff 0.01 -d {env.get('RPE_DELTA', '1')} "
                                  f"-u {env.get('RPE_UNIT', 'f')} {' '.join(extra)} [-a]")
            else:
                cmd = ["bash", os.path.join(SHARED, "ape_evo.sh"), ref, est, *extra]
                out = json.loads(run(cmd, env))
                out["command"] = ((shown + " " if shown else "") + "EVO_BIN=$VENV/bin bash "
                                  "../shared/tools/reference/ape_evo.sh " + " ".join(cmd[3:]))
            runs.append({"pair": pair, "config": name, "extra_args": extra,
                         "env": {k: v for k, v in env.items() if k != "EVO_BIN"}, "evo": out})
            print(pair, name, file=sys.stderr)
    doc = {
        "generator": "tools/reference-fixtures/evo_fixtures.py",
        "command": "VENV=.venv-reference .venv-reference/bin/python tools/reference-fixtures/evo_fixtures.py",
        "t_max_diff_s": 0.01,
        "runs": runs,
    }
    with open(os.path.join(OUT, "evo.json"), "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
