//! Digit-level agreement with the gtsam 4.3.0 wheel.
//!
//! * `../shared/datasets/imu/imu_seed0_10s.csv` against its `.gtsam.json` (made by
//!   `../shared/tools/reference/imu_gtsam.py`): every quantity of the four variants
//!   (`imu_tangent`, `imu_manifold`, `combined_tangent`, `combined_manifold`).
//! * the committed cases of `tests/fixtures/gtsam_*.json` (made by
//!   `tools/reference-fixtures/imu_gtsam_cases.py`): other rates, biases, lengths, jittered
//!   sample times, an interval that splits its end samples, a rotated IMU and a lever arm;
//!   deltas, `preintMeasCov`, `residualCovariance`, bias Jacobians, and the IMU factor's
//!   prediction, error, whitened error and cost in both error charts.
//!
//! Tolerance everywhere: relative 1e-9, absolute 1e-12 near zero (see `common::agree`). The one
//! exception is documented where it is made: GTSAM's *manifold* bias Jacobians ignore the
//! sensor rotation and the lever arm (its `ManifoldPreintegration::update` recursion uses the
//! body-frame readings' Jacobians only), so with a sensor pose they disagree with finite
//! differences of GTSAM's own re-integration by O(1); ours are compared with those finite
//! differences instead.

mod common;

use std::collections::BTreeMap;

use common::*;
use imu_preint::{
    CombinedImuFactor, ErrorMode, ImuFactor, PreintegratedCombinedImu, PreintegratedImu,
    PreintegrationParams, Scheme,
};
use serde_json::Value;
use slam_core::graph::Key;
use slam_core::nalgebra::{DMatrix, Matrix3, Vector3};
use slam_core::{ImuBias, ImuSample, NavState};

/// Worst relative error per quantity, over all cases.
#[derive(Default)]
struct Worst(BTreeMap<String, f64>);

impl Worst {
    fn add(&mut self, what: &str, e: f64) {
        let w = self.0.entry(what.to_owned()).or_insert(0.0);
        *w = w.max(e);
    }
    fn print(&self, title: &str) {
        eprintln!("{title}: worst relative error against GTSAM");
        for (k, v) in &self.0 {
            eprintln!("  {k:<34} {v:.2e}");
        }
    }
}

fn scheme_of(variant: &str) -> Scheme {
    if variant.ends_with("tangent") { Scheme::Tangent } else { Scheme::Manifold }
}

