#!/usr/bin/env python3
"""Reference values of GTSAM 4.3.0's Lie-group maps, for `crates/slam-core/tests/gtsam_lie.rs`.

Regenerate (from the repository root, with the reference venv made by
`bash ../shared/tools/reference/setup.sh .venv-reference`):

    .venv-reference/bin/python tools/reference-fixtures/lie_gtsam.py > crates/slam-core/tests/fixtures/lie_gtsam.json

The output is deterministic: the random inputs come from `numpy.random.default_rng(SEED)` and the
special points (angles 0, 1e-12, ..., pi - 1e-9 and exact pi rotations) are listed explicitly.
Every number is written with Python's `repr` (via `json.dumps`), which round-trips float64
exactly, so the Rust test reads the very bits GTSAM produced.

Conventions (theory.md §0, §A.2, §A.10 item 6, §E.1):
* Rot3 tangent: omega.  Pose3 tangent: [omega; v] (rotation first).  Pose2 tangent:
  [vx, vy, omega].  NavState tangent: [dtheta; dp; dv].
* Right Jacobian J_r(xi):  Exp(xi + d) ~= Exp(xi) * Exp(J_r(xi) d).
  Left Jacobian  J_l(xi):  Exp(xi + d) ~= Exp(J_l(xi) d) * Exp(xi).
  Their inverses:  Log(Exp(xi) * Exp(d)) ~= xi + J_r^-1(xi) d,
                   Log(Exp(d) * Exp(xi)) ~= xi + J_l^-1(xi) d.
  Which of these each GTSAM `*Derivative` function returns is not assumed: this script checks
  it by central finite differences of GTSAM's own Expmap/Logmap at generic points and records
  the verdict (and the residuals) under "jacobian_kinds".

Besides GTSAM's outputs, the Pose2 cases with |omega| <= 1e-3 carry a "series_reference": the
same maps by exact rational power series (stdlib `fractions`), because GTSAM's own Pose2 formulas
lose digits there (their branch switches are measured and recorded under "pose2"/"branches").

Layout of the JSON: matrices are lists of rows; vectors are flat lists; a NavState is
{"R": 3x3, "p": [3], "v": [3]}; a Pose3 is its 4x4 homogeneous matrix; a Pose2 is its 3x3
homogeneous matrix (plus "xytheta").
"""

import importlib.metadata
import json
import platform
import sys
from fractions import Fraction

import gtsam
import numpy as np

SEED = 20240607
COMMAND = (
    ".venv-reference/bin/python tools/reference-fixtures/lie_gtsam.py"
    " > crates/slam-core/tests/fixtures/lie_gtsam.json"
)
PI = float(np.pi)

# Rotation angles of the special points (theory.md §A.2: both Taylor regimes, generic, near pi).
ANGLES = [0.0, 1e-12, 1e-9, 1e-6, 1e-3, 0.1, 1.0, 2.0, 3.0, PI - 1e-6, PI - 1e-9]
# Axes cycled through for the special points.
AXES = [
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [1.0, 1.0, 1.0],
    [1.0, -2.0, 3.0],
    [-0.3, 0.8, -0.5],
    [0.0, -1.0, 1.0],
]

# Pose2 cases with |omega| <= this also get an exact-series reference (see pose2_series_reference).
SERIES_OMEGA_MAX = 1e-3

# Finite-difference step and verdict thresholds for the Jacobian-kind check.
FD_STEP = 1e-6
FD_MATCH = 1e-7  # residual below this: "matches"
FD_MISMATCH = 1e-3  # the other candidate must be at least this far off


def vec(x):
    return [float(v) for v in np.asarray(x, dtype=float).reshape(-1)]


def mat(m):
    m = np.asarray(m, dtype=float)
    return [[float(v) for v in row] for row in m]


def unit(a):
    a = np.asarray(a, dtype=float)
    return a / np.linalg.norm(a)


def rot_vectors(rng, n_random):
    """Rotation vectors at the special angles along assorted axes, then random ones."""
    out = []
    for k, angle in enumerate(ANGLES):
        w = angle * unit(AXES[k % len(AXES)])
        out.append((f"angle={angle!r} axis={AXES[k % len(AXES)]}", w))
    for k in range(n_random):
        axis = unit(rng.normal(size=3))
        angle = rng.uniform(0.0, PI)
        out.append((f"random {k}", angle * axis))
    return out


def navstate_parts(s):
    return {"R": mat(s.attitude().matrix()), "p": vec(s.position()), "v": vec(s.velocity())}


def pose2_out(p):
    return {"matrix": mat(p.matrix()), "xytheta": [float(p.x()), float(p.y()), float(p.theta())]}


