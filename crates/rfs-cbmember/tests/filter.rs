//! The GM-CBMeMBer against hand-computed formulas, its invariants as properties, and the known
//! behaviour of the filter (convergence, the low-p_D cardinality bias, stable labels).

mod common;

use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use rfs_cbmember::nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use rfs_cbmember::{
    BirthBernoulli, CbmemberError, Constant, Extraction, FixedBirth, Gaussian, GmCbmember,
    GmConfig, LinearExample, LinearMeasurement, LinearMotion, Models, UniformClutter,
    cardinality_distribution,
};
use slam_core::{MultiTargetFilter, Timestamp};

fn gaussian_pdf(z: &Vector2<f64>, m: &Vector2<f64>, s: &Matrix2<f64>) -> f64 {
    let d = z - m;
    let e = (d.transpose() * s.try_inverse().unwrap() * d)[0];
    (-0.5 * e).exp() / (std::f64::consts::TAU * s.determinant().sqrt())
}

/// One prior Bernoulli (through a birth), one measurement: the legacy and updated existences
/// and the updated mean equal eq. (13)-(22) computed by hand.
#[test]
fn one_step_matches_the_cbmember_formulas() {
    let (r0, p_d, p_s, kappa_rate) = (0.4, 0.9, 0.95, 5.0);
    let m0 = Vector4::new(10.0, 1.0, -20.0, 2.0);
    let p0 = Matrix4::from_diagonal(&Vector4::new(25.0, 4.0, 36.0, 9.0));
    let motion = LinearMotion::constant_velocity_2d(1.0, 2.0);
    let meas = LinearMeasurement::position_2d(3.0);
    let clutter = UniformClutter { rate: kappa_rate, lower: [-100.0; 2], upper: [100.0; 2] };
    let models = Models {
        motion: motion.clone(),
        measurement: meas.clone(),
        birth: FixedBirth {
            bernoullis: vec![BirthBernoulli {
                existence: r0,
                mixture: vec![Gaussian::new(m0, p0)],
            }],
        },
        survival: Constant(p_s),
        detection: Constant(p_d),
        clutter,
    };
    let mut f =
        GmCbmember::<4, 2, _>::new(models, GmConfig::default(), Timestamp::from_nanos(0)).unwrap();
    // First step: the birth appears (predict), then is updated with z.
    let z = Vector2::new(12.0, -19.0);
    f.step(1.0, &[z]).unwrap();
    let h = meas.h;
    let s = h * p0 * h.transpose() + meas.r;
    let q = gaussian_pdf(&z, &(h * m0), &s);
    let kappa = kappa_rate / 200.0 / 200.0;
    let r_legacy = r0 * (1.0 - p_d) / (1.0 - r0 * p_d);
    let num = r0 * (1.0 - r0) / (1.0 - r0 * p_d).powi(2) * p_d * q;
    let den = kappa + r0 / (1.0 - r0 * p_d) * p_d * q;
    let r_updated = num / den;
    let k = p0 * h.transpose() * s.try_inverse().unwrap();
    let m_updated = m0 + k * (z - h * m0);
    let tracks = f.tracks();
    assert_eq!(tracks.len(), 2);
    let upd =
        tracks.iter().find(|t| (t.existence - r_updated).abs() < 1e-12).expect("updated track");
    let leg = tracks.iter().find(|t| (t.existence - r_legacy).abs() < 1e-12).expect("legacy track");
    assert!((upd.mixture[0].mean - m_updated).norm() < 1e-9);
    assert_eq!(leg.mixture[0].mean, m0);
    // Labels: the larger existence keeps the birth's label, the other gets a fresh one.
    assert_ne!(upd.label, leg.label);
    // Second step: survival multiplies the existence, the density moves by F.
    let before: Vec<(f64, Vector4<f64>)> =
        f.tracks().iter().map(|t| (t.existence, t.mixture[0].mean)).collect();
    f.predict_dt(1.0).unwrap();
    for (r, m) in before {
        assert!(f.tracks().iter().any(|t| (t.existence - r * p_s).abs() < 1e-12
            && (t.mixture[0].mean - motion.f * m).norm() < 1e-9));
    }
}

