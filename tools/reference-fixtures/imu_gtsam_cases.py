#!/usr/bin/env python3
"""GTSAM 4.3 reference cases for crates/imu-preint/tests/fixtures/ (IMU pre-integration and factor).

usage: imu_gtsam_cases.py [--out-dir crates/imu-preint/tests/fixtures] [--only NAME ...] [--list]

Writes one JSON per case, `gtsam_<name>.json`, with everything the Rust tests compare:
the samples (integer nanosecond times, so Rust and GTSAM integrate the same dt =
(t_ns[k+1] - t_ns[k]) * 1e-9), parameters, and for each of the four variants of
../shared/tools/reference/imu_gtsam.py (imu_tangent, imu_manifold, combined_tangent,
combined_manifold): the deltas, preintMeasCov, residualCovariance, the bias Jacobians in
Forster's convention (from GTSAM's predict() H2, as imu_gtsam.py converts them) and their
central finite differences of a full GTSAM re-integration, and an IMU-factor check: states
x_i, x_j and biases, GTSAM's prediction, and the error, whitened error and cost in both error
charts (Logmap, GTSAM 4.3's default, and ComponentWise): "factor" with b_i = biasHat + an
offset (so the first-order bias correction is exercised), "factor_at_bias_hat" with
b_i = biasHat.

The factor values come from gtsam.ImuFactor2 / gtsam.CombinedImuFactor for the tangent
variants (the only PIM type the wheel's factors accept). For the manifold variants they are
assembled from the same GTSAM pieces ImuFactorT::evaluateError uses (pim.predict,
NavState.logmap / localCoordinates, noiseModel.Gaussian.Covariance(residualCovariance())); the
JSON's "assembled_vs_factor_max_abs" records how that assembly agrees with the real factor on
the tangent variants.

The case `seed0_10s` reads ../shared/datasets/imu/imu_seed0_10s.csv ($SLAM_DATA) as
imu_gtsam.py does (float time differences) and stores no samples: the Rust test reads the CSV.

Sequences are generated with imu_gtsam.py's own gen_sequence (seeded numpy), which this
script imports, as it imports its integrate / bias_jacobians / fd_jacobians.
Run from the repository root with the reference venv:
    .venv-reference/bin/python tools/reference-fixtures/imu_gtsam_cases.py
"""
import argparse
import json
import os
import sys
from importlib.metadata import version as _version
from types import SimpleNamespace

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
REFERENCE = os.path.normpath(os.path.join(ROOT, "..", "shared", "tools", "reference"))
sys.path.insert(0, REFERENCE)
import gtsam  # noqa: E402
import imu_gtsam as ref  # noqa: E402

DEFAULTS = dict(gravity=9.81, accel_sigma=2.0e-3, gyro_sigma=1.7e-4, integration_sigma=1e-4,
                bias_acc_rw=3.0e-3, bias_gyro_rw=1.9e-5, no_noise=False,
                bias_acc=[0.1, -0.05, 0.2], bias_gyro=[0.01, -0.02, 0.005])