# ---------------------------------------------------------------------------------------------
# Finite-difference classification of GTSAM's Jacobians.
# ---------------------------------------------------------------------------------------------


def fd_jacobian(f, x):
    """Central differences of f: R^n -> R^n at x."""
    n = x.size
    J = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = FD_STEP
        J[:, i] = (np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2.0 * FD_STEP)
    return J


def candidate_jacobians(G, xi):
    """Numerical J_r, J_l, J_r^-1, J_l^-1 of group class G at tangent xi (via GTSAM's maps)."""
    X = G.Expmap(xi)
    # J_r: d/dd Log(Exp(xi)^-1 Exp(xi + d)) ; J_l: d/dd Log(Exp(xi + d) Exp(xi)^-1)
    jr = fd_jacobian(lambda d: G.Logmap(X.between(G.Expmap(xi + d))), np.zeros_like(xi))
    jl = fd_jacobian(lambda d: G.Logmap(G.Expmap(xi + d).compose(X.inverse())), np.zeros_like(xi))
    # J_r^-1: d/dd Log(Exp(xi) Exp(d)) ; J_l^-1: d/dd Log(Exp(d) Exp(xi))
    jr_inv = fd_jacobian(lambda d: G.Logmap(X.compose(G.Expmap(d))), np.zeros_like(xi))
    jl_inv = fd_jacobian(lambda d: G.Logmap(G.Expmap(d).compose(X)), np.zeros_like(xi))
    return {"right": jr, "left": jl}, {"right_inverse": jr_inv, "left_inverse": jl_inv}


def classify(name, fn, candidates, points):
    """Compares fn(point) with each numerical candidate at every point; returns the verdict."""
    residual = {k: 0.0 for k in candidates[0]}
    for cand, (label, arg) in zip(candidates, points):
        g = np.asarray(fn(arg))
        for k, j in cand.items():
            residual[k] = max(residual[k], float(np.max(np.abs(g - j))))
    best = min(residual, key=residual.get)
    others_far = all(v > FD_MISMATCH for k, v in residual.items() if k != best)
    verdict = best if residual[best] < FD_MATCH and others_far else "undetermined"
    return {
        "function": name,
        "kind": verdict,
        "fd_max_abs_residual": residual,
        "fd_step": FD_STEP,
        "points": [label for label, _ in points],
    }


def jacobian_kinds(rng):
    kinds = {}
    # Generic points only: finite differences near 0 or pi are not informative (J_r ~= J_l
    # near 0) or would step across the branch cut of Log (near pi).
    rotations = [unit([1, 2, 3]) * 0.7, unit([-2, 0.5, 1]) * 2.0, rng.normal(size=3) * 0.5]
    rot_pts = [(f"w={vec(w)}", w) for w in rotations]
    pose3_pts = []
    for w in rotations:
        xi = np.concatenate([w, rng.normal(size=3) * 1.5])
        pose3_pts.append((f"xi={vec(xi)}", xi))
    pose2_pts = [
        (f"xi={vec(x)}", np.array(x))
        for x in ([0.8, -0.4, 0.7], [-1.5, 2.0, -2.2], list(rng.normal(size=2)) + [1.3])
    ]

    for G, gname, pts in (
        (gtsam.Rot3, "Rot3", rot_pts),
        (gtsam.Pose3, "Pose3", pose3_pts),
        (gtsam.Pose2, "Pose2", pose2_pts),
    ):
        cands = [candidate_jacobians(G, x) for _, x in pts]
        kinds[f"{gname}.ExpmapDerivative(xi)"] = classify(
            f"{gname}.ExpmapDerivative", G.ExpmapDerivative, [c[0] for c in cands], pts
        )
        kinds[f"{gname}.LogmapDerivative(xi)"] = classify(
            f"{gname}.LogmapDerivative", G.LogmapDerivative, [c[1] for c in cands], pts
        )
        if gname in ("Pose3", "Pose2"):
            # The overload taking the group element: evaluated at X = Exp(xi).
            pose_pts = [(label + " (as Expmap(xi))", x) for label, x in pts]
            kinds[f"{gname}.LogmapDerivative(pose)"] = classify(
                f"{gname}.LogmapDerivative(pose)",
                lambda x, G=G: G.LogmapDerivative(G.Expmap(x)),
                [c[1] for c in cands],
                pose_pts,
            )
    return kinds


# ---------------------------------------------------------------------------------------------
# Cases.
# ---------------------------------------------------------------------------------------------


