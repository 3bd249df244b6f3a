//! The factor-graph interface: keys, values, noise models, robust kernels and factors written
//! against it, with their Jacobians checked by `slam-testkit`.

use nalgebra::{
    DMatrix, DMatrixViewMut, DVector, DVectorViewMut, Point3, Vector2, Vector3, Vector6,
};
use proptest::prelude::*;
use slam_core::graph::{
    Factor, FactorGraph, Key, KeyId, Linearization, NoiseModel, RobustKernel, RobustKernelKind,
    Values, Variable, cost,
};
use slam_core::{FactorError, ImuBias, LieGroup, NavState, NoiseModelError, Se2, Se3, ValuesError};
use slam_testkit::check_factor_jacobians;
use slam_testkit::strategies as st;

/// `Log(Z⁻¹ X_i⁻¹ X_j)` between two SE(3) poses (what pgo-core's between factor computes).
#[derive(Debug)]
struct Between3 {
    keys: [KeyId; 2],
    z: Se3,
    noise: NoiseModel,
}

impl Factor for Between3 {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        6
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        let xi = values.get(Key::<Se3>::from_id(self.keys[0]))?;
        let xj = values.get(Key::<Se3>::from_id(self.keys[1]))?;
        let (e, j_iz, j_j) = xi.compose(&self.z).log_between_with_jacobians(xj);
        residual.copy_from(&e);
        if let Some(j) = jacobians {
            j[0].copy_from(&(j_iz * self.z.inverse().adjoint()));
            j[1].copy_from(&j_j);
        }
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
}

/// A 3-D point observed in the frame of a pose: `X⁻¹ ℓ − z`.
#[derive(Debug)]
struct PointObservation {
    keys: [KeyId; 2],
    z: Vector3<f64>,
    noise: NoiseModel,
    kernel: RobustKernel,
}

impl Factor for PointObservation {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        3
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        let x = values.get(Key::<Se3>::from_id(self.keys[0]))?;
        let l = values.get(Key::<Vector3<f64>>::from_id(self.keys[1]))?;
        let (q, j_x, j_l) = x.inverse_transform_point_with_jacobians(&Point3::from(*l));
        residual.copy_from(&(q.coords - self.z));
        if let Some(j) = jacobians {
            j[0].copy_from(&j_x);
            j[1].copy_from(&j_l);
        }
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> RobustKernel {
        self.kernel
    }
}