/// A target alone with p_D = 1 and no clutter: the cardinality goes to 1 and the estimate
/// follows the target.
#[test]
fn one_target_without_clutter_converges_to_cardinality_one() {
    let example = LinearExample { p_d: 1.0, clutter_rate: 0.0, ..LinearExample::default() };
    let mut models = example.models();
    models.clutter.rate = 0.0;
    let mut f =
        GmCbmember::<4, 2, _>::new(models, GmConfig::default(), Timestamp::from_nanos(0)).unwrap();
    let mut x = Vector4::new(400.0, -10.0, -600.0, 5.0);
    let fm = LinearMotion::constant_velocity_2d(1.0, 5.0).f;
    let mut rng = slam_testkit::rng(3);
    for k in 1..=40 {
        x = fm * x;
        let n = Vector2::new(
            10.0 * rfs_cbmember::gaussian::standard_normal(&mut rng),
            10.0 * rfs_cbmember::gaussian::standard_normal(&mut rng),
        );
        f.step(1.0, &[Vector2::new(x[0], x[2]) + n]).unwrap();
        if k >= 5 {
            let est = f.estimates();
            assert_eq!(est.len(), 1, "step {k}");
            assert!(
                (f.expected_cardinality() - 1.0).abs() < 0.05,
                "step {k}: Σr = {}",
                f.expected_cardinality()
            );
            assert!(((est[0].state - x).fixed_rows::<1>(0)).norm() < 40.0);
        }
    }
    assert!(f.expected_cardinality() > 0.99 && f.expected_cardinality() < 1.02);
}

/// Mean over runs and steps of (Σ r − true cardinality) on the linear scenario.
const CLUTTER: f64 = 1.0;
fn cardinality_bias(p_d: f64, runs: u64) -> f64 {
    let mut map_total = 0.0;
    let mut total = 0.0;
    let mut count = 0.0;
    for seed in 0..runs {
        let sc = common::linear_scenario(100 + seed, 100, p_d, CLUTTER);
        let example = LinearExample { p_d, clutter_rate: CLUTTER, ..LinearExample::default() };
        let mut f = GmCbmember::<4, 2, _>::new(
            example.models(),
            GmConfig::default(),
            Timestamp::from_nanos(0),
        )
        .unwrap();
        for k in 1..=100 {
            f.step(1.0, &sc.measurements[k]).unwrap();
            // Skip the transients right after births (the filter needs a few scans).
            if k > 5 && ![20, 40, 60, 80].iter().any(|b| k > *b && k <= b + 5) {
                total += f.expected_cardinality() - sc.truth[k].len() as f64;
                map_total += rfs_cbmember::map_cardinality(&f.existences()) as f64
                    - sc.truth[k].len() as f64;
                count += 1.0;
            }
        }
    }
    eprintln!("p_D {p_d}: mean Σr − N {:.3}, mean N̂ − N {:.3}", total / count, map_total / count);
    total / count
}

/// The CBMeMBer's known weakness (Vo et al. 2009; theory.md §C.10): the cardinality balancing
/// is exact only as p_D → 1. With sparse clutter (λ = 1, so clutter births do not mask it),
/// the mean cardinality is nearly unbiased at p_D = 0.98 and clearly biased low at p_D = 0.6.
#[test]
fn low_detection_probability_biases_the_cardinality() {
    let high = cardinality_bias(0.98, 3);
    let low = cardinality_bias(0.6, 3);
    eprintln!("mean Σr − N: p_D 0.98: {high:.3}, p_D 0.6: {low:.3}");
    // Measured: -0.035 at p_D 0.98 and -0.295 at p_D 0.6 (the MAP cardinality -0.09 and -0.44):
    // the filter loses existence on missed detections faster than the truth does.
    assert!(high.abs() < 0.1, "p_D 0.98 bias {high}");
    assert!(low < -0.2 && low.abs() > 4.0 * high.abs(), "p_D 0.6 bias {low} vs {high}");
}

