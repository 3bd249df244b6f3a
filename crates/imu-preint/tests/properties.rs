//! Properties of the pre-integration over random (bounded, finite, seeded) IMU streams:
//! splitting and composing equals integrating whole; a stationary level IMU gives `ΔR = I`,
//! `Δv = Δt f`, `Δp = ½ Δt² f`; covariances are symmetric positive semi-definite; the bias
//! Jacobians equal central differences of a full re-integration.

use imu_preint::{
    CombinedParams, Delta, MeanPreintegration, PreintegratedCombinedImu, PreintegratedImu,
    PreintegrationParams, Scheme,
};
use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use slam_core::nalgebra::{DMatrix, SMatrix, Vector3};
use slam_core::{ImuBias, ImuSample, LieGroup, NavState, Se3, So3, Timestamp};
use slam_testkit::strategies as st;

/// A fixed seed, and failures recorded in `tests/proptest-regressions/` (to be committed).
fn config(cases: u32, seed: u64) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/properties.txt",
        ))),
        ..ProptestConfig::default()
    }
}

/// A stream of `n` samples with time steps of 1–10 ms (integer nanoseconds), specific force
/// `(0, 0, 9.81) ± 3 m/s²` and rates up to 1.5 rad/s per axis.
fn stream(max_n: usize) -> impl Strategy<Value = Vec<ImuSample>> {
    prop::collection::vec((1_000_000i64..10_000_000, st::vector3(3.0), st::vector3(1.5)), 3..max_n)
        .prop_map(|rows| {
            let mut t = 1_000_000_000i64;
            rows.into_iter()
                .map(|(dt, a, w)| {
                    t += dt;
                    ImuSample {
                        t: Timestamp::from_nanos(t),
                        accel_m_s2: a + Vector3::new(0.0, 0.0, 9.81),
                        gyro_rad_s: w,
                    }
                })
                .collect()
        })
}

fn scheme() -> impl Strategy<Value = Scheme> {
    prop_oneof![Just(Scheme::Tangent), Just(Scheme::Manifold)]
}

/// EuRoC-like densities, optionally with a sensor pose (rotation, and a lever arm up to 0.3 m).
fn params() -> impl Strategy<Value = PreintegrationParams> {
    (any::<bool>(), st::so3(), st::vector3(0.3), any::<bool>()).prop_map(|(mounted, r, t, arm)| {
        let p = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid");
        if mounted {
            let t = if arm { t } else { Vector3::zeros() };
            p.with_body_from_sensor(Se3::new(r, t)).expect("finite")
        } else {
            p
        }
    })
}

fn integrate(
    params: &PreintegrationParams,
    scheme: Scheme,
    bias: ImuBias,
    s: &[ImuSample],
) -> PreintegratedImu {
    let mut pim = PreintegratedImu::new(params.clone(), scheme, bias).expect("valid");
    pim.integrate_samples(s).expect("integrates");
    pim
}

/// `D₁ ∘ D₂`: the delta over both intervals (no gravity, theory.md §A.3).
fn compose(a: &Delta, b: &Delta) -> Delta {
    Delta {
        rotation: a.rotation.compose(&b.rotation),
        position: a.position + a.velocity * b.delta_t_s + a.rotation.act(&b.position),
        velocity: a.velocity + a.rotation.act(&b.velocity),
        delta_t_s: a.delta_t_s + b.delta_t_s,
    }
}

fn delta_distance(a: &Delta, b: &Delta) -> f64 {
    let scale = 1.0 + b.position.norm() + b.velocity.norm();
    (a.rotation.between(&b.rotation).log().norm())
        .max((a.position - b.position).norm() / scale)
        .max((a.velocity - b.velocity).norm() / scale)
        .max((a.delta_t_s - b.delta_t_s).abs())
}

fn min_eigenvalue(m: &DMatrix<f64>) -> f64 {
    m.clone().symmetric_eigen().eigenvalues.min()
}

fn check_sym_psd(what: &str, m: &DMatrix<f64>) -> Result<(), TestCaseError> {
    let scale = m.amax();
    prop_assert!(scale > 0.0, "{what} is zero");
    prop_assert!((m - m.transpose()).amax() == 0.0, "{what} is not exactly symmetric");
    let min = min_eigenvalue(m);
    prop_assert!(min >= -1e-13 * scale, "{what}: eigenvalue {min:e} (scale {scale:e})");
    Ok(())
}