fn info6() -> NoiseModel {
    let mut m = DMatrix::<f64>::identity(6, 6) * 4.0;
    m[(0, 3)] = 0.5;
    m[(3, 0)] = 0.5;
    m[(2, 5)] = -0.3;
    m[(5, 2)] = -0.3;
    NoiseModel::from_information(m).expect("positive definite")
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(64))]

    /// Factors written against the interface get their Jacobians verified generically.
    #[test]
    fn factor_jacobians_pass_the_fd_check(a in st::se3(5.0), b in st::se3(5.0), z in st::se3(5.0), l in st::vector3(20.0)) {
        let (xi, xj, lk) = (Key::<Se3>::new(b'x', 0), Key::<Se3>::new(b'x', 1), Key::<Vector3<f64>>::new(b'l', 0));
        let mut values = Values::new();
        values.insert(xi, a).unwrap();
        values.insert(xj, a.compose(&z).compose(&Se3::exp(&(b.log() * 0.05)))).unwrap();
        values.insert(lk, l).unwrap();
        let between = Between3 { keys: [xi.id(), xj.id()], z, noise: info6() };
        check_factor_jacobians(&between, &values, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
        let obs = PointObservation {
            keys: [xi.id(), lk.id()], z: Vector3::new(1.0, 2.0, 3.0),
            noise: NoiseModel::isotropic(3, 0.1).unwrap(), kernel: RobustKernel::huber(1.0).unwrap(),
        };
        check_factor_jacobians(&obs, &values, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
    }

    /// `retract_slice(local_slice)` round-trips for every variable type, through the dynamic
    /// interface as `Values` uses it.
    #[test]
    fn variables_round_trip(a in st::se2(5.0), b in st::se2(5.0), n in st::navstate(5.0, 3.0), m in st::navstate(5.0, 3.0),
                            p in st::vector2(5.0), q in st::vector2(5.0), ba in st::imu_bias(0.5, 0.05), bb in st::imu_bias(0.5, 0.05)) {
        fn round_trip<V: Variable + PartialEq>(x: V, y: V) -> f64 {
            let mut d = vec![0.0; V::DIM];
            x.local_slice(&y, &mut d);
            let z = x.retract_slice(&d);
            let mut e = vec![0.0; V::DIM];
            y.local_slice(&z, &mut e);
            e.iter().map(|v| v.abs()).fold(0.0, f64::max)
        }
        prop_assert!(round_trip(a, b) < 1e-10);
        prop_assert!(round_trip(n, m) < 1e-10);
        prop_assert!(round_trip(p, q) < 1e-14);
        prop_assert!(round_trip(ba, bb) < 1e-15);
    }

    /// `‖W r‖² = rᵀ Ω r` and `WᵀW = Ω`.
    #[test]
    fn whitening_matches_the_information(r in proptest::collection::vec(-10.0..10.0f64, 6)) {
        let noise = info6();
        let r = DVector::from_vec(r);
        let w = noise.sqrt_information();
        prop_assert!((w.transpose() * w - noise.information()).amax() < 1e-14);
        let quad = (r.transpose() * noise.information() * &r)[(0, 0)];
        prop_assert!((noise.squared_norm(r.as_view()) - quad).abs() < 1e-12 * (1.0 + quad));
        prop_assert!((noise.whiten(r.as_view()).norm_squared() - quad).abs() < 1e-12 * (1.0 + quad));
    }

    /// Each kernel's weight is its derivative ρ'(s) (DCS: its scale σ²), ρ is continuous and
    /// ρ(s) ≤ s.
    #[test]
    fn kernel_weights_are_derivatives(s in 0.001..100.0f64, p in 0.1..10.0f64) {
        for k in [RobustKernel::huber(p).unwrap(), RobustKernel::cauchy(p).unwrap(), RobustKernel::geman_mcclure(p).unwrap()] {
            let h = 1e-6 * s.max(1.0);
            let fd = (k.rho(s + h) - k.rho(s - h)) / (2.0 * h);
            prop_assert!((fd - k.weight(s)).abs() < 1e-6, "{k}: {fd} vs {}", k.weight(s));
            prop_assert!(k.rho(s) <= s * (1.0 + 1e-12));
        }
        let dcs = RobustKernel::dcs(p).unwrap();
        let sigma = (2.0 * p / (p + s)).min(1.0);
        prop_assert!((dcs.weight(s) - sigma * sigma).abs() < 1e-15);
        prop_assert!((dcs.rho(s) - sigma * sigma * s).abs() < 1e-12 * s);
        prop_assert_eq!(RobustKernel::none().rho(s), s);
    }
}

#[test]
fn kernels_have_their_documented_values() {
    let huber = RobustKernel::huber(2.0).unwrap();
    assert_eq!(huber.rho(3.0), 3.0);
    assert_eq!(huber.rho(16.0), 2.0 * 2.0 * 4.0 - 4.0);
    assert_eq!(huber.weight(16.0), 0.5);
    let dcs = RobustKernel::dcs(1.0).unwrap();
    assert_eq!(dcs.weight(0.5), 1.0);
    assert_eq!(dcs.weight(3.0), 0.25);
    for text in ["none", "huber:1.345", "cauchy:2", "geman-mcclure:0.5", "dcs:10"] {
        let k: RobustKernel = text.parse().expect(text);
        assert_eq!(k.to_string().parse::<RobustKernel>().unwrap(), k);
    }
    assert_eq!(
        "huber:1".parse::<RobustKernel>().unwrap().kind(),
        RobustKernelKind::Huber { delta: 1.0 }
    );
    for bad in ["huber", "huber:0", "huber:-1", "huber:nan", "tukey:1", "dcs:inf", ""] {
        assert!(bad.parse::<RobustKernel>().is_err(), "{bad}");
    }
}

#[test]
fn noise_models_reject_bad_matrices() {
    let e = NoiseModel::from_information(DMatrix::zeros(2, 3)).unwrap_err();
    assert_eq!(e, NoiseModelError::NotSquare { rows: 2, cols: 3 });
    assert_eq!(
        NoiseModel::from_information(DMatrix::zeros(0, 0)).unwrap_err(),
        NoiseModelError::Empty
    );
    let mut m = DMatrix::<f64>::identity(3, 3);
    m[(1, 2)] = f64::NAN;
    assert!(matches!(
        NoiseModel::from_information(m).unwrap_err(),
        NoiseModelError::NonFinite { row: 1, col: 2, .. }
    ));
    let mut m = DMatrix::<f64>::identity(3, 3);
    m[(0, 2)] = 0.5;
    assert!(matches!(
        NoiseModel::from_information(m).unwrap_err(),
        NoiseModelError::NotSymmetric { row: 0, col: 2, .. }
    ));
    let m = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
    match NoiseModel::from_information(m).unwrap_err() {
        NoiseModelError::NotPositiveDefinite { min_eigenvalue } => {
            assert!((min_eigenvalue + 1.0).abs() < 1e-12)
        }
        other => panic!("{other}"),
    }
    assert!(matches!(
        NoiseModel::from_sigmas(&[1.0, 0.0]).unwrap_err(),
        NoiseModelError::BadSigma { index: 1, .. }
    ));
    assert!(matches!(
        NoiseModel::from_sigmas(&[f64::NAN]).unwrap_err(),
        NoiseModelError::BadSigma { index: 0, .. }
    ));
    // The error messages say what is wrong and name the entries.
    let text = NoiseModel::from_information(DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.5, 1.0]))
        .unwrap_err()
        .to_string();
    assert!(text.contains("(0, 1)"), "{text}");
}