CASES = [
    dict(name="rate100_2s_seed1", about="100 Hz for 2 s, bias estimate = the generating bias",
         seed=1, rate=100.0, seconds=2.0),
    dict(name="rate400_1s_seed2_zero_bias_hat",
         about="400 Hz for 1 s, other biases, integrated with a zero bias estimate",
         seed=2, rate=400.0, seconds=1.0, bias_acc=[0.3, 0.1, -0.2],
         bias_gyro=[-0.02, 0.03, 0.01], bias_hat="zero"),
    dict(name="rate50_8s_seed3_noisy",
         about="50 Hz for 8 s (rotation past 0.5 rad), 5x the noise densities",
         seed=3, rate=50.0, seconds=8.0, accel_sigma=1.0e-2, gyro_sigma=8.5e-4,
         integration_sigma=0.0),
    dict(name="lever_arm_rate200_1s_seed4",
         about="200 Hz for 1 s, IMU at body_P_sensor = (RzRyRx(0.1, -0.2, 0.3), (0.2, -0.1, 0.05))",
         seed=4, rate=200.0, seconds=1.0,
         body_P_sensor=dict(rzryrx=[0.1, -0.2, 0.3], t=[0.2, -0.1, 0.05])),
    dict(name="rotated_sensor_rate200_1s_seed5",
         about="200 Hz for 1 s, IMU rotated (RzRyRx(-0.3, 0.2, 1.1)), no lever arm",
         seed=5, rate=200.0, seconds=1.0,
         body_P_sensor=dict(rzryrx=[-0.3, 0.2, 1.1], t=[0.0, 0.0, 0.0])),
    dict(name="jittered_dt_seed6",
         about="nominal 200 Hz for 1 s with sample times jittered by up to +-1.5 ms",
         seed=6, rate=200.0, seconds=1.0, jitter_ns=1_500_000),
    dict(name="partial_interval_seed7",
         about="100 Hz samples over 0.5 s; the interval [0.0123 s, 0.4567 s] splits the first and last",
         seed=7, rate=100.0, seconds=0.5, interval_ns=[12_300_000, 456_700_000]),
    dict(name="fast_rotation_seed8",
         about="100 Hz for 2 s with a constant 1.17 rad/s added to the rates (rotation to 2.3 rad)",
         seed=8, rate=100.0, seconds=2.0, gyro_offset=[0.7, -0.5, 0.8]),
    dict(name="seed0_10s", about="../shared/datasets/imu/imu_seed0_10s.csv with its .gtsam.json parameters",
         dataset="imu/imu_seed0_10s.csv"),
]

STATE_I = gtsam.NavState(gtsam.Rot3.Ypr(0.4, -0.2, 0.1), np.array([1.0, -2.0, 0.5]),
                         np.array([0.4, 0.2, -0.1]))
BIAS_I_OFFSET = np.array([0.005, -0.01, 0.015, -0.002, 0.0025, -0.003])
STATE_J_OFFSET = np.array([0.01, -0.02, 0.015, 0.05, -0.03, 0.02, 0.02, 0.01, -0.03])
BIAS_J_OFFSET = np.array([0.002, -0.001, 0.003, 0.0002, -0.0001, 0.0003])


def data_dir():
    d = os.environ.get("SLAM_DATA")
    return d if d else os.path.normpath(os.path.join(ROOT, "..", "shared", "datasets"))


def nav_dict(x):
    return {"R": x.attitude().matrix().tolist(), "p": np.asarray(x.position()).tolist(),
            "v": np.asarray(x.velocity()).tolist()}


def bias_of(v):
    return gtsam.imuBias.ConstantBias(np.asarray(v[:3], float), np.asarray(v[3:], float))


def factor_check(name, pim, params, bias_hat, combined, bias_offset):
    """Error, whitened error and cost at fixed states, in both error charts."""
    bias_i = bias_of(bias_hat.vector() + bias_offset)
    bias_j = bias_of(bias_i.vector() + BIAS_J_OFFSET)
    predicted = pim.predict(STATE_I, bias_i)
    state_j = predicted.retract(STATE_J_OFFSET)
    noise = gtsam.noiseModel.Gaussian.Covariance(pim.residualCovariance())
    out = {"state_i": nav_dict(STATE_I), "state_j": nav_dict(state_j),
           "bias_i": bias_i.vector().tolist(), "predicted": nav_dict(predicted)}
    if combined:
        out["bias_j"] = bias_j.vector().tolist()
    tangent = name.endswith("tangent")
    modes = (("logmap", gtsam.ImuFactorErrorMode.Logmap),
             ("componentwise", gtsam.ImuFactorErrorMode.ComponentWise))
    assembled_diff = 0.0
    for label, mode in modes:
        params.setImuFactorErrorMode(mode)
        nav = state_j.logmap(predicted) if label == "logmap" else state_j.localCoordinates(predicted)
        assembled = np.concatenate([nav, bias_i.vector() - bias_j.vector()]) if combined else nav
        if tangent:
            values = gtsam.Values()
            if combined:
                f = gtsam.CombinedImuFactor(1, 2, 3, 4, 5, 6, pim)
                values.insert(1, STATE_I.pose()); values.insert(2, STATE_I.velocity())
                values.insert(3, state_j.pose()); values.insert(4, state_j.velocity())
                values.insert(5, bias_i); values.insert(6, bias_j)
            else:
                f = gtsam.ImuFactor2(1, 2, 3, pim)
                values.insert(1, STATE_I); values.insert(2, state_j); values.insert(3, bias_i)
            error = np.asarray(f.unwhitenedError(values))
            whitened = np.asarray(f.whitenedError(values))
            cost = f.error(values)
            installed = f.noiseModel().covariance()
            assembled_diff = max(assembled_diff, float(np.abs(error - assembled).max()),
                                 float(np.abs(whitened - noise.whiten(assembled)).max()),
                                 float(np.abs(installed - pim.residualCovariance()).max()))
            source = "gtsam.CombinedImuFactor" if combined else "gtsam.ImuFactor2"
        else:
            error = assembled
            whitened = np.asarray(noise.whiten(assembled))
            cost = 0.5 * float(whitened @ whitened)
            source = ("pim.predict + NavState.%s + noiseModel.Gaussian.Covariance(residualCovariance())"
                      % ("logmap" if label == "logmap" else "localCoordinates"))
        out["error_" + label] = error.tolist()
        out["whitened_" + label] = whitened.tolist()
        out["cost_" + label] = cost
        out["source_" + label] = source
    params.setImuFactorErrorMode(gtsam.ImuFactorErrorMode.Logmap)
    if tangent:
        out["assembled_vs_factor_max_abs"] = assembled_diff
    return out