/// How the samples of a case are fed.
enum Feed<'a> {
    /// Row k over `t[k+1] − t[k]` (integer nanoseconds).
    Rows(&'a [ImuSample]),
    /// The interval `[start, end]` of the samples.
    Interval(&'a [ImuSample], i64, i64),
    /// Readings with the exact float time steps of `imu_gtsam.py` (the CSV case).
    Steps(&'a [(Vector3<f64>, Vector3<f64>, f64)]),
}

fn integrate_imu(
    params: PreintegrationParams,
    scheme: Scheme,
    bias: ImuBias,
    feed: &Feed<'_>,
) -> PreintegratedImu {
    let mut pim = PreintegratedImu::new(params, scheme, bias).expect("valid");
    match feed {
        Feed::Rows(s) => pim.integrate_samples(s).expect("integrates"),
        Feed::Interval(s, a, b) => pim
            .integrate_interval(
                s,
                slam_core::Timestamp::from_nanos(*a),
                slam_core::Timestamp::from_nanos(*b),
            )
            .expect("integrates"),
        Feed::Steps(steps) => {
            for (acc, gyro, dt) in steps.iter() {
                pim.integrate_measurement(acc, gyro, *dt).expect("integrates");
            }
        }
    }
    pim
}

fn integrate_combined(
    params: imu_preint::CombinedParams,
    scheme: Scheme,
    bias: ImuBias,
    feed: &Feed<'_>,
) -> PreintegratedCombinedImu {
    let mut pim = PreintegratedCombinedImu::new(params, scheme, bias).expect("valid");
    match feed {
        Feed::Rows(s) => pim.integrate_samples(s).expect("integrates"),
        Feed::Interval(s, a, b) => pim
            .integrate_interval(
                s,
                slam_core::Timestamp::from_nanos(*a),
                slam_core::Timestamp::from_nanos(*b),
            )
            .expect("integrates"),
        Feed::Steps(steps) => {
            for (acc, gyro, dt) in steps.iter() {
                pim.integrate_measurement(acc, gyro, *dt).expect("integrates");
            }
        }
    }
    pim
}

fn dm<const R: usize, const C: usize>(m: &slam_core::nalgebra::SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

/// Deltas, covariance and bias Jacobians of one variant against its JSON block `v`.
#[allow(clippy::too_many_arguments)]
fn check_preintegration(
    label: &str,
    worst: &mut Worst,
    v: &Value,
    delta: imu_preint::Delta,
    cov: DMatrix<f64>,
    residual_cov: Option<DMatrix<f64>>,
    jac: imu_preint::BiasJacobians,
    jacobians_against_fd: bool,
) {
    worst.add("deltaTij", agree(&format!("{label} Δt"), &[delta.delta_t_s], &[f(&v["deltaTij"])]));
    let gt_r = match &v["deltaRij"] {
        Value::Object(o) => mat_of(&o["matrix_row_major"]),
        other => mat_of(other),
    };
    worst.add(
        "deltaRij",
        agree(&format!("{label} ΔR"), &row_major3(delta.rotation.matrix()), &row_major(&gt_r)),
    );
    worst.add(
        "deltaPij",
        agree(&format!("{label} Δp"), delta.position.as_slice(), &vec_of(&v["deltaPij"])),
    );
    worst.add(
        "deltaVij",
        agree(&format!("{label} Δv"), delta.velocity.as_slice(), &vec_of(&v["deltaVij"])),
    );
    worst.add(
        "preintMeasCov",
        agree(
            &format!("{label} preintMeasCov"),
            &row_major(&cov),
            &row_major(&mat_of(&v["preintMeasCov"])),
        ),
    );
    if let Some(rc) = residual_cov {
        worst.add(
            "residualCovariance",
            agree(
                &format!("{label} residualCovariance"),
                &row_major(&rc),
                &row_major(&mat_of(&v["residualCovariance"])),
            ),
        );
    }
    let ours = [
        ("dR_dbg", jac.d_r_d_bg),
        ("dP_dba", jac.d_p_d_ba),
        ("dP_dbg", jac.d_p_d_bg),
        ("dV_dba", jac.d_v_d_ba),
        ("dV_dbg", jac.d_v_d_bg),
    ];
    for (name, m) in ours {
        if jacobians_against_fd {
            // GTSAM's manifold recursion ignores the sensor pose: compare with central
            // differences of GTSAM's re-integration (step 1e-6) at their accuracy.
            let fd = mat_of(&v["bias_jacobians_fd"][name]);
            let gtsam = mat_of(&v["bias_jacobians"][name]);
            let ours = DMatrix::from_column_slice(3, 3, m.as_slice());
            let err = (&ours - &fd).amax();
            assert!(
                err <= 1e-6 * (1.0 + fd.amax()),
                "{label} {name}: {err:e} from finite differences"
            );
            let gtsam_err = (&gtsam - &fd).amax();
            eprintln!(
                "{label} {name}: |ours − fd| = {err:.1e}, |GTSAM predict H2 − fd| = {gtsam_err:.1e}"
            );
        } else {
            worst.add(
                "bias Jacobians",
                agree(
                    &format!("{label} {name}"),
                    &row_major3(&m),
                    &row_major(&mat_of(&v["bias_jacobians"][name])),
                ),
            );
        }
    }
}

/// The IMU factor at the fixture's states, both error charts.
fn check_imu_factor(
    label: &str,
    worst: &mut Worst,
    fc: &Value,
    pim_for: impl Fn(ErrorMode) -> PreintegratedImu,
) {
    let (xi, xj, bi) = (nav(&fc["state_i"]), nav(&fc["state_j"]), bias6(&fc["bias_i"]));
    let keys = (
        Key::<NavState>::new(b'x', 0),
        Key::<NavState>::new(b'x', 1),
        Key::<ImuBias>::new(b'b', 0),
    );
    for (mode, tag) in [(ErrorMode::Logmap, "logmap"), (ErrorMode::ComponentWise, "componentwise")]
    {
        let pim = pim_for(mode);
        let predicted = pim.predict(&xi, &bi);
        check_state(label, worst, &predicted, &fc["predicted"]);
        let factor = ImuFactor::new(keys.0, keys.1, keys.2, &pim).expect("factor");
        let e = factor.error(&xi, &xj, &bi);
        worst.add(
            &format!("error ({tag})"),
            agree(
                &format!("{label} error {tag}"),
                e.as_slice(),
                &vec_of(&fc[format!("error_{tag}")]),
            ),
        );
        let w = factor.whitened_error(&xi, &xj, &bi);
        worst.add(
            &format!("whitened error ({tag})"),
            agree(
                &format!("{label} whitened {tag}"),
                w.as_slice(),
                &vec_of(&fc[format!("whitened_{tag}")]),
            ),
        );
        let mut values = slam_core::Values::new();
        values.insert(keys.0, xi).expect("insert");
        values.insert(keys.1, xj).expect("insert");
        values.insert(keys.2, bi).expect("insert");
        let cost = slam_core::graph::cost(&factor, &values).expect("cost");
        worst.add(
            &format!("cost ({tag})"),
            agree(&format!("{label} cost {tag}"), &[cost], &[f(&fc[format!("cost_{tag}")])]),
        );
    }
}

fn check_combined_factor(
    label: &str,
    worst: &mut Worst,
    fc: &Value,
    pim_for: impl Fn(ErrorMode) -> PreintegratedCombinedImu,
) {
    let (xi, xj) = (nav(&fc["state_i"]), nav(&fc["state_j"]));
    let (bi, bj) = (bias6(&fc["bias_i"]), bias6(&fc["bias_j"]));
    let keys = (
        Key::<NavState>::new(b'x', 0),
        Key::<NavState>::new(b'x', 1),
        Key::<ImuBias>::new(b'b', 0),
        Key::<ImuBias>::new(b'b', 1),
    );
    for (mode, tag) in [(ErrorMode::Logmap, "logmap"), (ErrorMode::ComponentWise, "componentwise")]
    {
        let pim = pim_for(mode);
        check_state(label, worst, &pim.predict(&xi, &bi), &fc["predicted"]);
        let factor = CombinedImuFactor::new(keys.0, keys.1, keys.2, keys.3, &pim).expect("factor");
        let e = factor.error(&xi, &xj, &bi, &bj);
        worst.add(
            &format!("error ({tag})"),
            agree(
                &format!("{label} error {tag}"),
                e.as_slice(),
                &vec_of(&fc[format!("error_{tag}")]),
            ),
        );
        let w = factor.whitened_error(&xi, &xj, &bi, &bj);
        worst.add(
            &format!("whitened error ({tag})"),
            agree(
                &format!("{label} whitened {tag}"),
                w.as_slice(),
                &vec_of(&fc[format!("whitened_{tag}")]),
            ),
        );
        let mut values = slam_core::Values::new();
        values.insert(keys.0, xi).expect("insert");
        values.insert(keys.1, xj).expect("insert");
        values.insert(keys.2, bi).expect("insert");
        values.insert(keys.3, bj).expect("insert");
        let cost = slam_core::graph::cost(&factor, &values).expect("cost");
        worst.add(
            &format!("cost ({tag})"),
            agree(&format!("{label} cost {tag}"), &[cost], &[f(&fc[format!("cost_{tag}")])]),
        );
    }
}

fn check_state(label: &str, worst: &mut Worst, x: &NavState, v: &Value) {
    worst.add(
        "predict R",
        agree(
            &format!("{label} predicted R"),
            &row_major3(x.rotation.matrix()),
            &row_major(&mat_of(&v["R"])),
        ),
    );
    worst.add(
        "predict p",
        agree(&format!("{label} predicted p"), x.position.as_slice(), &vec_of(&v["p"])),
    );
    worst.add(
        "predict v",
        agree(&format!("{label} predicted v"), x.velocity.as_slice(), &vec_of(&v["v"])),
    );
}

/// The factor checks of a variant to compare: at `b_i = b̂ + δ` (exercising the first-order
/// bias correction) and at `b_i = b̂`; only the latter where GTSAM's bias Jacobians are not
/// its own derivatives (manifold with a sensor pose, see the module doc).
fn factor_blocks(v: &Value, gtsam_bias_jacobians_wrong: bool) -> Vec<&Value> {
    if gtsam_bias_jacobians_wrong {
        vec![&v["factor_at_bias_hat"]]
    } else {
        vec![&v["factor"], &v["factor_at_bias_hat"]]
    }
}

/// Every variant of one fixture (`shared`: the shared dataset's own JSON for the
/// pre-integration quantities, when given).
fn check_fixture(
    label: &str,
    fx: &Value,
    feed: &Feed<'_>,
    shared: Option<&Value>,
    worst: &mut Worst,
) {
    let with_sensor_pose = !fx["params"]["body_P_sensor"].is_null();
    for variant in ["imu_tangent", "imu_manifold", "combined_tangent", "combined_manifold"] {
        let v = &fx["variants"][variant];
        let label = format!("{label}/{variant}");
        let scheme = scheme_of(variant);
        let against_fd = with_sensor_pose && scheme == Scheme::Manifold;
        let bias = bias_hat(fx);
        if variant.starts_with("imu") {
            let pim = integrate_imu(params(fx), scheme, bias, feed);
            let (cov, rc) = (dm(&pim.covariance()), dm(&pim.residual_covariance()));
            if let Some(s) = shared {
                check_preintegration(
                    &label,
                    worst,
                    &s["variants"][variant],
                    pim.delta(),
                    cov.clone(),
                    None,
                    pim.bias_jacobians(),
                    false,
                );
            }
            check_preintegration(
                &label,
                worst,
                v,
                pim.delta(),
                cov,
                Some(rc),
                pim.bias_jacobians(),
                against_fd,
            );
            for block in factor_blocks(v, against_fd) {
                check_imu_factor(&label, worst, block, |mode| {
                    integrate_imu(params(fx).with_error_mode(mode), scheme, bias, feed)
                });
            }
        } else {
            let pim = integrate_combined(combined_params(fx), scheme, bias, feed);
            let (cov, rc) = (dm(&pim.covariance()), dm(&pim.residual_covariance()));
            if let Some(s) = shared {
                check_preintegration(
                    &label,
                    worst,
                    &s["variants"][variant],
                    pim.delta(),
                    cov.clone(),
                    None,
                    pim.bias_jacobians(),
                    false,
                );
            }
            check_preintegration(
                &label,
                worst,
                v,
                pim.delta(),
                cov,
                Some(rc),
                pim.bias_jacobians(),
                against_fd,
            );
            for block in factor_blocks(v, against_fd) {
                check_combined_factor(&label, worst, block, |mode| {
                    let p = combined_params(fx);
                    let imu = p.imu().clone().with_error_mode(mode);
                    let p = imu_preint::CombinedParams::new(
                        imu,
                        *p.bias_acc_covariance(),
                        *p.bias_gyro_covariance(),
                    )
                    .expect("valid");
                    integrate_combined(p, scheme, bias, feed)
                });
            }
        }
    }
}

#[test]
fn committed_cases_agree_with_gtsam() {
    let mut worst = Worst::default();
    for (name, text) in FIXTURES {
        let fx = parse(text);
        let samples = samples(&fx);
        let feed = match fx["interval_ns"].as_array() {
            Some(iv) => {
                Feed::Interval(&samples, iv[0].as_i64().expect("ns"), iv[1].as_i64().expect("ns"))
            }
            None => Feed::Rows(&samples),
        };
        check_fixture(name, &fx, &feed, None, &mut worst);
        assert_eq!(
            fx["n_integrations"].as_u64(),
            Some(
                integrate_imu(params(&fx), Scheme::Tangent, bias_hat(&fx), &feed).n_integrations()
                    as u64
            ),
            "{name}: number of integrations"
        );
    }
    worst.print("committed fixtures (8 cases × 4 variants)");
}

/// Reads `t,ax,ay,az,gx,gy,gz` rows; the steps are the float time differences, as
/// `imu_gtsam.py` integrates them.
fn read_steps(text: &str) -> Vec<(Vector3<f64>, Vector3<f64>, f64)> {
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split(',').map(|x| x.trim().parse::<f64>().expect("number")).collect())
        .collect();
    rows.windows(2)
        .map(|w| {
            let r = &w[0];
            (Vector3::new(r[1], r[2], r[3]), Vector3::new(r[4], r[5], r[6]), w[1][0] - r[0])
        })
        .collect()
}

#[test]
fn shared_dataset_agrees_with_its_gtsam_json() {
    let Some(dir) = data_dir() else { return };
    let csv = std::fs::read_to_string(dir.join("imu/imu_seed0_10s.csv")).expect("readable");
    let shared = parse(
        &std::fs::read_to_string(dir.join("imu/imu_seed0_10s.gtsam.json")).expect("readable"),
    );
    let steps = read_steps(&csv);
    assert_eq!(steps.len() as u64, shared["n_integrations"].as_u64().expect("count"));
    let fx = parse(SEED0_FIXTURE);
    // The fixture's parameters are the shared JSON's.
    for k in
        ["gravity", "accel_sigma", "gyro_sigma", "integration_sigma", "bias_acc_rw", "bias_gyro_rw"]
    {
        assert_eq!(fx["params"][k], shared["params"][k], "{k}");
    }
    assert_eq!(fx["bias_hat"], shared["bias_hat"]);
    let mut worst = Worst::default();
    check_fixture("seed0_10s", &fx, &Feed::Steps(&steps), Some(&shared), &mut worst);
    worst.print("imu_seed0_10s (2000 samples at 200 Hz, 4 variants)");

    // Through the Timestamp path (decimal seconds parsed to nanoseconds) the deltas move by
    // less than the tolerance too.
    let samples: Vec<ImuSample> = csv
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let x: Vec<&str> = l.split(',').collect();
            let n: Vec<f64> = x[1..].iter().map(|v| v.trim().parse().expect("number")).collect();
            ImuSample {
                t: slam_core::Timestamp::parse_secs(x[0]).expect("time"),
                accel_m_s2: Vector3::new(n[0], n[1], n[2]),
                gyro_rad_s: Vector3::new(n[3], n[4], n[5]),
            }
        })
        .collect();
    let pim = integrate_imu(params(&fx), Scheme::Tangent, bias_hat(&fx), &Feed::Rows(&samples));
    let v = &shared["variants"]["imu_tangent"];
    agree("Timestamp path Δp", pim.delta().position.as_slice(), &vec_of(&v["deltaPij"]));
    agree(
        "Timestamp path cov",
        &row_major(&dm(&pim.covariance())),
        &row_major(&mat_of(&v["preintMeasCov"])),
    );
}