#[test]
fn covariance_and_information_are_inverse() {
    let cov = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.0, 0.3, 1.0, -0.2, 0.0, -0.2, 0.5]);
    let n = NoiseModel::from_covariance(cov.clone()).unwrap();
    assert!((n.information() * &cov - DMatrix::identity(3, 3)).amax() < 1e-14);
    assert!((n.covariance() - cov).amax() < 1e-14);
    let d = NoiseModel::from_sigmas(&[0.5, 2.0]).unwrap();
    assert!(d.is_diagonal());
    assert_eq!(d.information()[(0, 0)], 4.0);
    assert_eq!(d.information()[(1, 1)], 0.25);
}

#[test]
fn values_are_typed_and_checked() {
    let x0 = Key::<Se2>::new(b'x', 0);
    let as_point = Key::<Vector2<f64>>::new(b'x', 0);
    let mut v = Values::new();
    v.insert(x0, Se2::new(1.0, 2.0, 0.3)).unwrap();
    assert_eq!(v.insert(x0, Se2::identity()).unwrap_err(), ValuesError::Duplicate { key: x0.id() });
    assert_eq!(
        v.get(as_point).unwrap_err(),
        ValuesError::WrongType { key: x0.id(), stored: "Se2", requested: "Point2" }
    );
    let missing = Key::<Se2>::new(b'x', 7);
    assert_eq!(v.get(missing).unwrap_err(), ValuesError::Missing { key: missing.id() });
    assert_eq!(
        v.retract(x0.id(), &[1.0]).unwrap_err(),
        ValuesError::DimensionMismatch { key: x0.id(), expected: 3, got: 1 }
    );
    v.retract(x0.id(), &[0.0, 0.0, 0.1]).unwrap();
    assert!((v.get(x0).unwrap().angle_rad() - 0.4).abs() < 1e-15);
    v.insert(Key::<NavState>::new(b'v', 0), NavState::identity()).unwrap();
    v.insert(Key::<ImuBias>::new(b'b', 0), ImuBias::zero()).unwrap();
    assert_eq!(v.total_dim(), 3 + 9 + 6);
    // Keys iterate in order: symbol, then index.
    let keys: Vec<String> = v.keys().map(|k| k.to_string()).collect();
    assert_eq!(keys, ["b0", "v0", "x0"]);
    assert_eq!(
        ValuesError::Missing { key: missing.id() }.to_string(),
        "no variable x7 in the values"
    );
    let other = v.clone();
    assert_eq!(v.local(&other, x0.id()).unwrap(), vec![0.0, 0.0, 0.0]);
    assert!(v.remove(x0.id()));
    assert!(!v.contains(x0.id()));
}

#[test]
fn graph_cost_follows_the_convention() {
    let (xi, xj) = (Key::<Se3>::new(b'x', 0), Key::<Se3>::new(b'x', 1));
    let mut values = Values::new();
    values.insert(xi, Se3::identity()).unwrap();
    values.insert(xj, Se3::exp(&Vector6::new(0.0, 0.0, 0.0, 1.0, 0.0, 0.0))).unwrap();
    let noise = NoiseModel::from_sigmas(&[1.0; 6]).unwrap();
    let mut graph = FactorGraph::new();
    graph.add(Between3 { keys: [xi.id(), xj.id()], z: Se3::identity(), noise: noise.clone() });
    // r = (0, 0, 0, 1, 0, 0): cost = ½ rᵀ r = 0.5.
    assert!((graph.cost(&values).unwrap() - 0.5).abs() < 1e-15);
    // A robust kernel applies to s = rᵀΩr: Huber(0.5) gives ½(2·0.5·1 − 0.25) = 0.375.
    let lk = Key::<Vector3<f64>>::new(b'l', 0);
    values.insert(lk, Vector3::new(2.0, 0.0, 0.0)).unwrap();
    let obs = PointObservation {
        keys: [xi.id(), lk.id()],
        z: Vector3::new(1.0, 0.0, 0.0),
        noise: NoiseModel::unit(3).unwrap(),
        kernel: RobustKernel::huber(0.5).unwrap(),
    };
    assert!((cost(&obs, &values).unwrap() - 0.375).abs() < 1e-15);
    graph.add(obs);
    assert!((graph.cost(&values).unwrap() - 0.875).abs() < 1e-15);
    graph.check(&values).unwrap();
    // Missing variables and mismatched noise dimensions are errors, not panics.
    values.remove(lk.id());
    assert!(matches!(graph.check(&values), Err(FactorError::Values(ValuesError::Missing { .. }))));
    let bad = Between3 {
        keys: [xi.id(), xj.id()],
        z: Se3::identity(),
        noise: NoiseModel::unit(3).unwrap(),
    };
    assert!(matches!(Linearization::of(&bad, &values), Err(FactorError::Shape(_))));
}

