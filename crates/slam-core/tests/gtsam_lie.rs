//! Digit-level comparison of slam-core's Lie-group maps with GTSAM 4.3.0 (the PyPI wheel).
//!
//! The fixture `fixtures/lie_gtsam.json` is produced by
//! `tools/reference-fixtures/lie_gtsam.py` (its header has the exact command). It holds, for
//! each case, the inputs and GTSAM's outputs at full `f64` precision, plus — under
//! `"jacobian_kinds"` — which Jacobian (right or left, or their inverses) each GTSAM
//! `*Derivative` function was found to be, by finite differences of GTSAM's own maps. The tests
//! below select the slam-core function from that verdict instead of assuming it.
//!
//! Every comparison is an element-wise maximum absolute difference against an explicit
//! tolerance. Run with `--nocapture` to see the maximum difference found per function.

use std::collections::BTreeMap;

use nalgebra::{Point3, SMatrix, SVector, Vector2, Vector3};
use serde_json::Value;
use slam_core::lie::{LieGroup, NavState, Se2, Se3, So2, So3};

/// The fixture, embedded at compile time.
const FIXTURE: &str = include_str!("fixtures/lie_gtsam.json");

/// Tolerance for every Rot3, Pose3 and NavState comparison, and for Pose2 at generic angles.
///
/// Measured: the two agree to ≤ 1e-14 (entries up to ~15) except for 5e-14 (Pose3 Jacobians at θ = 1e-3, Rot3 and
/// Pose3 `LogmapDerivative` at θ = π − 1e-6) and 1.5e-13 (NavState `Logmap` at π − 1e-6). An
/// offline 50-digit mpmath evaluation of those cases (series of `exp` and `dexp`, not the closed
/// forms) puts slam-core within 1e-15 of the exact values and GTSAM at the 5e-14 / 1.5e-13
/// (its small-angle and near-π rounding), so 1e-12 keeps a margin of ≥ 6× over GTSAM's own error.
const TOL: f64 = 1e-12;

fn fixture() -> Value {
    serde_json::from_str(FIXTURE).expect("fixtures/lie_gtsam.json is valid JSON")
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("expected a number, got {v}"))
}

fn list(v: &Value) -> &Vec<Value> {
    v.as_array().unwrap_or_else(|| panic!("expected a list, got {v}"))
}

/// A flat list of `N` numbers.
fn vector<const N: usize>(v: &Value) -> SVector<f64, N> {
    let xs = list(v);
    assert_eq!(xs.len(), N, "vector length");
    SVector::from_fn(|i, _| num(&xs[i]))
}

/// A list of `R` rows of `C` numbers.
fn matrix<const R: usize, const C: usize>(v: &Value) -> SMatrix<f64, R, C> {
    let rows = list(v);
    assert_eq!(rows.len(), R, "matrix rows");
    for row in rows {
        assert_eq!(list(row).len(), C, "matrix columns");
    }
    SMatrix::from_fn(|i, j| num(&list(&rows[i])[j]))
}

fn label(case: &Value) -> &str {
    case["label"].as_str().unwrap_or("?")
}

/// GTSAM's `{"R", "p", "v"}` navigation state.
fn nav_state(v: &Value) -> NavState {
    NavState::new(
        So3::from_matrix_unchecked(matrix::<3, 3>(&v["R"])),
        vector::<3>(&v["p"]),
        vector::<3>(&v["v"]),
    )
}

/// A 4×4 homogeneous matrix as an [`Se3`].
fn se3(v: &Value) -> Se3 {
    let m = matrix::<4, 4>(v);
    Se3::new(
        So3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned()),
        m.fixed_view::<3, 1>(0, 3).into_owned(),
    )
}

/// A Pose2 `{"matrix", "xytheta"}` as an [`Se2`], keeping GTSAM's stored `cos`/`sin`.
fn se2(v: &Value) -> Se2 {
    let m = matrix::<3, 3>(&v["matrix"]);
    let rotation = So2::from_cos_sin(m[(0, 0)], m[(1, 0)]).expect("finite rotation");
    Se2::from_parts(rotation, Vector2::new(m[(0, 2)], m[(1, 2)]))
}

/// The verdict of the generator's finite-difference check for a GTSAM function.
fn jacobian_kind(fx: &Value, key: &str) -> String {
    let kind = fx["jacobian_kinds"][key]["kind"]
        .as_str()
        .unwrap_or_else(|| panic!("no jacobian kind recorded for {key}"));
    assert_ne!(kind, "undetermined", "{key}: the generator could not tell which Jacobian it is");
    kind.to_owned()
}

