//! The particle CBMeMBer: seeded determinism, its invariants, convergence on one target, and
//! agreement with the Gaussian-mixture filter on the linear scenario.

mod common;

use rfs_cbmember::nalgebra::{Vector2, Vector4};
use rfs_cbmember::{GmCbmember, GmConfig, LinearExample, LinearMotion, SmcCbmember, SmcConfig};
use slam_core::Timestamp;

fn small() -> SmcConfig {
    SmcConfig { max_particles: 400, min_particles: 100, seed: 11, ..SmcConfig::default() }
}

#[test]
fn one_target_without_clutter_converges_to_cardinality_one() {
    let mut models = LinearExample { p_d: 1.0, ..LinearExample::default() }.models();
    models.clutter.rate = 0.0;
    let mut f = SmcCbmember::<4, 2, _>::new(models, small(), Timestamp::from_nanos(0)).unwrap();
    let fm = LinearMotion::constant_velocity_2d(1.0, 5.0).f;
    let mut x = Vector4::new(400.0, -10.0, -600.0, 5.0);
    let mut rng = slam_testkit::rng(5);
    for k in 1..=25 {
        x = fm * x;
        let n = Vector2::new(
            10.0 * rfs_cbmember::gaussian::standard_normal(&mut rng),
            10.0 * rfs_cbmember::gaussian::standard_normal(&mut rng),
        );
        f.step(1.0, &[Vector2::new(x[0], x[2]) + n]).unwrap();
        assert!(f.existences().iter().all(|r| (0.0..=1.0).contains(r)));
        if k >= 5 {
            let est = f.estimates();
            assert_eq!(est.len(), 1, "step {k}");
            assert!(
                (f.expected_cardinality() - 1.0).abs() < 0.05,
                "step {k}: {}",
                f.expected_cardinality()
            );
            let d = ((est[0].state[0] - x[0]).powi(2) + (est[0].state[2] - x[2]).powi(2)).sqrt();
            assert!(d < 30.0, "step {k}: {d} m off");
        }
    }
}

#[test]
fn same_seed_same_output_and_close_to_the_gaussian_mixture_filter() {
    let sc = common::linear_scenario(21, 30, 0.98, 10.0);
    let ex = LinearExample::default();
    let mut a =
        SmcCbmember::<4, 2, _>::new(ex.models(), small(), Timestamp::from_nanos(0)).unwrap();
    let mut b =
        SmcCbmember::<4, 2, _>::new(ex.models(), small(), Timestamp::from_nanos(0)).unwrap();
    let mut c = SmcCbmember::<4, 2, _>::new(
        ex.models(),
        SmcConfig { seed: 12, ..small() },
        Timestamp::from_nanos(0),
    )
    .unwrap();
    let mut gm =
        GmCbmember::<4, 2, _>::new(ex.models(), GmConfig::default(), Timestamp::from_nanos(0))
            .unwrap();
    let mut differs = false;
    let mut card_diff = 0.0;
    for k in 1..=30 {
        a.step(1.0, &sc.measurements[k]).unwrap();
        b.step(1.0, &sc.measurements[k]).unwrap();
        c.step(1.0, &sc.measurements[k]).unwrap();
        gm.step(1.0, &sc.measurements[k]).unwrap();
        assert_eq!(a.tracks(), b.tracks());
        differs |= a.tracks() != c.tracks();
        let rho = a.cardinality_distribution();
        assert!((rho.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        card_diff += (a.expected_cardinality() - gm.expected_cardinality()).abs();
    }
    assert!(differs, "another seed gives other particles");
    assert!(card_diff / 30.0 < 0.3, "mean |Σr_SMC − Σr_GM| = {}", card_diff / 30.0);
}