def rot3_cases(rng):
    cases = []
    for label, w in rot_vectors(rng, 5):
        R = gtsam.Rot3.Expmap(w)
        cases.append(
            {
                "label": label,
                "w": vec(w),
                "angle": float(np.linalg.norm(w)),
                "expmap": mat(R.matrix()),
                # Logmap of the GTSAM matrix just above.
                "logmap": vec(gtsam.Rot3.Logmap(R)),
                "expmap_derivative": mat(gtsam.Rot3.ExpmapDerivative(w)),
                "logmap_derivative": mat(gtsam.Rot3.LogmapDerivative(w)),
            }
        )
    at_pi = []
    for axis in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [1, -2, 3], [0, 1, -1]):
        a = unit(axis)
        R = 2.0 * np.outer(a, a) - np.eye(3)  # rotation by exactly pi about a (up to rounding)
        at_pi.append(
            {
                "label": f"pi about {axis}",
                "axis": vec(a),
                "R": mat(R),
                "logmap": vec(gtsam.Rot3.Logmap(gtsam.Rot3(R))),
            }
        )
    return {
        "cases": cases,
        "logmap_at_pi": at_pi,
        "logmap_at_pi_note": (
            "R = 2 a a^T - I is a rotation by pi: both +pi*a and -pi*a are logarithms, so compare "
            "up to sign (and |Log R| = pi). For the diagonal ones R is exact; for the others the "
            "matrix is rounded, which fixes a sign only at the 1e-16 level."
        ),
    }


def pose3_cases(rng):
    cases = []
    for label, w in rot_vectors(rng, 5):
        v = rng.normal(size=3) * 2.0
        xi = np.concatenate([w, v])
        T = gtsam.Pose3.Expmap(xi)
        cases.append(
            {
                "label": label,
                "xi": vec(xi),
                "expmap": mat(T.matrix()),
                "logmap": vec(gtsam.Pose3.Logmap(T)),
                "expmap_derivative": mat(gtsam.Pose3.ExpmapDerivative(xi)),
                "logmap_derivative_xi": mat(gtsam.Pose3.LogmapDerivative(xi)),
                "logmap_derivative_pose": mat(gtsam.Pose3.LogmapDerivative(T)),
                "adjoint_map": mat(T.AdjointMap()),
            }
        )
    pairs = []
    for k in range(6):
        xa = np.concatenate([unit(rng.normal(size=3)) * rng.uniform(0, 3), rng.normal(size=3) * 3])
        xb = np.concatenate([unit(rng.normal(size=3)) * rng.uniform(0, 3), rng.normal(size=3) * 3])
        a = gtsam.Pose3.Expmap(xa)
        b = gtsam.Pose3.Expmap(xb)
        p = rng.normal(size=3) * 5.0
        pairs.append(
            {
                "label": f"pair {k}",
                "a": mat(a.matrix()),
                "b": mat(b.matrix()),
                "p": vec(p),
                "between": mat(a.between(b).matrix()),
                "compose": mat(a.compose(b).matrix()),
                "inverse_a": mat(a.inverse().matrix()),
                "transform_from": vec(a.transformFrom(p)),
            }
        )
    return {"cases": cases, "pairs": pairs}


# ---------------------------------------------------------------------------------------------
# Pose2 at small omega: an independent reference from exact rational arithmetic.
#
# GTSAM's Pose2 maps lose accuracy at small |omega| (branches and cancellations, measured below in
# "pose2_branches"), so agreement with GTSAM there cannot pin slam-core down to round-off. For
# |omega| <= SERIES_OMEGA_MAX the script also evaluates the power series of the maps in exact
# rational arithmetic (fractions.Fraction) on the float64 inputs and rounds once to float64:
#   Exp(xi) = sum_k X^k / k!,  J_r(xi) = sum_k (-ad_xi)^k / (k+1)!,  J_r^-1 = exact inverse,
#   Log(R(theta), t) = [V(theta)^-1 t; theta],  V(theta) = sum_k (theta J)^k / (k+1)!,
# with X = [[0, -w, vx], [w, 0, vy], [0, 0, 0]] and ad_xi = [[0, -w, vy], [w, 0, -vx], [0, 0, 0]].
# Every term of order k carries |omega|^(k-1), so SERIES_TERMS terms leave a truncation error
# far below 1e-40; the only error is the final rounding (half an ulp).
# ---------------------------------------------------------------------------------------------

SERIES_TERMS = 16


def fmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(len(b))) for j in range(len(b[0]))]
            for i in range(len(a))]


