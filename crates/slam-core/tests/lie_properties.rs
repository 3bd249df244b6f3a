//! Property tests of every Lie group: group axioms, exp/log inverse pairs, the adjoint
//! identity, and every analytic Jacobian against central finite differences, at small,
//! generic and near-π angles (the strategies of `slam-testkit` mix all three).

use nalgebra::{DMatrix, SMatrix, SVector};
use proptest::prelude::*;
use slam_core::Variable;
use slam_core::lie::{LieGroup, NavState, Se2, Se3, So2, So3};
use slam_testkit::strategies as st;
use slam_testkit::{compare_jacobians, numerical_jacobian, numerical_jacobian_manifold};

/// Distance between two elements in the group chart.
fn dist<G: LieGroup<N>, const N: usize>(a: &G, b: &G) -> f64 {
    a.between(b).log().norm()
}

fn dm<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

fn check(name: &str, a: &DMatrix<f64>, n: &DMatrix<f64>, tol: f64) -> Result<(), TestCaseError> {
    compare_jacobians(name, a, n, tol).map_err(|m| TestCaseError::fail(m.to_string()))
}

/// Step for central differences: error ~h² from curvature, ~ε/h from round-off.
const H: f64 = 1e-6;
/// Finite-difference tolerance (mixed absolute/relative).
const FD_TOL: f64 = 2e-7;

