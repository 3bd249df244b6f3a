//! `slam deskew`: deskew a `t,x,y,z` scan under a constant body twist (architecture.md §7).
//!
//! The sensor moves as `T(t) = T(t_ref)·Exp((t − t_ref)·ξ)` with `ξ = (ω, v)`, so each point
//! maps to `Exp((t − t_ref)·ξ)·p` in the sensor frame at the reference time (the sweep's first
//! time, half-way, or its last time). By default every point's pose is computed exactly; with
//! `--segment S` a pose table with `S`-second segments is used instead (deskew's fast path,
//! within its documented bound). The CSV is read and written by `deskew::scan_csv`: the same
//! columns in the same row order, only `x, y, z` replaced; errors name the file and line.

use anyhow::{Context, Result, bail};
use deskew::scan_csv;
use deskew::{
    ConstantVelocity, DeskewConfig, DeskewError, Deskewer, Interpolation, PointTimes, Reference,
    Sampling,
};
use serde_json::{Value, json};
use slam_core::TimeDelta;
use slam_core::nalgebra::Vector6;

use crate::cli::{DeskewArgs, ReferenceTime};

/// Runs the command; returns the JSON report.
pub(crate) fn run(args: &DeskewArgs) -> Result<Value> {
    let [vx, vy, vz, wx, wy, wz] = args.twist[..] else {
        bail!("--twist needs six numbers VX VY VZ WX WY WZ, got {:?}", args.twist);
    };
    let twist = Vector6::new(wx, wy, wz, vx, vy, vz);
    let sampling = match args.segment {
        None => Sampling::PerPoint,
        Some(s) if s.is_finite() && s > 0.0 => {
            let segment = TimeDelta::try_from_secs_f64(s).context("--segment")?;
            Sampling::Table { segment }
        }
        Some(s) => bail!("--segment must be a positive number of seconds, got {s}"),
    };
    let reference = match args.reference {
        ReferenceTime::Start => Reference::Start,
        ReferenceTime::Mid => Reference::Mid,
        ReferenceTime::End => Reference::End,
    };
    let path = &args.scan;
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let scan = scan_csv::parse(&text).with_context(|| path.display().to_string())?;
    let anchor = scan.times[0];
    let model = ConstantVelocity::from_body_twist(&twist, anchor, Interpolation::Geodesic)
        .context("--twist")?;
    let deskewer = Deskewer::new(model, DeskewConfig { reference, sampling, ..Default::default() });
    let mut points = scan.points.clone();
    let report =
        deskewer.deskew_in_place(&mut points, PointTimes::Absolute(&scan.times)).map_err(|e| {
            let line = match &e {
                DeskewError::NonFiniteCoordinate { point_idx, .. }
                | DeskewError::NonFiniteTime { point_idx, .. } => {
                    scan.lines.get(*point_idx).copied()
                }
                _ => None,
            };
            let at = match line {
                Some(l) => format!("{}: line {l}", path.display()),
                None => path.display().to_string(),
            };
            anyhow::Error::new(e).context(at)
        })?;
    std::fs::write(&args.out, scan.write(&points))
        .with_context(|| format!("writing {}", args.out.display()))?;
    let max_displacement_m = scan
        .points
        .iter()
        .zip(&points)
        .map(|(p, q)| {
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max);
    eprintln!(
        "slam deskew: {} points over [{} s, {} s] into the frame at {} s; wrote {}",
        report.n_points,
        report.start,
        report.end,
        report.reference_time,
        args.out.display()
    );
    Ok(json!({
        "points": report.n_points,
        "reference_time": report.reference_time.as_secs_f64(),
        "reference_time_ns": report.reference_time.as_nanos(),
        "start": report.start.as_secs_f64(),
        "end": report.end.as_secs_f64(),
        "sampling": match sampling { Sampling::PerPoint => "exact", Sampling::Table { .. } => "table" },
        "n_segments": report.n_segments,
        "max_displacement_m": max_displacement_m,
        "twist": { "omega_rad_s": [wx, wy, wz], "v_m_s": [vx, vy, vz] },
    }))
}