/// `[a, b; c, d]` with every digit, for failure messages.
fn rows<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> String {
    let rows: Vec<String> = (0..R)
        .map(|i| (0..C).map(|j| format!("{:?}", m[(i, j)])).collect::<Vec<_>>().join(", "))
        .collect();
    format!("[{}]", rows.join("; "))
}

/// Collects the differences of one group's comparisons; reports every failure at the end.
struct Checker {
    group: &'static str,
    /// Per function: (max abs difference, case label, tolerance at that case).
    max: BTreeMap<String, (f64, String, f64)>,
    failures: Vec<String>,
}

impl Checker {
    fn new(group: &'static str) -> Self {
        Self { group, max: BTreeMap::new(), failures: Vec::new() }
    }

    /// Compares `ours` with `gtsam` element-wise against the absolute tolerance `tol`.
    fn check<const R: usize, const C: usize>(
        &mut self,
        function: &str,
        case: &str,
        ours: &SMatrix<f64, R, C>,
        gtsam: &SMatrix<f64, R, C>,
        tol: f64,
    ) {
        // A non-finite result of ours must fail, and `amax` would skip a NaN.
        let diff =
            if ours.iter().all(|v| v.is_finite()) { (ours - gtsam).amax() } else { f64::INFINITY };
        let entry = self.max.entry(function.to_owned()).or_insert((0.0, String::new(), tol));
        if diff > entry.0 {
            *entry = (diff, case.to_owned(), tol);
        }
        if diff > tol {
            self.failures.push(format!(
                "{} {function} [{case}]: max |diff| = {diff:.3e} > tol {tol:.1e}\n  \
                 slam-core: {}\n  GTSAM:     {}",
                self.group,
                rows(ours),
                rows(gtsam)
            ));
        }
    }

    /// Prints the maxima and panics with every failure.
    fn finish(self) {
        for (function, (diff, case, tol)) in &self.max {
            println!(
                "{:<9} {function:<40} max |diff| {diff:.2e} (tol {tol:.0e}) at [{case}]",
                self.group
            );
        }
        assert!(
            self.failures.is_empty(),
            "{} disagreement(s):\n{}",
            self.failures.len(),
            self.failures.join("\n")
        );
    }
}

/// Rot3: `Expmap`, `Logmap` (of GTSAM's matrix), `ExpmapDerivative` and `LogmapDerivative`
/// against `So3::exp`, `log`, and the Jacobian the generator identified (right / right inverse).
#[test]
fn rot3_maps_match_gtsam() {
    let fx = fixture();
    let exp_kind = jacobian_kind(&fx, "Rot3.ExpmapDerivative(xi)");
    let log_kind = jacobian_kind(&fx, "Rot3.LogmapDerivative(xi)");
    let mut c = Checker::new("Rot3");
    for case in list(&fx["rot3"]["cases"]) {
        let name = label(case);
        let w = vector::<3>(&case["w"]);
        let r = So3::exp(&w);
        c.check("Expmap", name, r.matrix(), &matrix::<3, 3>(&case["expmap"]), TOL);

        let r_gtsam = So3::from_matrix_unchecked(matrix::<3, 3>(&case["expmap"]));
        c.check("Logmap", name, &r_gtsam.log(), &vector::<3>(&case["logmap"]), TOL);

        let j = match exp_kind.as_str() {
            "right" => So3::right_jacobian(&w),
            _ => So3::left_jacobian(&w),
        };
        c.check("ExpmapDerivative", name, &j, &matrix::<3, 3>(&case["expmap_derivative"]), TOL);
        let j = match log_kind.as_str() {
            "right_inverse" => So3::right_jacobian_inverse(&w),
            _ => So3::left_jacobian_inverse(&w),
        };
        c.check("LogmapDerivative", name, &j, &matrix::<3, 3>(&case["logmap_derivative"]), TOL);
    }
    c.finish();
}

