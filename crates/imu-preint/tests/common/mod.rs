//! Shared helpers of the integration tests: reading the GTSAM fixtures and comparing numbers.

#![allow(dead_code)]

use std::path::PathBuf;

use imu_preint::{CombinedParams, PreintegrationParams};
use serde_json::Value;
use slam_core::nalgebra::{DMatrix, Matrix3, Vector3};
use slam_core::{ImuBias, ImuSample, NavState, Se3, So3, Timestamp};

/// Every committed fixture, by name.
pub(crate) const FIXTURES: &[(&str, &str)] = &[
    ("rate100_2s_seed1", include_str!("../fixtures/gtsam_rate100_2s_seed1.json")),
    (
        "rate400_1s_seed2_zero_bias_hat",
        include_str!("../fixtures/gtsam_rate400_1s_seed2_zero_bias_hat.json"),
    ),
    ("rate50_8s_seed3_noisy", include_str!("../fixtures/gtsam_rate50_8s_seed3_noisy.json")),
    (
        "lever_arm_rate200_1s_seed4",
        include_str!("../fixtures/gtsam_lever_arm_rate200_1s_seed4.json"),
    ),
    (
        "rotated_sensor_rate200_1s_seed5",
        include_str!("../fixtures/gtsam_rotated_sensor_rate200_1s_seed5.json"),
    ),
    ("jittered_dt_seed6", include_str!("../fixtures/gtsam_jittered_dt_seed6.json")),
    ("partial_interval_seed7", include_str!("../fixtures/gtsam_partial_interval_seed7.json")),
    ("fast_rotation_seed8", include_str!("../fixtures/gtsam_fast_rotation_seed8.json")),
];

/// The factor fixture of the shared dataset (no samples: they come from `$SLAM_DATA`).
pub(crate) const SEED0_FIXTURE: &str = include_str!("../fixtures/gtsam_seed0_10s.json");

pub(crate) fn parse(text: &str) -> Value {
    serde_json::from_str(text).expect("valid fixture JSON")
}

/// `$SLAM_DATA`, or `../shared/datasets` next to the workspace; `None` (and a note on stderr)
/// when the IMU data is not there.
pub(crate) fn data_dir() -> Option<PathBuf> {
    let dir = match std::env::var_os("SLAM_DATA") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets"),
    };
    if dir.join("imu/imu_seed0_10s.csv").is_file() {
        Some(dir)
    } else {
        eprintln!("skipped: no IMU dataset at {} (set SLAM_DATA)", dir.display());
        None
    }
}

pub(crate) fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

pub(crate) fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array().unwrap_or_else(|| panic!("not an array: {v}")).iter().map(f).collect()
}

/// A row-major matrix (list of rows) as a column-major `DMatrix`.
pub(crate) fn mat_of(v: &Value) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = v.as_array().expect("rows").iter().map(vec_of).collect();
    DMatrix::from_fn(rows.len(), rows[0].len(), |r, c| rows[r][c])
}

pub(crate) fn v3(v: &Value) -> Vector3<f64> {
    let x = vec_of(v);
    Vector3::new(x[0], x[1], x[2])
}

pub(crate) fn m3(v: &Value) -> Matrix3<f64> {
    let m = mat_of(v);
    Matrix3::from_fn(|r, c| m[(r, c)])
}

pub(crate) fn nav(v: &Value) -> NavState {
    NavState::new(So3::from_matrix(m3(&v["R"]), 1e-12).expect("rotation"), v3(&v["p"]), v3(&v["v"]))
}

pub(crate) fn bias6(v: &Value) -> ImuBias {
    let x = vec_of(v);
    ImuBias::new(Vector3::new(x[0], x[1], x[2]), Vector3::new(x[3], x[4], x[5]))
}

pub(crate) fn bias_hat(fx: &Value) -> ImuBias {
    ImuBias::new(v3(&fx["bias_hat"]["acc"]), v3(&fx["bias_hat"]["gyro"]))
}

/// The fixture's parameters (GTSAM's `MakeSharedU` with σ²·I covariances, and its sensor pose).
pub(crate) fn params(fx: &Value) -> PreintegrationParams {
    let p = &fx["params"];
    let params = PreintegrationParams::z_up(
        f(&p["gravity"]),
        f(&p["accel_sigma"]),
        f(&p["gyro_sigma"]),
        f(&p["integration_sigma"]),
    )
    .expect("valid parameters");
    match p.get("body_P_sensor") {
        Some(b) if !b.is_null() => params
            .with_body_from_sensor(Se3::new(
                So3::from_matrix(m3(&b["R"]), 1e-12).expect("rotation"),
                v3(&b["t"]),
            ))
            .expect("finite pose"),
        _ => params,
    }
}

pub(crate) fn combined_params(fx: &Value) -> CombinedParams {
    let p = &fx["params"];
    CombinedParams::from_sigmas(params(fx), f(&p["bias_acc_rw"]), f(&p["bias_gyro_rw"]))
        .expect("valid parameters")
}

/// The fixture's samples (`[t_ns, ax, ay, az, gx, gy, gz]` rows).
pub(crate) fn samples(fx: &Value) -> Vec<ImuSample> {
    fx["samples_t_ns_acc_gyro"]
        .as_array()
        .expect("samples")
        .iter()
        .map(|row| {
            let r = row.as_array().expect("row");
            let x: Vec<f64> = r[1..].iter().map(f).collect();
            ImuSample {
                t: Timestamp::from_nanos(r[0].as_i64().expect("integer ns")),
                accel_m_s2: Vector3::new(x[0], x[1], x[2]),
                gyro_rad_s: Vector3::new(x[3], x[4], x[5]),
            }
        })
        .collect()
}

/// Checks every entry, `|a − b| ≤ 1e-9 |b|` or `|a − b| ≤ 1e-12 · min(1, s)` with
/// `s = max |theirs|` (the spec's "absolute 1e-12 near zero", scaled down for quantities that
/// are small as a whole, such as covariances), and returns the largest relative error over the
/// significant entries (`|b| ≥ 1e-6 s`; smaller ones are round-off of cancelling sums).
pub(crate) fn agree(what: &str, ours: &[f64], theirs: &[f64]) -> f64 {
    agree_to(what, ours, theirs, 1e-9)
}

pub(crate) fn agree_to(what: &str, ours: &[f64], theirs: &[f64], rel: f64) -> f64 {
    assert_eq!(ours.len(), theirs.len(), "{what}: lengths differ");
    let scale = theirs.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let floor = 1e-12 * scale.min(1.0);
    let mut worst = 0.0f64;
    for (k, (a, b)) in ours.iter().zip(theirs).enumerate() {
        let d = (a - b).abs();
        assert!(
            d <= rel * b.abs() || d <= floor,
            "{what}[{k}]: ours {a:e}, GTSAM {b:e} (|Δ| = {d:e}, relative {:e}); ours {ours:?}",
            d / b.abs()
        );
        if b.abs() >= 1e-6 * scale && b.abs() > 0.0 {
            worst = worst.max(d / b.abs());
        }
    }
    worst
}

/// Row-major entries of a matrix (to compare with a fixture's rows).
pub(crate) fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    let mut out = Vec::with_capacity(m.len());
    for r in 0..m.nrows() {
        for c in 0..m.ncols() {
            out.push(m[(r, c)]);
        }
    }
    out
}

pub(crate) fn row_major3(m: &Matrix3<f64>) -> Vec<f64> {
    row_major(&DMatrix::from_column_slice(3, 3, m.as_slice()))
}