macro_rules! group_suite {
    ($modname:ident, $g:ty, $n:literal, $elem:expr, $tangent:expr) => {
        mod $modname {
            use super::*;

            type G = $g;

            proptest! {
                #![proptest_config(slam_testkit::proptest_config(128))]

                #[test]
                fn identity_and_inverse(a in $elem) {
                    let e = <G as LieGroup<$n>>::identity();
                    prop_assert!(dist(&a.compose(&e), &a) < 1e-12);
                    prop_assert!(dist(&e.compose(&a), &a) < 1e-12);
                    prop_assert!(dist(&a.compose(&a.inverse()), &e) < 1e-12);
                    prop_assert!(dist(&a.inverse().compose(&a), &e) < 1e-12);
                }

                #[test]
                fn associativity(a in $elem, b in $elem, c in $elem) {
                    let l = a.compose(&b).compose(&c);
                    let r = a.compose(&b.compose(&c));
                    prop_assert!(dist(&l, &r) < 1e-11, "{l:?} vs {r:?}");
                }

                #[test]
                fn exp_of_log_is_identity(a in $elem) {
                    let back = <G as LieGroup<$n>>::exp(&a.log());
                    prop_assert!(dist(&back, &a) < 1e-12, "{a:?} -> {back:?}");
                }

                #[test]
                fn log_of_exp_is_identity(xi in $tangent) {
                    let back = <G as LieGroup<$n>>::exp(&xi).log();
                    prop_assert!((back - xi).norm() < 1e-10 * (1.0 + xi.norm()), "{xi} -> {back}");
                }

                #[test]
                fn retract_local_round_trip(a in $elem, b in $elem) {
                    let d = a.local(&b);
                    prop_assert!(dist(&a.retract(&d), &b) < 1e-10);
                    let z = SVector::<f64, $n>::zeros();
                    prop_assert!(dist(&a.retract(&z), &a) == 0.0 || dist(&a.retract(&z), &a) < 1e-15);
                    // The Variable chart is the same chart.
                    let mut out = vec![0.0; $n];
                    a.local_slice(&b, &mut out);
                    prop_assert!((SVector::<f64, $n>::from_column_slice(&out) - d).norm() < 1e-15);
                }

                #[test]
                fn adjoint_conjugates(a in $elem, xi in $tangent) {
                    let xi = xi * 0.3;
                    let l = a.compose(&<G as LieGroup<$n>>::exp(&xi)).compose(&a.inverse());
                    let r = <G as LieGroup<$n>>::exp(&(a.adjoint() * xi));
                    prop_assert!(dist(&l, &r) < 1e-10);
                }

                #[test]
                fn right_jacobian_matches_fd(xi in $tangent) {
                    let e = <G as LieGroup<$n>>::exp(&xi);
                    let num = numerical_jacobian(
                        |d: &SVector<f64, $n>| e.between(&<G as LieGroup<$n>>::exp(&(xi + d))).log(),
                        &SVector::zeros(), H);
                    check("J_r", &dm(&<G as LieGroup<$n>>::right_jacobian(&xi)), &dm(&num), FD_TOL)?;
                }

                #[test]
                fn left_jacobian_matches_fd(xi in $tangent) {
                    let e_inv = <G as LieGroup<$n>>::exp(&xi).inverse();
                    let num = numerical_jacobian(
                        |d: &SVector<f64, $n>| <G as LieGroup<$n>>::exp(&(xi + d)).compose(&e_inv).log(),
                        &SVector::zeros(), H);
                    check("J_l", &dm(&<G as LieGroup<$n>>::left_jacobian(&xi)), &dm(&num), FD_TOL)?;
                }

                #[test]
                fn jacobian_inverses_are_inverses(xi in $tangent) {
                    // Stay away from 2π, where J_r⁻¹ is singular; the principal range is ≤ π.
                    let i = SMatrix::<f64, $n, $n>::identity();
                    let jr = <G as LieGroup<$n>>::right_jacobian(&xi);
                    let jri = <G as LieGroup<$n>>::right_jacobian_inverse(&xi);
                    let jl = <G as LieGroup<$n>>::left_jacobian(&xi);
                    let jli = <G as LieGroup<$n>>::left_jacobian_inverse(&xi);
                    let scale = 1.0 + xi.norm() * xi.norm();
                    prop_assert!((jr * jri - i).amax() < 1e-12 * scale, "{}", jr * jri);
                    prop_assert!((jl * jli - i).amax() < 1e-12 * scale, "{}", jl * jli);
                    // J_l = Ad(Exp ξ) J_r.
                    let ad = <G as LieGroup<$n>>::exp(&xi).adjoint();
                    prop_assert!((jl - ad * jr).amax() < 1e-12 * scale);
                }

                #[test]
                fn log_derivative_is_jr_inverse(xi in $tangent) {
                    // d Log(Exp(ξ) Exp(δ)) / dδ at 0 = J_r⁻¹(ξ).
                    let e = <G as LieGroup<$n>>::exp(&xi);
                    let num = numerical_jacobian(
                        |d: &SVector<f64, $n>| e.compose(&<G as LieGroup<$n>>::exp(d)).log(),
                        &SVector::zeros(), H);
                    // Near ‖ω‖ = π the log wraps, so the finite difference is meaningless there.
                    prop_assume!(e.log().fixed_rows::<1>(0).norm() < 3.1 || $n == 3 || $n == 1);
                    let jri = <G as LieGroup<$n>>::right_jacobian_inverse(&xi);
                    check("J_r⁻¹", &dm(&jri), &dm(&num), 1e-6)?;
                }

                #[test]
                fn compose_jacobians_match_fd(a in $elem, b in $elem) {
                    let (_, ja, jb) = a.compose_with_jacobians(&b);
                    let na = numerical_jacobian_manifold(|x: &G| x.compose(&b), &a, H);
                    let nb = numerical_jacobian_manifold(|x: &G| a.compose(x), &b, H);
                    check("∂(ab)/∂a", &dm(&ja), &na, FD_TOL)?;
                    check("∂(ab)/∂b", &dm(&jb), &nb, FD_TOL)?;
                }

                #[test]
                fn inverse_jacobian_matches_fd(a in $elem) {
                    let (_, j) = a.inverse_with_jacobian();
                    let n = numerical_jacobian_manifold(|x: &G| x.inverse(), &a, H);
                    check("∂a⁻¹/∂a", &dm(&j), &n, FD_TOL)?;
                }

                #[test]
                fn between_jacobians_match_fd(a in $elem, b in $elem) {
                    let (_, ja, jb) = a.between_with_jacobians(&b);
                    let na = numerical_jacobian_manifold(|x: &G| x.between(&b), &a, H);
                    let nb = numerical_jacobian_manifold(|x: &G| a.between(x), &b, H);
                    check("∂(a⁻¹b)/∂a", &dm(&ja), &na, FD_TOL)?;
                    check("∂(a⁻¹b)/∂b", &dm(&jb), &nb, FD_TOL)?;
                }

                #[test]
                fn log_between_jacobians_match_fd(a in $elem, xi in $tangent) {
                    // b near a, so that Log(a⁻¹b) is away from the cut locus at π.
                    let b = a.compose(&<G as LieGroup<$n>>::exp(&(xi * 0.9)));
                    let (e, ja, jb) = a.log_between_with_jacobians(&b);
                    prop_assert!((e - a.between(&b).log()).norm() < 1e-15);
                    let f_a = |d: &SVector<f64, $n>| {
                        let mut x = a.clone();
                        x = x.retract_slice(d.as_slice());
                        x.between(&b).log()
                    };
                    let f_b = |d: &SVector<f64, $n>| a.between(&b.retract_slice(d.as_slice())).log();
                    let na = numerical_jacobian(f_a, &SVector::zeros(), H);
                    let nb = numerical_jacobian(f_b, &SVector::zeros(), H);
                    check("∂Log(a⁻¹b)/∂a", &dm(&ja), &dm(&na), 1e-6)?;
                    check("∂Log(a⁻¹b)/∂b", &dm(&jb), &dm(&nb), 1e-6)?;
                }

                #[test]
                fn interpolation_is_geodesic(a in $elem, xi in $tangent) {
                    let b = a.compose(&<G as LieGroup<$n>>::exp(&(xi * 0.9)));
                    prop_assert!(dist(&a.interpolate(&b, 0.0), &a) < 1e-12);
                    prop_assert!(dist(&a.interpolate(&b, 1.0), &b) < 1e-10);
                    let m = a.interpolate(&b, 0.5);
                    let d1 = a.between(&m).log();
                    let d2 = m.between(&b).log();
                    prop_assert!((d1 - d2).norm() < 1e-10 * (1.0 + xi.norm()), "{d1} vs {d2}");
                }
            }
        }
    };
}

group_suite!(
    so2,
    So2,
    1,
    st::so2(),
    st::rotation_angle().prop_map(|a| SVector::<f64, 1>::new(a * 0.999))
);
group_suite!(se2, Se2, 3, st::se2(10.0), st::twist2(5.0).prop_map(|x| x * 0.999));
group_suite!(so3, So3, 3, st::so3(), st::rotation_vector().prop_map(|w| w * 0.999));
group_suite!(se3, Se3, 6, st::se3(10.0), st::twist3(5.0).prop_map(|x| x * 0.999));
group_suite!(
    navstate,
    NavState,
    9,
    st::navstate(10.0, 5.0),
    st::nav_tangent(5.0).prop_map(|x| x * 0.999)
);