/// Rot3 `Logmap` at exactly π (`R = 2aaᵀ − I`), where `±π·a` are both logarithms: compares up
/// to sign, and checks that the norm is π.
#[test]
fn rot3_logmap_at_pi_matches_gtsam_up_to_sign() {
    let fx = fixture();
    let mut c = Checker::new("Rot3");
    for case in list(&fx["rot3"]["logmap_at_pi"]) {
        let name = label(case);
        let ours = So3::from_matrix_unchecked(matrix::<3, 3>(&case["R"])).log();
        let gtsam = vector::<3>(&case["logmap"]);
        let signed = if ours.dot(&gtsam) < 0.0 { -ours } else { ours };
        c.check("Logmap at pi (up to sign)", name, &signed, &gtsam, TOL);
        let norm = SMatrix::<f64, 1, 1>::new(ours.norm());
        c.check(
            "|Logmap| at pi",
            name,
            &norm,
            &SMatrix::<f64, 1, 1>::new(core::f64::consts::PI),
            TOL,
        );
    }
    c.finish();
}

/// Pose3: `Expmap` (4×4), `Logmap` (of GTSAM's pose), `ExpmapDerivative`, both overloads of
/// `LogmapDerivative` (tangent and pose) and `AdjointMap`.
#[test]
fn pose3_maps_match_gtsam() {
    let fx = fixture();
    let exp_kind = jacobian_kind(&fx, "Pose3.ExpmapDerivative(xi)");
    let log_kind_xi = jacobian_kind(&fx, "Pose3.LogmapDerivative(xi)");
    let log_kind_pose = jacobian_kind(&fx, "Pose3.LogmapDerivative(pose)");
    let inverse_jacobian = |kind: &str, xi: &SVector<f64, 6>| match kind {
        "right_inverse" => Se3::right_jacobian_inverse(xi),
        _ => Se3::left_jacobian_inverse(xi),
    };
    let mut c = Checker::new("Pose3");
    for case in list(&fx["pose3"]["cases"]) {
        let name = label(case);
        let xi = vector::<6>(&case["xi"]);
        let t = Se3::exp(&xi);
        c.check("Expmap", name, &t.to_matrix(), &matrix::<4, 4>(&case["expmap"]), TOL);

        let t_gtsam = se3(&case["expmap"]);
        let log = t_gtsam.log();
        c.check("Logmap", name, &log, &vector::<6>(&case["logmap"]), TOL);

        let j = match exp_kind.as_str() {
            "right" => Se3::right_jacobian(&xi),
            _ => Se3::left_jacobian(&xi),
        };
        c.check("ExpmapDerivative", name, &j, &matrix::<6, 6>(&case["expmap_derivative"]), TOL);
        let j = inverse_jacobian(&log_kind_xi, &xi);
        c.check(
            "LogmapDerivative(xi)",
            name,
            &j,
            &matrix::<6, 6>(&case["logmap_derivative_xi"]),
            TOL,
        );
        // The pose overload is the inverse Jacobian at Log(pose).
        let j = inverse_jacobian(&log_kind_pose, &log);
        c.check(
            "LogmapDerivative(pose)",
            name,
            &j,
            &matrix::<6, 6>(&case["logmap_derivative_pose"]),
            TOL,
        );
        c.check("AdjointMap", name, &t_gtsam.adjoint(), &matrix::<6, 6>(&case["adjoint_map"]), TOL);
    }
    c.finish();
}

/// Pose3 `a.between(b)`, `a.compose(b)`, `a.inverse()` and `a.transformFrom(p)`.
#[test]
fn pose3_compositions_match_gtsam() {
    let fx = fixture();
    let mut c = Checker::new("Pose3");
    for case in list(&fx["pose3"]["pairs"]) {
        let name = label(case);
        let a = se3(&case["a"]);
        let b = se3(&case["b"]);
        c.check(
            "between",
            name,
            &a.between(&b).to_matrix(),
            &matrix::<4, 4>(&case["between"]),
            TOL,
        );
        c.check(
            "compose",
            name,
            &a.compose(&b).to_matrix(),
            &matrix::<4, 4>(&case["compose"]),
            TOL,
        );
        c.check(
            "inverse",
            name,
            &a.inverse().to_matrix(),
            &matrix::<4, 4>(&case["inverse_a"]),
            TOL,
        );
        let p = Point3::from(vector::<3>(&case["p"]));
        c.check(
            "transformFrom",
            name,
            &a.transform_point(&p).coords,
            &vector::<3>(&case["transform_from"]),
            TOL,
        );
    }
    c.finish();
}