#[test]
fn manifold_covariance_in_the_first_frame_is_forsters() {
    // GTSAM's manifold covariance is Forster's with p, v rotated into the latest frame
    // (theory.md §A.5): Σ_GTSAM = D Σ_F Dᵀ, D = (I, ΔRᵀ, ΔRᵀ).
    let fx = parse(FIXTURES[0].1);
    let samples = samples(&fx);
    let pim = integrate_imu(params(&fx), Scheme::Manifold, bias_hat(&fx), &Feed::Rows(&samples));
    let first = pim.covariance_first_frame().expect("manifold");
    let rt: Matrix3<f64> = pim.delta().rotation.matrix().transpose();
    let mut d = slam_core::nalgebra::SMatrix::<f64, 9, 9>::identity();
    d.fixed_view_mut::<3, 3>(3, 3).copy_from(&rt);
    d.fixed_view_mut::<3, 3>(6, 6).copy_from(&rt);
    let converted = d * first * d.transpose();
    let gtsam = mat_of(&fx["variants"]["imu_manifold"]["preintMeasCov"]);
    agree("D Σ_F Dᵀ", &row_major(&dm(&converted)), &row_major(&gtsam));
    assert!(
        integrate_imu(params(&fx), Scheme::Tangent, bias_hat(&fx), &Feed::Rows(&samples))
            .covariance_first_frame()
            .is_none()
    );
}