proptest! {
    #![proptest_config(config(64, 0x1a05_5eed))]

    /// Manifold scheme, any stream: integrating `[t₀, t_k]` and `[t_k, t_N]` and composing the
    /// two deltas equals integrating `[t₀, t_N]`.
    #[test]
    fn manifold_split_at_a_sample_and_compose_equals_whole(
        s in stream(40), k_frac in 0.0..1.0f64, p in params(), b in st::imu_bias(0.2, 0.02),
    ) {
        let k = 1 + ((s.len() - 2) as f64 * k_frac) as usize;
        let whole = integrate(&p, Scheme::Manifold, b, &s).delta();
        let first = integrate(&p, Scheme::Manifold, b, &s[..=k]).delta();
        let second = integrate(&p, Scheme::Manifold, b, &s[k..]).delta();
        let d = delta_distance(&compose(&first, &second), &whole);
        prop_assert!(d < 1e-13, "split at {k}: {d:e}");
    }

    /// Either scheme, the split inside a sample: `[t₀, t_m] ∘ [t_m, t_N]` with `t_m` between
    /// two samples equals the whole stream with the straddling sample repeated at `t_m` (the
    /// split is a sample held over two pieces, nothing else).
    #[test]
    fn split_inside_a_sample_is_the_sample_held_over_two_pieces(
        s in stream(30), frac in 0.01..0.99f64, k_frac in 0.0..1.0f64, scheme in scheme(),
        p in params(), b in st::imu_bias(0.2, 0.02),
    ) {
        let k = ((s.len() - 2) as f64 * k_frac) as usize;
        let gap = s[k + 1].t.as_nanos() - s[k].t.as_nanos();
        let tm = Timestamp::from_nanos(s[k].t.as_nanos() + ((gap as f64 * frac) as i64).clamp(1, gap - 1));
        let (t0, t1) = (s[0].t, s[s.len() - 1].t);
        let part = |a, z| {
            let mut pim = PreintegratedImu::new(p.clone(), scheme, b).expect("valid");
            pim.integrate_interval(&s, a, z).expect("covered");
            pim
        };
        let (first, second) = (part(t0, tm), part(tm, t1));
        let mut repeated = s.clone();
        repeated.insert(k + 1, ImuSample { t: tm, ..s[k] });
        let whole = integrate(&p, scheme, b, &repeated);
        prop_assert_eq!(first.n_integrations() + second.n_integrations(), whole.n_integrations());
        // The first part is the start of the repeated stream, exactly.
        let head = integrate(&p, scheme, b, &repeated[..=k + 1]);
        prop_assert_eq!(first.delta(), head.delta());
        if scheme == Scheme::Manifold {
            let d = delta_distance(&compose(&first.delta(), &second.delta()), &whole.delta());
            prop_assert!(d < 1e-13, "{d:e}");
        }
    }

    /// Tangent scheme: for angular rates about one fixed axis `θ` stays on that axis,
    /// `J_r⁻¹(θ) ω = ω`, and the scheme composes exactly too.
    #[test]
    fn tangent_split_and_compose_equals_whole_for_rates_about_one_axis(
        s in stream(40), axis in st::unit_vector3(), k_frac in 0.0..1.0f64,
    ) {
        let p = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid");
        let s: Vec<ImuSample> = s.into_iter()
            .map(|x| ImuSample { gyro_rad_s: axis * x.gyro_rad_s.x, ..x })
            .collect();
        let k = 1 + ((s.len() - 2) as f64 * k_frac) as usize;
        let b = ImuBias::zero();
        let whole = integrate(&p, Scheme::Tangent, b, &s).delta();
        let first = integrate(&p, Scheme::Tangent, b, &s[..=k]).delta();
        let second = integrate(&p, Scheme::Tangent, b, &s[k..]).delta();
        let d = delta_distance(&compose(&first, &second), &whole);
        prop_assert!(d < 1e-12, "split at {k}: {d:e}");
        // and then the two schemes agree
        let manifold = integrate(&p, Scheme::Manifold, b, &s).delta();
        prop_assert!(delta_distance(&whole, &manifold) < 1e-12);
    }

    /// A level IMU at rest reads the specific force `f = (0, 0, g)` (plus its bias, which is
    /// the estimate): `ΔR = I`, `Δv = Δt f`, `Δp = ½ Δt² f`, and the prediction stays at rest.
    #[test]
    fn stationary_level_imu(
        s in stream(60), g in 9.7..9.9f64, b in st::imu_bias(0.3, 0.05), scheme in scheme(),
        x0 in st::vector3(100.0),
    ) {
        let f = Vector3::new(0.0, 0.0, g);
        let s: Vec<ImuSample> = s.into_iter()
            .map(|x| ImuSample { t: x.t, accel_m_s2: f + b.accel_m_s2, gyro_rad_s: b.gyro_rad_s })
            .collect();
        let p = PreintegrationParams::z_up(g, 2e-3, 1.7e-4, 1e-4).expect("valid");
        let pim = integrate(&p, scheme, b, &s);
        let d = pim.delta();
        let t = s[s.len() - 1].t.seconds_since(s[0].t);
        prop_assert!((d.delta_t_s - t).abs() < 1e-15);
        prop_assert!((d.rotation.matrix() - SMatrix::<f64, 3, 3>::identity()).amax() < 1e-15);
        prop_assert!((d.velocity - f * t).norm() < 1e-13 * g * t);
        prop_assert!((d.position - f * (0.5 * t * t)).norm() < 1e-13 * g * t * t);
        let start = NavState::new(So3::identity(), x0, Vector3::zeros());
        let end = pim.predict(&start, &b);
        prop_assert!((end.position - x0).norm() < 1e-12 * (1.0 + x0.norm()));
        prop_assert!(end.velocity.norm() < 1e-12);
    }

    /// The covariances (9×9 in both charts, 15×15) are exactly symmetric and positive
    /// semi-definite to round-off.
    #[test]
    fn covariances_are_symmetric_psd(
        s in stream(40), scheme in scheme(), p in params(), b in st::imu_bias(0.2, 0.02),
    ) {
        let pim = integrate(&p, scheme, b, &s);
        let dm = |m: &SMatrix<f64, 9, 9>| DMatrix::from_column_slice(9, 9, m.as_slice());
        check_sym_psd("preintMeasCov", &dm(&pim.covariance()))?;
        check_sym_psd("residualCovariance", &dm(&pim.residual_covariance()))?;
        let cp = CombinedParams::from_sigmas(p.clone(), 3e-3, 1.9e-5).expect("valid");
        let mut c = PreintegratedCombinedImu::new(cp, scheme, b).expect("valid");
        c.integrate_samples(&s).expect("integrates");
        let c15 = c.covariance();
        check_sym_psd("combined preintMeasCov", &DMatrix::from_column_slice(15, 15, c15.as_slice()))?;
        let r15 = c.residual_covariance();
        check_sym_psd("combined residualCovariance", &DMatrix::from_column_slice(15, 15, r15.as_slice()))?;
        // Its 9×9 block is the plain covariance plus what the bias random walk adds.
        let extra = c15.fixed_view::<9, 9>(0, 0) - pim.covariance();
        prop_assert!(min_eigenvalue(&DMatrix::from_column_slice(9, 9, extra.as_slice())) >= -1e-13 * c15.amax());
    }

    /// The bias Jacobians (Forster's convention) equal central differences of a full
    /// re-integration with the perturbed bias estimate, in both schemes, with and without a
    /// rotated or displaced IMU.
    #[test]
    fn bias_jacobians_equal_finite_differences_of_reintegration(
        s in stream(30), scheme in scheme(), p in params(), b in st::imu_bias(0.2, 0.02),
    ) {
        let pim = integrate(&p, scheme, b, &s);
        let j = pim.bias_jacobians();
        let d0 = pim.delta();
        let h = 1e-6;
        let mut fd_r = SMatrix::<f64, 3, 6>::zeros();
        let mut fd_p = SMatrix::<f64, 3, 6>::zeros();
        let mut fd_v = SMatrix::<f64, 3, 6>::zeros();
        for k in 0..6 {
            let shifted = |step: f64| {
                let mut v = b.to_vector();
                v[k] += step;
                integrate(&p, scheme, ImuBias::from_vector(&v), &s).delta()
            };
            let (dp, dm) = (shifted(h), shifted(-h));
            let col_r = (d0.rotation.between(&dp.rotation).log() - d0.rotation.between(&dm.rotation).log()) / (2.0 * h);
            fd_r.set_column(k, &col_r);
            fd_p.set_column(k, &((dp.position - dm.position) / (2.0 * h)));
            fd_v.set_column(k, &((dp.velocity - dm.velocity) / (2.0 * h)));
        }
        let check = |name: &str, a: &SMatrix<f64, 3, 3>, n: SMatrix<f64, 3, 3>| -> Result<(), TestCaseError> {
            slam_testkit::compare_jacobians(
                name,
                &DMatrix::from_column_slice(3, 3, a.as_slice()),
                &DMatrix::from_column_slice(3, 3, n.as_slice()),
                1e-6,
            )
            .map_err(|m| TestCaseError::fail(m.to_string()))
        };
        check("dR/dbg", &j.d_r_d_bg, fd_r.fixed_view::<3, 3>(0, 3).into_owned())?;
        check("dR/dba", &SMatrix::zeros(), fd_r.fixed_view::<3, 3>(0, 0).into_owned())?;
        check("dp/dba", &j.d_p_d_ba, fd_p.fixed_view::<3, 3>(0, 0).into_owned())?;
        check("dp/dbg", &j.d_p_d_bg, fd_p.fixed_view::<3, 3>(0, 3).into_owned())?;
        check("dv/dba", &j.d_v_d_ba, fd_v.fixed_view::<3, 3>(0, 0).into_owned())?;
        check("dv/dbg", &j.d_v_d_bg, fd_v.fixed_view::<3, 3>(0, 3).into_owned())?;
    }

    /// The mean-only propagation gives the full one's deltas, and the combined form the same
    /// deltas and bias Jacobians as the plain one.
    #[test]
    fn mean_only_and_combined_forms_share_the_deltas(
        s in stream(40), scheme in scheme(), p in params(), b in st::imu_bias(0.2, 0.02),
    ) {
        let full = integrate(&p, scheme, b, &s);
        let mut mean = MeanPreintegration::new(p.clone(), scheme, b).expect("valid");
        mean.integrate_samples(&s).expect("integrates");
        prop_assert!(delta_distance(&mean.delta(), &full.delta()) < 1e-15);
        prop_assert_eq!(mean.n_integrations(), full.n_integrations());
        let cp = CombinedParams::from_sigmas(p.clone(), 3e-3, 1.9e-5).expect("valid");
        let mut c = PreintegratedCombinedImu::new(cp, scheme, b).expect("valid");
        c.integrate_samples(&s).expect("integrates");
        prop_assert_eq!(c.delta(), full.delta());
        prop_assert_eq!(c.bias_jacobians(), full.bias_jacobians());
    }

    /// First-order bias correction: for a small bias change the corrected deltas are within
    /// O(δb²) of re-integrating with the new bias.
    #[test]
    fn bias_correction_is_first_order(
        s in stream(30), scheme in scheme(), p in params(), b in st::imu_bias(0.2, 0.02),
        db in st::imu_bias(1.0, 1.0),
    ) {
        let pim = integrate(&p, scheme, b, &s);
        let mut errs = Vec::new();
        for eps in [1e-3, 5e-4] {
            let b2 = ImuBias::from_vector(&(b.to_vector() + db.to_vector() * eps));
            let corrected = pim.bias_corrected_delta(&b2);
            let exact = integrate(&p, scheme, b2, &s).delta();
            errs.push(delta_distance(&corrected, &exact));
        }
        // Halving δb divides the error by about four (second order), or it is round-off.
        prop_assert!(errs[1] <= 0.3 * errs[0] + 1e-13, "{errs:?}");
    }
}