/// How far GTSAM 4.3.0's own Pose2 maps are from the exact values at a case, beyond round-off:
/// an error model read off GTSAM's `Pose2.cpp` and confirmed on the wheel (the generator records
/// the branch switches under `pose2.branches`; `series_reference` gives the exact values, which
/// GTSAM misses by up to the amounts in the comments below while slam-core is within 2 ulps).
///
/// `omega` is the rotation part of the tangent vector, `rho` a bound on the norm of the
/// translation parts involved (of `xi` and of the pose).
struct GtsamPose2Slack {
    /// `Expmap`, `Logmap`.
    map: f64,
    /// `ExpmapDerivative` (`J_r`).
    jr: f64,
    /// `LogmapDerivative` (`J_r⁻¹`), both overloads.
    jr_inv: f64,
}

impl GtsamPose2Slack {
    fn new(omega: f64, rho: f64) -> Self {
        let w = omega.abs();
        let eps = f64::EPSILON;
        // Expmap/Logmap: for |ω| < 1e-10 GTSAM returns (ρ, ω) (resp. (t, θ)) unchanged,
        // dropping the ω·ρ⊥/2 term; above, t = (ρ⊥ − R ρ⊥)/ω subtracts two O(|ρ|) vectors whose
        // difference is O(ω|ρ|), so one rounding of each costs ε|ρ|/ω after the division
        // (measured: 1.5e-7 at ω = 1e-9, 1.1e-10 at ω = 1e-6, |ρ| ≈ 3).
        let map = if w < 1e-10 { w * rho } else { 2.0 * eps * rho / w };
        // Jacobians: for |ω| ≤ 1e-5 GTSAM returns the first-order forms
        // [[1, 0, ∓ρ_y/2], [0, 1, ±ρ_x/2], [0, 0, 1]]: the dropped terms are ±ω/2 off the
        // diagonal, O(ω²) on it and ω|ρ|/6 (J_r) or ω|ρ|/12 (J_r⁻¹) in the last column
        // (measured: exactly |ω|/2 at ω = −1e-6). Above 1e-5 the closed forms divide the
        // rounded 1 − cos ω (relative error ε/ω²) by ω (J_r: error ~ε|ρ|/ω², measured 1.7e-7 at
        // ω = 1.5e-5) or take 1/ω − ½cot(ω/2), a cancellation of two O(1/ω) numbers
        // (J_r⁻¹: error ~ε|ρ|/ω³, measured 2.3e-2 at ω = 1.5e-5, 1.4e-4 at ω = 1e-4, 3.1e-8 at
        // ω = 1e-3).
        let (jr, jr_inv) = if w <= 1e-5 {
            (w * (0.5 + rho / 6.0) + w * w, w * (0.5 + rho / 12.0) + w * w)
        } else {
            (2.0 * eps * rho / (w * w), 2.0 * eps * rho / (w * w * w))
        };
        Self { map, jr, jr_inv }
    }
}

/// Tolerance against the exact `series_reference` values: those are correctly rounded, so the
/// budget is slam-core's own round-off, a few ulps of entries of size up to ~5 (measured max
/// 8.9e-16, 2 ulps of a translation of size ~3).
const SERIES_TOL: f64 = 2e-15;

