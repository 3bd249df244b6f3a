//! `slam preint`: pre-integrate every row of an IMU CSV through imu-preint (architecture.md §7).
//!
//! Rows are `t,ax,ay,az,gx,gy,gz` (seconds, m/s², rad/s; an optional header line with exactly
//! these names, blank lines and `#` comments are skipped); row k is held over `t[k+1] − t[k]`,
//! the last row only closes the interval. Times are read as exact decimal nanoseconds. A row
//! that does not parse, holds a NaN or infinity, or whose time does not increase is an error
//! naming its line.
//!
//! Noise densities not given on the command line are `../shared/tools/reference/imu_gtsam.py`'s
//! defaults (EuRoC/ADIS16448-like: accelerometer 2.0e-3 m/s²/√Hz, gyroscope 1.7e-4 rad/s/√Hz,
//! integration 1.0e-4 m/s/√Hz); the values used are in the JSON's `params`, and stderr says
//! when a default was taken. Biases not given are zero.

use std::path::Path;

use anyhow::{Context, Result, bail};
use imu_preint::{PreintError, PreintegratedImu, PreintegrationParams, Scheme};
use serde_json::{Value, json};
use slam_core::nalgebra::{Matrix3, SMatrix, Vector3};
use slam_core::{ImuBias, ImuSample, LieGroup, Timestamp};

use crate::cli::{PreintArgs, Scheme as CliScheme};

/// `imu_gtsam.py`'s accelerometer noise density (m/s²/√Hz).
const DEFAULT_ACCEL_SIGMA: f64 = 2.0e-3;
/// `imu_gtsam.py`'s gyroscope noise density (rad/s/√Hz).
const DEFAULT_GYRO_SIGMA: f64 = 1.7e-4;
/// `imu_gtsam.py`'s integration noise density (m/s/√Hz).
const DEFAULT_INTEGRATION_SIGMA: f64 = 1.0e-4;

/// The column names of the CSV, in order.
const HEADER: [&str; 7] = ["t", "ax", "ay", "az", "gx", "gy", "gz"];

/// Samples and the 1-based line each came from.
struct Rows {
    samples: Vec<ImuSample>,
    lines: Vec<usize>,
}

/// Parses the CSV text; errors name the file and the line.
fn parse_csv(text: &str, path: &Path) -> Result<Rows> {
    let mut rows = Rows { samples: Vec::new(), lines: Vec::new() };
    let mut seen_data = false;
    for (index, raw) in text.lines().enumerate() {
        let line_no = index + 1;
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if !seen_data
            && fields
                .iter()
                .map(|f| f.to_ascii_lowercase())
                .eq(HEADER.iter().map(|h| h.to_string()))
        {
            seen_data = true;
            continue;
        }
        seen_data = true;
        let at = || format!("{}: line {line_no}", path.display());
        if fields.len() != 7 {
            bail!(
                "{}: expected 7 comma-separated fields t,ax,ay,az,gx,gy,gz, found {}: `{line}`",
                at(),
                fields.len()
            );
        }
        let t = Timestamp::parse_secs(fields[0])
            .with_context(|| format!("{}: column t is not a time in seconds", at()))?;
        let mut v = [0.0; 6];
        for (k, (name, text)) in HEADER[1..].iter().zip(&fields[1..]).enumerate() {
            let x: f64 = text
                .parse()
                .with_context(|| format!("{}: column {name} = `{text}` is not a number", at()))?;
            if !x.is_finite() {
                bail!("{}: column {name} = {text} is not finite", at());
            }
            v[k] = x;
        }
        if let (Some(prev), Some(prev_line)) = (rows.samples.last(), rows.lines.last())
            && t <= prev.t
        {
            bail!(
                "{}: time {t} s does not increase over line {prev_line} ({} s); sort the rows and \
                 drop duplicates",
                at(),
                prev.t
            );
        }
        rows.samples.push(ImuSample {
            t,
            accel_m_s2: Vector3::new(v[0], v[1], v[2]),
            gyro_rad_s: Vector3::new(v[3], v[4], v[5]),
        });
        rows.lines.push(line_no);
    }
    if rows.samples.len() < 2 {
        bail!(
            "{}: {} data row(s); at least two are needed (row k is integrated over t[k+1] − t[k])",
            path.display(),
            rows.samples.len()
        );
    }
    Ok(rows)
}