#[test]
fn ideal_imu_data_predicts_the_true_motion() {
    use slam_testkit::{Scenario, SinusoidScenario};
    let scenario = SinusoidScenario::lively();
    let g = Vector3::new(0.0, 0.0, -9.81);
    let t0 = Timestamp::from_nanos(0);
    let run = |rate_hz: f64, scheme: Scheme| -> f64 {
        let n = (0.5 * rate_hz) as usize;
        let samples: Vec<ImuSample> =
            (0..=n).map(|k| scenario.imu_sample(t0, k as f64 / rate_hz, &g)).collect();
        let p = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid");
        let pim = integrate(&p, scheme, ImuBias::zero(), &samples);
        let predicted = pim.predict(&scenario.nav_state(0.0), &ImuBias::zero());
        let truth = scenario.nav_state(samples[n].t.seconds_since(t0));
        (predicted.position - truth.position).norm()
            + (predicted.velocity - truth.velocity).norm()
            + predicted.rotation.between(&truth.rotation).log().norm()
    };
    for scheme in [Scheme::Tangent, Scheme::Manifold] {
        let (coarse, fine) = (run(250.0, scheme), run(1000.0, scheme));
        eprintln!("{scheme:?}: error after 0.5 s {coarse:.2e} at 250 Hz, {fine:.2e} at 1000 Hz");
        // Zero-order hold: first order in dt.
        assert!(fine < 0.35 * coarse && fine < 0.05, "{scheme:?}: {coarse:e} -> {fine:e}");
    }
}