/// Labels follow objects: on two well-separated targets, each estimate keeps its label once
/// the filter has locked on.
#[test]
fn labels_follow_the_objects() {
    let sc = common::linear_scenario(7, 32, 0.98, 10.0);
    let mut f = GmCbmember::<4, 2, _>::new(
        LinearExample::default().models(),
        GmConfig::default(),
        Timestamp::from_nanos(0),
    )
    .unwrap();
    // Targets 1-3 (truth index 0-2) are far apart until step 32 (they cross at step 40).
    let mut label_of = [None, None, None];
    let mut switches = 0;
    for k in 1..=32 {
        f.step(1.0, &sc.measurements[k]).unwrap();
        if k < 5 {
            continue;
        }
        for (slot, ti) in [(0, 0), (1, 1), (2, 2)] {
            let t = sc.truth[k][ti];
            let near = f.estimates().into_iter().find(|e| {
                ((e.state[0] - t[0]).powi(2) + (e.state[2] - t[2]).powi(2)).sqrt() < 50.0
            });
            if let Some(e) = near {
                if label_of[slot].is_some_and(|l| l != e.label) {
                    switches += 1;
                }
                label_of[slot] = Some(e.label);
            }
        }
    }
    assert!(label_of.iter().all(Option::is_some));
    assert!(label_of[0] != label_of[1] && label_of[1] != label_of[2] && label_of[0] != label_of[2]);
    // Measured: one switch (step 18, target 1) in 3 × 28 target-steps.
    assert!(switches <= 1, "{switches} label switches");
}

#[test]
fn bad_input_is_an_error() {
    let mut f = GmCbmember::<4, 2, _>::new(
        LinearExample::default().models(),
        GmConfig::default(),
        Timestamp::from_nanos(0),
    )
    .unwrap();
    f.predict_dt(1.0).unwrap();
    let e = f.update_with(&[Vector2::new(1.0, f64::NAN)]).unwrap_err();
    assert!(matches!(e, CbmemberError::NonFiniteMeasurement { index: 0, .. }));
    assert!(matches!(
        MultiTargetFilter::predict(&mut f, Timestamp::from_nanos(0)),
        Err(CbmemberError::TimeNotIncreasing { .. })
    ));
    let bad = GmConfig { existence_max: 1.0, ..GmConfig::default() };
    assert!(
        GmCbmember::<4, 2, _>::new(
            LinearExample::default().models(),
            bad,
            Timestamp::from_nanos(0)
        )
        .is_err()
    );
    let bad = GmConfig { extraction: Extraction::ExistenceAbove(1.5), ..GmConfig::default() };
    assert!(
        GmCbmember::<4, 2, _>::new(
            LinearExample::default().models(),
            bad,
            Timestamp::from_nanos(0)
        )
        .is_err()
    );
    let mut models = LinearExample::default().models();
    models.detection = Constant(1.5);
    let mut f =
        GmCbmember::<4, 2, _>::new(models, GmConfig::default(), Timestamp::from_nanos(0)).unwrap();
    f.predict_dt(1.0).unwrap();
    assert!(matches!(
        f.update_with(&[Vector2::new(0.0, 0.0)]),
        Err(CbmemberError::InvalidProbability { .. })
    ));
}

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(0x00cb_3e3b),
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/filter.txt",
        ))),
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config(24))]

    /// Whatever the data: every existence in [0, 1] (in fact in the clip range), expected
    /// cardinality = Σ r = the mean of ρ, ρ sums to 1, at most `max_tracks` Bernoullis, every
    /// mixture normalised, and the same input gives the same output.
    #[test]
    fn invariants_hold_on_random_scenarios(seed in 0u64..10_000, p_d in 0.3..1.0f64, clutter in 0.0..40.0f64, steps in 5usize..25) {
        let sc = common::linear_scenario(seed, steps, p_d, clutter);
        let example = LinearExample { p_d, clutter_rate: clutter.max(1e-3), ..LinearExample::default() };
        let cfg = GmConfig { max_tracks: 30, ..GmConfig::default() };
        let mut f = GmCbmember::<4, 2, _>::new(example.models(), cfg, Timestamp::from_nanos(0)).unwrap();
        let mut g = f.clone();
        for k in 1..=steps {
            f.step(1.0, &sc.measurements[k]).unwrap();
            g.step(1.0, &sc.measurements[k]).unwrap();
            let r = f.existences();
            prop_assert!(r.iter().all(|r| (1e-3..=0.999).contains(r)));
            prop_assert!(r.len() <= 30);
            let rho = cardinality_distribution(&r);
            let mean: f64 = rho.iter().enumerate().map(|(n, p)| n as f64 * p).sum();
            prop_assert!((rho.iter().sum::<f64>() - 1.0).abs() < 1e-9);
            prop_assert!((mean - f.expected_cardinality()).abs() < 1e-9);
            prop_assert!((r.iter().sum::<f64>() - MultiTargetFilter::expected_cardinality(&f)).abs() < 1e-12);
            for t in f.tracks() {
                prop_assert!((t.mixture.iter().map(|c| c.weight).sum::<f64>() - 1.0).abs() < 1e-9);
            }
            prop_assert_eq!(f.tracks(), g.tracks());
            prop_assert!(f.estimates().len() < rho.len());
        }
    }
}

