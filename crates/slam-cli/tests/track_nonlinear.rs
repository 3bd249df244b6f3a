//! The GM-CBMeMBer with the extended and the unscented Kalman updates on Vo et al.'s nonlinear
//! example (coordinated turn, range-bearing sensor; slam-sim's seeded generator), scored with
//! OSPA(100, 1) on positions.

use eval::ospa;
use rfs_cbmember::nalgebra::{SVector, Vector2};
use rfs_cbmember::{GaussianUpdate, GmCbmember, GmConfig, NonlinearExample, UnscentedParams};
use slam_core::Timestamp;
use slam_sim::tracking::nonlinear_tracking;

/// (mean OSPA, mean |N̂ − N|) over 100 steps.
fn run(seed: u64, update: GaussianUpdate) -> (f64, f64) {
    let sc = nonlinear_tracking(seed, 100, 0.98, 10.0);
    let config = GmConfig { update, ..GmConfig::default() };
    let mut f = GmCbmember::<5, 2, _>::new(
        NonlinearExample::default().models(),
        config,
        Timestamp::from_nanos(0),
    )
    .unwrap();
    let (mut total, mut card) = (0.0, 0.0);
    for k in 1..=100 {
        let z: Vec<SVector<f64, 2>> =
            sc.measurements[k].iter().map(|m| Vector2::new(m.z[0], m.z[1])).collect();
        f.step(1.0, &z).unwrap();
        let est: Vec<Vector2<f64>> =
            f.estimates().iter().map(|e| Vector2::new(e.state[0], e.state[2])).collect();
        let truth: Vec<Vector2<f64>> =
            sc.truth[k].iter().map(|t| Vector2::new(t.x[0], t.x[2])).collect();
        total += ospa(&est, &truth, 100.0, 1.0).unwrap().distance;
        card += (est.len() as f64 - truth.len() as f64).abs();
    }
    (total / 100.0, card / 100.0)
}

#[test]
fn extended_and_unscented_updates_track_the_nonlinear_example() {
    for seed in [0, 1] {
        let ekf = run(seed, GaussianUpdate::Kalman);
        let ukf = run(seed, GaussianUpdate::Unscented(UnscentedParams::default()));
        eprintln!(
            "seed {seed}: EKF mean OSPA {:.2} m, |N̂ − N| {:.2}; UKF {:.2} m, {:.2}",
            ekf.0, ekf.1, ukf.0, ukf.1
        );
        for (name, (o, c)) in [("EKF", ekf), ("UKF", ukf)] {
            assert!(o < BOUND_OSPA, "seed {seed} {name}: mean OSPA {o}");
            assert!(c < BOUND_CARD, "seed {seed} {name}: cardinality error {c}");
        }
    }
}

/// Measured: EKF 25.13 / 23.40 m and UKF 25.07 / 23.47 m on seeds 0 / 1, cardinality error
/// 0.23-0.30 (a 2° bearing error is 35 m at 1 km, so the localisation floor is far above the
/// linear example's).
const BOUND_OSPA: f64 = 30.0;
const BOUND_CARD: f64 = 0.5;