def fexp_series(x, shift):
    """sum_{k < SERIES_TERMS} x^k / (k + shift)!  for a square Fraction matrix x."""
    n = len(x)
    power = [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]
    total = [[Fraction(0)] * n for _ in range(n)]
    fact = Fraction(1)
    for j in range(1, shift + 1):
        fact *= j
    for k in range(SERIES_TERMS):
        total = [[total[i][j] + power[i][j] / fact for j in range(n)] for i in range(n)]
        power = fmul(power, x)
        fact *= k + 1 + shift
    return total


def finv(a):
    """Exact inverse (Gauss-Jordan) of a square Fraction matrix."""
    n = len(a)
    m = [list(row) + [Fraction(int(i == j)) for j in range(n)] for i, row in enumerate(a)]
    for c in range(n):
        p = next(r for r in range(c, n) if m[r][c] != 0)
        m[c], m[p] = m[p], m[c]
        piv = m[c][c]
        m[c] = [v / piv for v in m[c]]
        for r in range(n):
            if r != c and m[r][c] != 0:
                f = m[r][c]
                m[r] = [vr - f * vc for vr, vc in zip(m[r], m[c])]
    return [row[n:] for row in m]


def to_float(m):
    return [[float(v) for v in row] for row in m]


def pose2_series_reference(xi, pose):
    vx, vy, w = (Fraction(float(v)) for v in xi)
    zero = Fraction(0)
    hat = [[zero, -w, vx], [w, zero, vy], [zero, zero, zero]]
    ad = [[zero, w, -vy], [-w, zero, vx], [zero, zero, zero]]  # this is -ad_xi
    jr = fexp_series(ad, 1)
    # Log of GTSAM's pose: theta as GTSAM (and slam-core) take it, atan2(s, c) in float64.
    theta = Fraction(float(pose.theta()))
    V = fexp_series([[zero, -theta], [theta, zero]], 1)
    t = [[Fraction(float(pose.x()))], [Fraction(float(pose.y()))]]
    rho = fmul(finv(V), t)
    log = [rho[0][0], rho[1][0], theta]
    ad_log = [[zero, log[2], -log[1]], [-log[2], zero, log[0]], [zero, zero, zero]]
    return {
        "expmap": to_float(fexp_series(hat, 0)),
        "logmap": [float(v) for v in log],
        "expmap_derivative": to_float(jr),
        "logmap_derivative_xi": to_float(finv(jr)),
        "logmap_derivative_pose": to_float(finv(fexp_series(ad_log, 1))),
    }


def pose2_branches():
    """Measures where GTSAM's Pose2 maps switch to their small-angle branches."""
    v = np.array([1.0, 2.0])

    def first_order_jacobians(w):
        xi = np.array([v[0], v[1], w])
        return (gtsam.Pose2.ExpmapDerivative(xi)[0, 1] == 0.0
                and gtsam.Pose2.LogmapDerivative(xi)[0, 1] == 0.0)

    def translation_unchanged(w):
        xi = np.array([v[0], v[1], w])
        return (gtsam.Pose2.Expmap(xi).x() == v[0]
                and gtsam.Pose2.Logmap(gtsam.Pose2(v[0], v[1], w))[0] == v[0])

    branches = {
        "note": (
            "Measured on GTSAM 4.3.0: for |omega| below 'derivative_threshold' "
            "Pose2.ExpmapDerivative/LogmapDerivative return the first-order forms "
            "[[1, 0, -+vy/2], [0, 1, +-vx/2], [0, 0, 1]] (the off-diagonal omega/2 is dropped). "
            "Above it their closed forms divide the rounded 1 - cos(omega) by omega "
            "(ExpmapDerivative: error ~ eps*|v|/omega^2) or take 1/omega - cot(omega/2)/2 "
            "(LogmapDerivative: error ~ eps*|v|/omega^3). For |omega| below 'map_threshold' "
            "Expmap and Logmap return (vx, vy, omega) resp. (x, y, theta) unchanged; above it "
            "they divide a difference of O(omega |v|) by omega (error ~ eps*|v|/omega)."
        ),
        "derivative_threshold": 1e-5,
        "derivative_first_order_at_0.99x": bool(first_order_jacobians(0.99e-5)),
        "derivative_first_order_at_1.01x": bool(first_order_jacobians(1.01e-5)),
        "map_threshold": 1e-10,
        "map_identity_branch_at_0.99x": bool(translation_unchanged(0.99e-10)),
        "map_identity_branch_at_1.01x": bool(translation_unchanged(1.01e-10)),
    }
    # The note above (and the error model of the Rust test) depend on these switch points.
    assert branches["derivative_first_order_at_0.99x"]
    assert not branches["derivative_first_order_at_1.01x"]
    assert branches["map_identity_branch_at_0.99x"]
    assert not branches["map_identity_branch_at_1.01x"]
    return branches