/// A state-dependent p_D (a field of view): a track outside it keeps its existence while
/// unseen (r_L = r when p_D = 0), one inside loses it on a missed detection.
#[test]
fn tracks_outside_the_field_of_view_keep_their_existence() {
    let base = LinearExample::default().models();
    let fov = rfs_cbmember::FieldOfView {
        p_d: 0.98,
        origin: [0.0, 0.0],
        heading_rad: 0.0,
        half_angle_rad: std::f64::consts::FRAC_PI_4,
        max_range_m: 500.0,
    };
    let cov = Matrix4::from_diagonal(&Vector4::new(25.0, 4.0, 25.0, 4.0));
    let birth =
        |m: Vector4<f64>| BirthBernoulli { existence: 0.5, mixture: vec![Gaussian::new(m, cov)] };
    let inside = Vector4::new(200.0, 0.0, 0.0, 0.0);
    let outside = Vector4::new(-200.0, 0.0, 0.0, 0.0);
    let models = Models {
        motion: base.motion,
        measurement: base.measurement,
        birth: FixedBirth { bernoullis: vec![birth(inside), birth(outside)] },
        survival: Constant(1.0),
        detection: fov,
        clutter: base.clutter,
    };
    let mut f =
        GmCbmember::<4, 2, _>::new(models, GmConfig::default(), Timestamp::from_nanos(0)).unwrap();
    f.step(1.0, &[]).unwrap();
    let r_of = |x: f64| {
        f.tracks()
            .iter()
            .filter(|t| (t.mixture[0].mean[0] - x).abs() < 50.0)
            .map(|t| t.existence)
            .fold(0.0, f64::max)
    };
    assert!((r_of(-200.0) - 0.5).abs() < 1e-12, "unseen: {}", r_of(-200.0));
    let expected = 0.5 * (1.0 - 0.98) / (1.0 - 0.5 * 0.98);
    assert!((r_of(200.0) - expected).abs() < 1e-12, "missed: {}", r_of(200.0));
}

