//! Every pgo-core factor's analytic Jacobians against central finite differences, at random
//! states drawn from slam-testkit's bounded strategies (tiny, generic and near-π rotations).

use nalgebra::{DMatrix, Vector2, Vector3};
use pgo_core::{
    BetweenFactor, BodyVelocityFactor, PlanarTieFactor, PointObservationFactor, PriorFactor,
    QuaternionErrorBetweenFactor, RangeBearingFactor,
};
use proptest::prelude::*;
use slam_core::graph::{Key, NoiseModel, Values};
use slam_core::{LieGroup, NavState, Se2, Se3, So3};
use slam_testkit::check_factor_jacobians;
use slam_testkit::strategies as st;

fn info(n: usize) -> NoiseModel {
    let mut m = DMatrix::<f64>::identity(n, n) * 3.0;
    for i in 0..n - 1 {
        m[(i, i + 1)] = 0.4;
        m[(i + 1, i)] = 0.4;
    }
    NoiseModel::from_information(m).expect("positive definite")
}

proptest! {
    #![proptest_config(slam_testkit::proptest_config(96))]

    #[test]
    fn between_se3(a in st::se3(5.0), z in st::se3(3.0), xi in st::twist3(1.0)) {
        let (ki, kj) = (Key::<Se3>::new(b'x', 0), Key::<Se3>::new(b'x', 1));
        let mut v = Values::new();
        v.insert(ki, a).unwrap();
        // X_j near X_i Z so the residual stays inside the principal range.
        v.insert(kj, a.compose(&z).compose(&Se3::exp(&(xi * 0.2)))).unwrap();
        let f = BetweenFactor::new(ki, kj, z, info(6)).unwrap();
        check_factor_jacobians(&f, &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
        // Robust kernels do not enter a factor's own Jacobians: the optimiser weights them
        // (its unit test `the_gradient_is_the_derivative_of_the_robust_cost`).
    }

    #[test]
    fn quaternion_error_between_se3(a in st::se3(5.0), z in st::se3(3.0), xi in st::twist3(1.0)) {
        let (ki, kj) = (Key::<Se3>::new(b'x', 0), Key::<Se3>::new(b'x', 1));
        let mut v = Values::new();
        v.insert(ki, a).unwrap();
        // Relative rotations up to about 1 rad: away from q_w = 0, where g2o's sign
        // normalisation makes the residual jump.
        v.insert(kj, a.compose(&z).compose(&Se3::exp(&(xi * 0.3)))).unwrap();
        let f = QuaternionErrorBetweenFactor::new(ki, kj, z, info(6)).unwrap();
        check_factor_jacobians(&f, &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn between_se2(a in st::se2(5.0), z in st::se2(3.0), xi in st::twist2(1.0)) {
        let (ki, kj) = (Key::<Se2>::new(b'x', 0), Key::<Se2>::new(b'x', 1));
        let mut v = Values::new();
        v.insert(ki, a).unwrap();
        v.insert(kj, a.compose(&z).compose(&Se2::exp(&(xi * 0.2)))).unwrap();
        let f = BetweenFactor::new(ki, kj, z, info(3)).unwrap();
        check_factor_jacobians(&f, &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn priors(a in st::se3(5.0), b in st::se2(5.0), xi in st::twist3(1.0), zeta in st::twist2(1.0), p in st::vector2(5.0), q in st::vector3(5.0)) {
        let mut v = Values::new();
        let (k3, k2, kp) = (Key::<Se3>::new(b'x', 0), Key::<Se2>::new(b'y', 0), Key::<Vector2<f64>>::new(b'l', 0));
        let kq = Key::<Vector3<f64>>::new(b'm', 0);
        v.insert(kq, q).unwrap();
        check_factor_jacobians(&PriorFactor::new(kq, Vector3::new(1.0, 2.0, -1.0), info(3)).unwrap(), &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
        v.insert(k3, a.compose(&Se3::exp(&(xi * 0.3)))).unwrap();
        v.insert(k2, b.compose(&Se2::exp(&(zeta * 0.3)))).unwrap();
        v.insert(kp, p).unwrap();
        check_factor_jacobians(&PriorFactor::new(k3, a, info(6)).unwrap(), &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
        check_factor_jacobians(&PriorFactor::new(k2, b, info(3)).unwrap(), &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
        check_factor_jacobians(&PriorFactor::new(kp, Vector2::new(1.0, 2.0), info(2)).unwrap(), &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn navstate_prior(a in st::navstate(5.0, 3.0), delta in st::nav_tangent(1.0)) {
        let k = Key::<NavState>::new(b'n', 0);
        let mut v = Values::new();
        v.insert(k, a.retract(&(delta * 0.5))).unwrap();
        check_factor_jacobians(&PriorFactor::new(k, a, info(9)).unwrap(), &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn body_velocity(state in st::navstate(5.0, 3.0), z in st::vector3(3.0)) {
        let k = Key::<NavState>::new(b'n', 0);
        let mut v = Values::new();
        v.insert(k, state).unwrap();
        let f = BodyVelocityFactor::new(k, z, info(3)).unwrap();
        check_factor_jacobians(&f, &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
    }

    #[test]
    fn planar_tie(x in st::se2(5.0), offset in st::se3(0.5), velocity in st::vector3(3.0), lift in st::twist3(0.3)) {
        // states near the planar pose (through the offset) and far from it (up to 2.6 rad,
        // short of the log's cut at π)
        let (kx, ks) = (Key::<Se2>::new(b'x', 0), Key::<NavState>::new(b'n', 0));
        let t = x.translation();
        let planar = Se3::new(So3::exp(&Vector3::new(0.0, 0.0, x.angle_rad())), Vector3::new(t.x, t.y, 0.0));
        let angle = lift.fixed_rows::<3>(0).norm();
        for max_angle in [0.3, 2.6] {
            let pose = planar.compose(&offset).compose(&Se3::exp(&(lift * (max_angle / angle.max(max_angle)))));
            let mut v = Values::new();
            v.insert(kx, x).unwrap();
            v.insert(ks, NavState::new(*pose.rotation(), *pose.translation(), velocity)).unwrap();
            let f = PlanarTieFactor::new(kx, ks, offset, info(6)).unwrap();
            check_factor_jacobians(&f, &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
        }
    }

    #[test]
    fn landmarks(x2 in st::se2(5.0), x3 in st::se3(5.0), l2 in st::vector2(20.0), l3 in st::vector3(20.0)) {
        let mut v = Values::new();
        let (kx2, kl2) = (Key::<Se2>::new(b'x', 0), Key::<Vector2<f64>>::new(b'l', 0));
        let (kx3, kl3) = (Key::<Se3>::new(b'y', 0), Key::<Vector3<f64>>::new(b'm', 0));
        v.insert(kx2, x2).unwrap();
        v.insert(kl2, l2).unwrap();
        v.insert(kx3, x3).unwrap();
        v.insert(kl3, l3).unwrap();
        let f = PointObservationFactor::new(kx2, kl2, Vector2::new(1.0, -1.0), info(2)).unwrap();
        check_factor_jacobians(&f, &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
        let f = PointObservationFactor::new(kx3, kl3, Vector3::new(1.0, -1.0, 0.5), info(3)).unwrap();
        check_factor_jacobians(&f, &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
        let q = x2.inverse_transform_point(&nalgebra::Point2::from(l2)).coords;
        prop_assume!(q.norm() > 0.1);
        let f = RangeBearingFactor::new(kx2, kl2, q.norm() + 0.2, q.y.atan2(q.x) - 0.05, info(2)).unwrap();
        check_factor_jacobians(&f, &v, 1e-6, 1e-6).map_err(TestCaseError::fail)?;
    }
}

#[test]
fn wrong_noise_dimensions_are_errors() {
    let (ki, kj) = (Key::<Se3>::new(b'x', 0), Key::<Se3>::new(b'x', 1));
    assert!(BetweenFactor::new(ki, kj, Se3::identity(), NoiseModel::unit(3).unwrap()).is_err());
    assert!(PriorFactor::new(ki, Se3::identity(), NoiseModel::unit(5).unwrap()).is_err());
    let (kx, kl) = (Key::<Se2>::new(b'x', 0), Key::<Vector2<f64>>::new(b'l', 0));
    assert!(
        PointObservationFactor::new(kx, kl, Vector2::zeros(), NoiseModel::unit(3).unwrap())
            .is_err()
    );
    assert!(RangeBearingFactor::new(kx, kl, 1.0, 0.0, NoiseModel::unit(1).unwrap()).is_err());
}

#[test]
fn range_bearing_at_the_pose_origin_is_an_error_not_nan() {
    let (kx, kl) = (Key::<Se2>::new(b'x', 0), Key::<Vector2<f64>>::new(b'l', 0));
    let mut v = Values::new();
    v.insert(kx, Se2::new(1.0, 2.0, 0.3)).unwrap();
    v.insert(kl, Vector2::new(1.0, 2.0)).unwrap();
    let f = RangeBearingFactor::new(kx, kl, 1.0, 0.0, NoiseModel::unit(2).unwrap()).unwrap();
    assert!(slam_core::graph::residual(&f, &v).is_err());
}