def pose2_cases(rng):
    cases = []
    omegas = [(s * a) for s, a in zip([1, -1] * 6, ANGLES)]
    # Just above GTSAM's derivative branch switch (1e-5), where its cancellation is worst.
    omegas += [1.5e-5, -1e-4]
    n_special = len(omegas)
    omegas += list(rng.uniform(-PI, PI, size=4))
    for k, omega in enumerate(omegas):
        v = rng.normal(size=2) * 2.0
        xi = np.array([v[0], v[1], omega])
        P = gtsam.Pose2.Expmap(xi)
        case = {
            "label": f"omega={float(omega)!r}" if k < n_special else f"random {k}",
            "xi": vec(xi),
            "expmap": pose2_out(P),
            "logmap": vec(gtsam.Pose2.Logmap(P)),
            "expmap_derivative": mat(gtsam.Pose2.ExpmapDerivative(xi)),
            "logmap_derivative_xi": mat(gtsam.Pose2.LogmapDerivative(xi)),
            "logmap_derivative_pose": mat(gtsam.Pose2.LogmapDerivative(P)),
            "adjoint_map": mat(P.AdjointMap()),
        }
        if abs(omega) <= SERIES_OMEGA_MAX:
            case["series_reference"] = pose2_series_reference(xi, P)
        cases.append(case)
    return {
        "cases": cases,
        "branches": pose2_branches(),
        "series_reference_note": (
            "For |omega| <= %r, 'series_reference' holds the same maps evaluated by exact "
            "rational power series on the float64 inputs (not GTSAM), rounded once: the truth "
            "to half an ulp, for the cases where GTSAM's own Pose2 formulas are inaccurate."
            % SERIES_OMEGA_MAX
        ),
    }


def random_navstate(rng, angle_max=3.0):
    R = gtsam.Rot3.Expmap(unit(rng.normal(size=3)) * rng.uniform(0, angle_max))
    return gtsam.NavState(R, rng.normal(size=3) * 10.0, rng.normal(size=3) * 3.0)


def navstate_cases(rng):
    cases = []
    for label, w in rot_vectors(rng, 3):
        xi = np.concatenate([w, rng.normal(size=3) * 2.0, rng.normal(size=3) * 2.0])
        X = gtsam.NavState.Expmap(xi)
        cases.append(
            {
                "label": label,
                "xi": vec(xi),
                "expmap": navstate_parts(X),
                "logmap": vec(gtsam.NavState.Logmap(X)),
            }
        )
    retract = []
    for k in range(6):
        s = random_navstate(rng)
        scale = [1e-3, 0.1, 1.0][k % 3]
        delta = rng.normal(size=9) * scale
        retract.append(
            {
                "label": f"retract {k}",
                "state": navstate_parts(s),
                "delta": vec(delta),
                "result": navstate_parts(s.retract(delta)),
            }
        )
    local = []
    for k in range(6):
        a = random_navstate(rng)
        b = random_navstate(rng)
        local.append(
            {
                "label": f"local {k}",
                "a": navstate_parts(a),
                "b": navstate_parts(b),
                "local": vec(a.localCoordinates(b)),
            }
        )
    return {"cases": cases, "retract": retract, "local_coordinates": local}


def main():
    rng = np.random.default_rng(SEED)
    try:
        gtsam_version = gtsam.__version__
    except AttributeError:
        gtsam_version = importlib.metadata.version("gtsam")
    out = {
        "generator": "tools/reference-fixtures/lie_gtsam.py",
        "command": COMMAND,
        "gtsam_version": gtsam_version,
        "gtsam_version_source": (
            "gtsam.__version__" if hasattr(gtsam, "__version__") else "importlib.metadata"
        ),
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
        "seed": SEED,
        "conventions": {
            "Rot3": "tangent omega",
            "Pose3": "tangent [omega; v] (rotation first); pose stored as 4x4 matrix",
            "Pose2": "tangent [vx, vy, omega]; pose stored as 3x3 matrix and (x, y, theta)",
            "NavState": "tangent [dtheta; dp; dv]; state stored as R (3x3), p, v",
            "right_jacobian": "Exp(xi + d) ~= Exp(xi) Exp(J_r d)",
            "left_jacobian": "Exp(xi + d) ~= Exp(J_l d) Exp(xi)",
            "matrices": "lists of rows",
        },
        "jacobian_kinds": jacobian_kinds(rng),
        "rot3": rot3_cases(rng),
        "pose3": pose3_cases(rng),
        "pose2": pose2_cases(rng),
        "navstate": navstate_cases(rng),
    }
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