/// Measurement-driven birth: a measurement far from every track gives a birth Bernoulli at
/// the next step, placed by the inverse measurement, with `r_B = min(r_max, λ_B (1 − r_U)/Σ)`.
#[test]
fn measurement_driven_birth_follows_unexplained_measurements() {
    let base = LinearExample::default().models();
    let inverse = |z: &Vector2<f64>| {
        Gaussian::new(
            Vector4::new(z[0], 0.0, z[1], 0.0),
            Matrix4::from_diagonal(&Vector4::new(100.0, 400.0, 100.0, 400.0)),
        )
    };
    let models = Models {
        motion: base.motion,
        measurement: base.measurement,
        birth: rfs_cbmember::MeasurementDrivenBirth { rate: 0.5, max_existence: 0.3, inverse },
        survival: base.survival,
        detection: base.detection,
        clutter: base.clutter,
    };
    let mut f =
        GmCbmember::<4, 2, _>::new(models, GmConfig::default(), Timestamp::from_nanos(0)).unwrap();
    // Step 1: no track yet, so the measurement is unexplained (r_U = 0).
    f.step(1.0, &[Vector2::new(100.0, 100.0)]).unwrap();
    assert_eq!(f.associations().len(), 1);
    assert_eq!(f.associations()[0].r_updated, 0.0);
    // Step 2: a birth at (100, 100) with r = min(0.3, 0.5 · 1/1) appears and is updated.
    f.predict_dt(1.0).unwrap();
    let born: Vec<_> =
        f.tracks().iter().filter(|t| (t.mixture[0].mean[0] - 100.0).abs() < 1e-9).collect();
    assert_eq!(born.len(), 1);
    assert!((born[0].existence - 0.3).abs() < 1e-12);
    f.update_with(&[Vector2::new(102.0, 99.0)]).unwrap();
    assert!(f.associations()[0].r_updated > 0.3);
}

/// Runs one target (no clutter measurements) for 20 detected steps, then one missed step;
/// returns the estimates after the miss and the largest existence after the last detection.
fn one_missed_detection(config: GmConfig) -> (usize, f64) {
    let mut f = GmCbmember::<4, 2, _>::new(
        LinearExample::default().models(),
        config,
        Timestamp::from_nanos(0),
    )
    .unwrap();
    let mut x = Vector4::new(400.0, -10.0, -600.0, 5.0);
    let fm = LinearMotion::constant_velocity_2d(1.0, 5.0).f;
    let mut rng = slam_testkit::rng(5);
    for _ in 1..=20 {
        x = fm * x;
        let n = Vector2::new(
            10.0 * rfs_cbmember::gaussian::standard_normal(&mut rng),
            10.0 * rfs_cbmember::gaussian::standard_normal(&mut rng),
        );
        f.step(1.0, &[Vector2::new(x[0], x[2]) + n]).unwrap();
    }
    let r_max = f.existences().into_iter().fold(0.0, f64::max);
    f.step(1.0, &[]).unwrap();
    (f.estimates().len(), r_max)
}

#[test]
fn pooling_the_legacy_existence_survives_one_missed_detection() {
    // The published filter: at p_D = 0.98 a detected track's existence is split between the
    // legacy and the updated Bernoulli (r_L = r(1 − p_D)/(1 − r p_D) ≈ 0.4 at r ≈ 0.97), so a
    // single miss drops both and the target is lost.
    let (n, r) = one_missed_detection(GmConfig::default());
    eprintln!("published: {n} estimates after the miss, largest r before {r}");
    assert!(r < 0.95, "split existence {r}");
    assert_eq!(n, 0);
    // Pooled: one Bernoulli at the clip, and after a miss r_L ≈ 0.64 keeps the target.
    let (n, r) = one_missed_detection(GmConfig { pool_legacy: true, ..GmConfig::default() });
    eprintln!("pooled: {n} estimates after the miss, largest r before {r}");
    assert!(r > 0.99, "pooled existence {r}");
    assert_eq!(n, 1);
}