/// Pose2: `Expmap`, `Logmap` (of GTSAM's pose), `ExpmapDerivative`, both overloads of
/// `LogmapDerivative` and `AdjointMap`. At generic angles the tolerance is [`TOL`]; at small
/// |ω|, where GTSAM's own formulas are inaccurate, [`GtsamPose2Slack`] is added, and slam-core
/// is in addition held to [`SERIES_TOL`] against the generator's exact-series reference.
#[test]
fn pose2_maps_match_gtsam() {
    let fx = fixture();
    let exp_kind = jacobian_kind(&fx, "Pose2.ExpmapDerivative(xi)");
    let log_kind_xi = jacobian_kind(&fx, "Pose2.LogmapDerivative(xi)");
    let log_kind_pose = jacobian_kind(&fx, "Pose2.LogmapDerivative(pose)");
    let inverse_jacobian = |kind: &str, xi: &Vector3<f64>| match kind {
        "right_inverse" => Se2::right_jacobian_inverse(xi),
        _ => Se2::left_jacobian_inverse(xi),
    };
    let mut c = Checker::new("Pose2");
    let mut exact = Checker::new("Pose2/ref");
    for case in list(&fx["pose2"]["cases"]) {
        let name = label(case);
        let xi = vector::<3>(&case["xi"]);
        let p_gtsam = se2(&case["expmap"]);
        let rho = xi.fixed_rows::<2>(0).norm().max(p_gtsam.translation().norm());
        let slack = GtsamPose2Slack::new(xi.z, rho);

        let exp = Se2::exp(&xi).to_matrix();
        c.check("Expmap", name, &exp, &matrix::<3, 3>(&case["expmap"]["matrix"]), TOL + slack.map);
        let log = p_gtsam.log();
        c.check("Logmap", name, &log, &vector::<3>(&case["logmap"]), TOL + slack.map);

        let jr = match exp_kind.as_str() {
            "right" => Se2::right_jacobian(&xi),
            _ => Se2::left_jacobian(&xi),
        };
        let gtsam_jr = matrix::<3, 3>(&case["expmap_derivative"]);
        c.check("ExpmapDerivative", name, &jr, &gtsam_jr, TOL + slack.jr);
        let jr_inv_xi = inverse_jacobian(&log_kind_xi, &xi);
        let gtsam_jr_inv_xi = matrix::<3, 3>(&case["logmap_derivative_xi"]);
        c.check("LogmapDerivative(xi)", name, &jr_inv_xi, &gtsam_jr_inv_xi, TOL + slack.jr_inv);
        let jr_inv_pose = inverse_jacobian(&log_kind_pose, &log);
        let gtsam_jr_inv_pose = matrix::<3, 3>(&case["logmap_derivative_pose"]);
        c.check(
            "LogmapDerivative(pose)",
            name,
            &jr_inv_pose,
            &gtsam_jr_inv_pose,
            TOL + slack.jr_inv,
        );
        c.check("AdjointMap", name, &p_gtsam.adjoint(), &matrix::<3, 3>(&case["adjoint_map"]), TOL);

        if let Some(r) = case.get("series_reference") {
            exact.check("Expmap", name, &exp, &matrix::<3, 3>(&r["expmap"]), SERIES_TOL);
            exact.check("Logmap", name, &log, &vector::<3>(&r["logmap"]), SERIES_TOL);
            let want = matrix::<3, 3>(&r["expmap_derivative"]);
            exact.check("ExpmapDerivative", name, &jr, &want, SERIES_TOL);
            let want = matrix::<3, 3>(&r["logmap_derivative_xi"]);
            exact.check("LogmapDerivative(xi)", name, &jr_inv_xi, &want, SERIES_TOL);
            let want = matrix::<3, 3>(&r["logmap_derivative_pose"]);
            exact.check("LogmapDerivative(pose)", name, &jr_inv_pose, &want, SERIES_TOL);
        }
    }
    assert!(!exact.max.is_empty(), "the fixture has no Pose2 series reference");
    exact.finish();
    c.finish();
}

/// NavState: `Expmap` and `Logmap` (the SE₂(3) group maps), `retract` and `localCoordinates`
/// (GTSAM's component-wise chart, which slam-core's trait methods implement).
#[test]
fn navstate_maps_match_gtsam() {
    let fx = fixture();
    let mut c = Checker::new("NavState");
    let check_state = |c: &mut Checker, f: &str, name: &str, ours: &NavState, gtsam: &Value| {
        let g = nav_state(gtsam);
        c.check(&format!("{f} R"), name, ours.rotation.matrix(), g.rotation.matrix(), TOL);
        c.check(&format!("{f} p"), name, &ours.position, &g.position, TOL);
        c.check(&format!("{f} v"), name, &ours.velocity, &g.velocity, TOL);
    };
    for case in list(&fx["navstate"]["cases"]) {
        let name = label(case);
        let xi = vector::<9>(&case["xi"]);
        check_state(&mut c, "Expmap", name, &NavState::exp(&xi), &case["expmap"]);
        let log = nav_state(&case["expmap"]).log();
        c.check("Logmap", name, &log, &vector::<9>(&case["logmap"]), TOL);
    }
    for case in list(&fx["navstate"]["retract"]) {
        let name = label(case);
        let s = nav_state(&case["state"]);
        let out = s.retract(&vector::<9>(&case["delta"]));
        check_state(&mut c, "retract", name, &out, &case["result"]);
    }
    for case in list(&fx["navstate"]["local_coordinates"]) {
        let name = label(case);
        let a = nav_state(&case["a"]);
        let b = nav_state(&case["b"]);
        c.check("localCoordinates", name, &a.local(&b), &vector::<9>(&case["local"]), TOL);
    }
    c.finish();
}