fn vector3(values: &Option<Vec<f64>>, what: &str) -> Result<Vector3<f64>> {
    match values.as_deref() {
        None => Ok(Vector3::zeros()),
        Some([x, y, z]) if [x, y, z].iter().all(|v| v.is_finite()) => Ok(Vector3::new(*x, *y, *z)),
        Some(other) => bail!("{what} needs three finite numbers, got {other:?}"),
    }
}

fn rows3(m: &Matrix3<f64>) -> Value {
    json!((0..3).map(|r| (0..3).map(|c| m[(r, c)]).collect::<Vec<_>>()).collect::<Vec<_>>())
}

fn rows9(m: &SMatrix<f64, 9, 9>) -> Value {
    json!((0..9).map(|r| (0..9).map(|c| m[(r, c)]).collect::<Vec<_>>()).collect::<Vec<_>>())
}

fn sigma(value: Option<f64>, default: f64, name: &str) -> f64 {
    value.unwrap_or_else(|| {
        eprintln!("slam preint: --{name} not given, using {default:e} (imu_gtsam.py's default)");
        default
    })
}

/// Runs the command; returns the JSON report.
pub(crate) fn run(args: &PreintArgs) -> Result<Value> {
    let accel_sigma = sigma(args.accel_sigma, DEFAULT_ACCEL_SIGMA, "accel-sigma");
    let gyro_sigma = sigma(args.gyro_sigma, DEFAULT_GYRO_SIGMA, "gyro-sigma");
    let integration_sigma =
        sigma(args.integration_sigma, DEFAULT_INTEGRATION_SIGMA, "integration-sigma");
    let params =
        PreintegrationParams::z_up(args.gravity, accel_sigma, gyro_sigma, integration_sigma)
            .context("pre-integration parameters")?;
    let bias = ImuBias::new(
        vector3(&args.bias_acc, "--bias-acc")?,
        vector3(&args.bias_gyro, "--bias-gyro")?,
    );
    let scheme = match args.scheme {
        CliScheme::Tangent => Scheme::Tangent,
        CliScheme::Manifold => Scheme::Manifold,
    };
    let text = std::fs::read_to_string(&args.csv)
        .with_context(|| format!("reading {}", args.csv.display()))?;
    let rows = parse_csv(&text, &args.csv)?;
    let mut pim = PreintegratedImu::new(params, scheme, bias).context("pre-integration")?;
    if let Err(e) = pim.integrate_samples(&rows.samples) {
        let line = match &e {
            PreintError::NonFiniteSample { index, .. }
            | PreintError::NonIncreasingTime { index, .. }
            | PreintError::BadTimeStep { index, .. } => rows.lines.get(*index).copied(),
            _ => None,
        };
        return Err(match line {
            Some(l) => anyhow::Error::new(e).context(format!("{}: line {l}", args.csv.display())),
            None => anyhow::Error::new(e).context(args.csv.display().to_string()),
        });
    }
    let delta = pim.delta();
    let j = pim.bias_jacobians();
    eprintln!(
        "slam preint: {} rows, {} integrations over {:.6} s ({} scheme)",
        rows.samples.len(),
        pim.n_integrations(),
        delta.delta_t_s,
        scheme.name()
    );
    Ok(json!({
        "n_integrations": pim.n_integrations(),
        "delta_t": delta.delta_t_s,
        "delta_R": rows3(delta.rotation.matrix()),
        "delta_p": delta.position.as_slice(),
        "delta_v": delta.velocity.as_slice(),
        "cov": rows9(&pim.covariance()),
        "d_R_d_bg": rows3(&j.d_r_d_bg),
        "d_p_d_ba": rows3(&j.d_p_d_ba),
        "d_p_d_bg": rows3(&j.d_p_d_bg),
        "d_v_d_ba": rows3(&j.d_v_d_ba),
        "d_v_d_bg": rows3(&j.d_v_d_bg),
        "delta_R_rotvec": delta.rotation.log().as_slice(),
        "scheme": scheme.name(),
        "rows": rows.samples.len(),
        "covariance_order": "theta, p, v",
        "bias_jacobian_convention": "dR(b+d) = dR Exp(d_R_d_bg d_g); p, v additive; frame of the first sample",
        "params": {
            "gravity": args.gravity,
            "n_gravity": [0.0, 0.0, -args.gravity],
            "accel_sigma": accel_sigma,
            "gyro_sigma": gyro_sigma,
            "integration_sigma": integration_sigma,
        },
        "bias_acc": bias.accel_m_s2.as_slice(),
        "bias_gyro": bias.gyro_rad_s.as_slice(),
    }))
}