#[test]
fn a_wrong_jacobian_is_caught() {
    /// The between factor with its second Jacobian block replaced by the identity.
    #[derive(Debug)]
    struct Broken(Between3);
    impl Factor for Broken {
        fn keys(&self) -> &[KeyId] {
            self.0.keys()
        }
        fn residual_dim(&self) -> usize {
            6
        }
        fn evaluate(
            &self,
            v: &Values,
            r: DVectorViewMut<'_, f64>,
            j: Option<&mut [DMatrixViewMut<'_, f64>]>,
        ) -> Result<(), FactorError> {
            match j {
                Some(j) => {
                    self.0.evaluate(v, r, Some(&mut *j))?;
                    j[1].fill_with_identity();
                    Ok(())
                }
                None => self.0.evaluate(v, r, None),
            }
        }
        fn noise_model(&self) -> &NoiseModel {
            self.0.noise_model()
        }
    }
    let (xi, xj) = (Key::<Se3>::new(b'x', 0), Key::<Se3>::new(b'x', 1));
    let mut values = Values::new();
    values.insert(xi, Se3::identity()).unwrap();
    values.insert(xj, Se3::exp(&Vector6::new(0.5, -0.3, 0.8, 1.0, 2.0, 0.0))).unwrap();
    let f = Broken(Between3 { keys: [xi.id(), xj.id()], z: Se3::identity(), noise: info6() });
    let err = check_factor_jacobians(&f, &values, 1e-6, 1e-6).unwrap_err();
    assert!(err.contains("∂r/∂x1"), "{err}");
}

#[test]
fn assign_copies_in_place_or_clones_when_shapes_differ() {
    let a = Key::<Se2>::new(b'x', 0);
    let b = Key::<Vector3<f64>>::new(b'l', 1);
    let mut src = Values::new();
    src.insert(a, Se2::new(1.0, 2.0, 0.3)).unwrap();
    src.insert(b, Vector3::new(4.0, 5.0, 6.0)).unwrap();
    // Same keys and types: copied in place.
    let mut dst = src.clone();
    dst.retract(a.id(), &[0.5, 0.5, 0.5]).unwrap();
    dst.update(b, Vector3::zeros()).unwrap();
    dst.assign(&src);
    assert_eq!(dst.get(a).unwrap(), src.get(a).unwrap());
    assert_eq!(dst.get(b).unwrap(), src.get(b).unwrap());
    // Same keys, another type under one of them: that entry is replaced.
    let mut other_type = Values::new();
    other_type.insert(Key::<Se3>::new(b'x', 0), Se3::identity()).unwrap();
    other_type.insert(b, Vector3::zeros()).unwrap();
    other_type.assign(&src);
    assert_eq!(other_type.get(a).unwrap(), src.get(a).unwrap());
    // Other keys: becomes a clone.
    let mut fewer = Values::new();
    fewer.insert(Key::<Se2>::new(b'x', 7), Se2::identity()).unwrap();
    fewer.assign(&src);
    assert_eq!(fewer.len(), 2);
    assert!(!fewer.contains(Key::<Se2>::new(b'x', 7).id()));
    assert_eq!(fewer.get(b).unwrap(), src.get(b).unwrap());
}

#[test]
fn a_value_is_written_in_place_through_get_dyn_mut() {
    let mut values = Values::new();
    let key = Key::<Se2>::new(b'x', 3);
    values.insert(key, Se2::new(1.0, 2.0, 0.5)).unwrap();
    let src = Se2::new(-1.0, 0.0, 0.25);
    let dst = values.get_dyn_mut(key.id()).unwrap();
    assert!(dst.assign_from(&src));
    dst.retract_in_place(&[0.5, 0.0, 0.0]);
    let mut want: Box<dyn slam_core::graph::DynVariable> = Box::new(src);
    want.retract_in_place(&[0.5, 0.0, 0.0]);
    let want = *want.as_any().downcast_ref::<Se2>().unwrap();
    assert_eq!(*values.get(key).unwrap(), want);
    // another type is refused, and the value stays
    assert!(!values.get_dyn_mut(key.id()).unwrap().assign_from(&Se3::identity()));
    assert_eq!(*values.get(key).unwrap(), want);
    assert!(values.get_dyn_mut(Key::<Se2>::new(b'x', 4).id()).is_none());
}