def run_case(case):
    a = SimpleNamespace(**{**DEFAULTS, **{k: v for k, v in case.items() if k in DEFAULTS}})
    interval = case.get("interval_ns")
    rows = None
    if "dataset" in case:
        path = os.path.join(data_dir(), case["dataset"])
        meta = json.load(open(path.replace(".csv", ".gtsam.json")))
        for k in ("gravity", "accel_sigma", "gyro_sigma", "integration_sigma", "bias_acc_rw", "bias_gyro_rw"):
            setattr(a, k, meta["params"][k])
        t, acc, gyr = ref.read_csv(path)
        dts = [float(t[k + 1] - t[k]) for k in range(len(t) - 1)]
        pieces = [(k, dts[k]) for k in range(len(dts))]
        bias_hat = gtsam.imuBias.ConstantBias(np.array(meta["bias_hat"]["acc"]), np.array(meta["bias_hat"]["gyro"]))
        source = {"dataset": case["dataset"]}
    else:
        a.seed, a.rate, a.seconds = case["seed"], case["rate"], case["seconds"]
        t, acc, gyr = ref.gen_sequence(a)
        if "gyro_offset" in case:
            gyr = gyr + np.array(case["gyro_offset"])
        t_ns = np.round(t * 1e9).astype(np.int64)
        if "jitter_ns" in case:
            rng = np.random.default_rng(1000 + case["seed"])
            t_ns[1:-1] += rng.integers(-case["jitter_ns"], case["jitter_ns"] + 1, len(t_ns) - 2)
            assert np.all(np.diff(t_ns) > 0)
        if interval:
            s_ns, e_ns = interval
            pieces = []
            for k in range(len(t_ns) - 1):
                lo, hi = max(t_ns[k], s_ns), min(t_ns[k + 1], e_ns)
                if hi > lo:
                    pieces.append((k, float(hi - lo) * 1e-9))
        else:
            pieces = [(k, float(t_ns[k + 1] - t_ns[k]) * 1e-9) for k in range(len(t_ns) - 1)]
        hat = case.get("bias_hat", "true")
        bias_hat = (gtsam.imuBias.ConstantBias(np.array(a.bias_acc), np.array(a.bias_gyro)) if hat == "true"
                    else gtsam.imuBias.ConstantBias())
        rows = [[int(t_ns[k])] + acc[k].tolist() + gyr[k].tolist() for k in range(len(t_ns))]
        source = {"generator": "imu_gtsam.gen_sequence", "seed": a.seed, "rate_hz": a.rate,
                  "seconds": a.seconds, "true_bias_acc": a.bias_acc, "true_bias_gyro": a.bias_gyro,
                  "bias_hat": hat, "jitter_ns": case.get("jitter_ns"),
                  "gyro_offset": case.get("gyro_offset")}
    acc_l = [np.ascontiguousarray(acc[k]) for k, _ in pieces]
    gyr_l = [np.ascontiguousarray(gyr[k]) for k, _ in pieces]
    dts_l = [dt for _, dt in pieces]
    bps = case.get("body_P_sensor")
    body_P_sensor = None
    if bps:
        body_P_sensor = gtsam.Pose3(gtsam.Rot3.RzRyRx(*bps["rzryrx"]), np.array(bps["t"], float))
    out = {
        "generator": "tools/reference-fixtures/imu_gtsam_cases.py",
        "command": ".venv-reference/bin/python tools/reference-fixtures/imu_gtsam_cases.py --only " + case["name"],
        "gtsam_version": _version("gtsam"),
        "case": case["name"], "about": case["about"], "source": source,
        "params": {"gravity": a.gravity, "n_gravity": [0.0, 0.0, -a.gravity], "frame": "MakeSharedU (Z up)",
                   "accel_sigma": a.accel_sigma, "gyro_sigma": a.gyro_sigma,
                   "integration_sigma": a.integration_sigma, "bias_acc_rw": a.bias_acc_rw,
                   "bias_gyro_rw": a.bias_gyro_rw,
                   "body_P_sensor": None if body_P_sensor is None else {
                       "R": body_P_sensor.rotation().matrix().tolist(),
                       "t": np.asarray(body_P_sensor.translation()).tolist()}},
        "bias_hat": {"acc": bias_hat.accelerometer().tolist(), "gyro": bias_hat.gyroscope().tolist()},
        "dt_convention": "sample k held over (t_ns[k+1] - t_ns[k]) * 1e-9 s" if rows else
                         "row k integrated over t[k+1]-t[k] (float seconds), as imu_gtsam.py",
        "interval_ns": interval,
        "n_integrations": len(pieces),
        "samples_t_ns_acc_gyro": rows,
        "variants": {},
    }
    for name, (clsname, combined) in ref.VARIANTS.items():
        cls = getattr(gtsam, clsname)
        params = ref.make_params(a, combined)
        if body_P_sensor is not None:
            params.setBodyPSensor(body_P_sensor)
        pim = ref.integrate(cls, params, bias_hat, acc_l, gyr_l, dts_l)
        bj = ref.bias_jacobians(pim, bias_hat)
        fd = ref.fd_jacobians(cls, params, bias_hat, acc_l, gyr_l, dts_l)
        res = {
            "class": "gtsam." + clsname,
            "deltaTij": pim.deltaTij(),
            "deltaRij": pim.deltaRij().matrix().tolist(),
            "deltaPij": pim.deltaPij().tolist(),
            "deltaVij": pim.deltaVij().tolist(),
            "preintMeasCov": pim.preintMeasCov().tolist(),
            "residualCovariance": pim.residualCovariance().tolist(),
            "bias_jacobians": bj,
            "bias_jacobians_fd": {k: np.asarray(v).tolist() for k, v in fd.items()},
            "fd_max_abs_diff": max(float(np.abs(np.array(bj[k]) - fd[k]).max()) for k in fd),
            "factor": factor_check(name, pim, params, bias_hat, combined, BIAS_I_OFFSET),
            "factor_at_bias_hat": factor_check(name, pim, params, bias_hat, combined, np.zeros(6)),
        }
        out["variants"][name] = res
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out-dir", default=os.path.join(ROOT, "crates", "imu-preint", "tests", "fixtures"))
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--list", action="store_true")
    args = ap.parse_args()
    if args.list:
        for c in CASES:
            print("%-34s %s" % (c["name"], c["about"]))
        return 0
    os.makedirs(args.out_dir, exist_ok=True)
    for case in CASES:
        if args.only and case["name"] not in args.only:
            continue
        out = run_case(case)
        if not args.only:
            out["command"] = ".venv-reference/bin/python tools/reference-fixtures/imu_gtsam_cases.py"
        path = os.path.join(args.out_dir, "gtsam_%s.json" % case["name"])
        with open(path, "w") as fh:
            json.dump(out, fh, indent=None, separators=(",", ":"))
            fh.write("\n")
        worst = max(v["fd_max_abs_diff"] for v in out["variants"].values())
        print("%s: %d integrations, fd_max_abs_diff %.2e -> %s" % (case["name"], out["n_integrations"], worst,
                                                                  os.path.relpath(path, ROOT)), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
