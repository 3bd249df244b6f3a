//! `cargo xtask bench deskew`: points per second of deskew. One measurement run; with `--json`
//! the last stdout line is one JSON object (xtask takes medians over runs).
//!
//! Sweeps: a 3-D sweep of 130 000 points (64 rings, 100 ms, clockwise, ranges 2–100 m, `[f32; 3]`
//! with `f32` time offsets, in firing order) and a planar sweep of 1 080 points (25 ms,
//! `[f32; 2]`, `f32` offsets). Every figure times the whole call — validation of the points
//! and times, the pose table (1 ms segments, reference at the sweep end) and the per-point
//! kernel — from a source buffer into an output buffer:
//!
//! * `points_per_s_cv_3d_1t`, `points_per_s_cv_2d_1t`: constant-velocity model (geodesic),
//!   one thread;
//! * `points_per_s_imu_3d_1t`: imu-preint's `ImuMotion` (200 Hz samples of a lively 6-DoF
//!   motion, GTSAM's tangent scheme), one thread; the table is built from it in every call;
//! * `points_per_s_cv_3d_all`, `points_per_s_imu_3d_all`: the same over every thread of the
//!   global rayon pool;
//! * extras: `f64` storage with absolute `Timestamp`s, in place, the exact per-point path,
//!   the table build alone, and the table's largest measured error against the exact path
//!   next to its bound (B1) at the sweep's largest range.
//!
//! Each value is from the fastest pass in about 200 ms of passes: on a shared machine a pass
//! that was preempted is slower, never faster.

use std::hint::black_box;
use std::time::Instant;

use deskew::bound::table_error_bound;
use deskew::{
    ConstantVelocity, DeskewConfig, DeskewPoint, Deskewer, Interpolation, PointTimes, Reference,
    Sampling,
};
use imu_preint::{ImuMotion, PreintegrationParams, Scheme};
use slam_core::nalgebra::{Vector3, Vector6};
use slam_core::{ImuBias, MotionModel, TimeDelta, Timestamp};
use slam_testkit::scenario::{Scenario, SinusoidScenario};

const SWEEP_3D_POINTS: usize = 130_000;
const RINGS: usize = 64;
const SWEEP_3D_S: f64 = 0.1;
const SWEEP_2D_POINTS: usize = 1080;
const SWEEP_2D_S: f64 = 0.025;
const T0_NS: i64 = 1_700_000_000_000_000_000;

/// Seconds of the fastest call of `run` within about 200 ms of calls.
fn best_s(mut run: impl FnMut()) -> f64 {
    run();
    let mut best = f64::INFINITY;
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < 0.2 {
        let t = Instant::now();
        run();
        best = best.min(t.elapsed().as_secs_f64());
    }
    best
}

/// A deterministic pseudo-random number in `[0, 1)` (splitmix64).
fn unit(i: u64) -> f64 {
    let mut z = i.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// A spinning 64-ring sweep in firing order: points (m) and time offsets (s).
fn sweep_3d() -> (Vec<[f32; 3]>, Vec<f32>) {
    let columns = SWEEP_3D_POINTS.div_ceil(RINGS);
    let mut points = Vec::with_capacity(SWEEP_3D_POINTS);
    let mut offsets = Vec::with_capacity(SWEEP_3D_POINTS);
    for i in 0..SWEEP_3D_POINTS {
        let (column, ring) = (i / RINGS, i % RINGS);
        let frac = column as f64 / columns as f64;
        let azimuth = 1.0 - std::f64::consts::TAU * frac;
        let elevation = (-25.0 + 40.0 * ring as f64 / (RINGS - 1) as f64).to_radians();
        let range = 2.0 + 98.0 * unit(i as u64);
        points.push([
            (range * elevation.cos() * azimuth.cos()) as f32,
            (range * elevation.cos() * azimuth.sin()) as f32,
            (range * elevation.sin()) as f32,
        ]);
        offsets.push((frac * SWEEP_3D_S) as f32);
    }
    (points, offsets)
}

/// A planar 270° scan of 1 080 beams.
fn sweep_2d() -> (Vec<[f32; 2]>, Vec<f32>) {
    (0..SWEEP_2D_POINTS)
        .map(|i| {
            let frac = i as f64 / SWEEP_2D_POINTS as f64;
            let bearing = (-135.0 + 270.0 * frac).to_radians();
            let range = 0.5 + 29.5 * unit(1_000_000 + i as u64);
            let p = [(range * bearing.cos()) as f32, (range * bearing.sin()) as f32];
            (p, (frac * SWEEP_2D_S) as f32)
        })
        .unzip()
}

fn config() -> DeskewConfig {
    DeskewConfig { reference: Reference::End, ..Default::default() }
}

/// Points per second of `deskew_into` (serial or parallel) of `points` with `deskewer`.
fn rate<M: MotionModel + Sync, P: DeskewPoint + Default>(
    deskewer: &Deskewer<M>,
    points: &[P],
    times: PointTimes<'_>,
    parallel: bool,
) -> f64 {
    let mut out = vec![P::default(); points.len()];
    let best = best_s(|| {
        let r = if parallel {
            deskewer.par_deskew_into(black_box(points), times, &mut out)
        } else {
            deskewer.deskew_into(black_box(points), times, &mut out)
        };
        black_box(r.expect("valid sweep"));
        black_box(&out);
    });
    points.len() as f64 / best
}

/// The largest distance between the table and the exact deskew of `points` (as `f64`).
fn table_error<M: MotionModel + Sync + Clone>(
    model: &M,
    points: &[[f32; 3]],
    times: PointTimes<'_>,
) -> f64 {
    let points: Vec<[f64; 3]> = points.iter().map(|p| p.map(f64::from)).collect();
    let mut table = vec![[0.0f64; 3]; points.len()];
    let mut exact = vec![[0.0f64; 3]; points.len()];
    let table_deskewer = Deskewer::new(model.clone(), config());
    let exact_deskewer =
        Deskewer::new(model.clone(), DeskewConfig { sampling: Sampling::PerPoint, ..config() });
    table_deskewer.par_deskew_into(&points, times, &mut table).expect("valid sweep");
    exact_deskewer.par_deskew_into(&points, times, &mut exact).expect("valid sweep");
    table
        .iter()
        .zip(&exact)
        .map(|(a, b)| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
}

fn imu_motion(start: Timestamp, end: Timestamp) -> ImuMotion {
    let scenario = SinusoidScenario::lively();
    let gravity = Vector3::new(0.0, 0.0, -9.81);
    let t0 = Timestamp::from_nanos(T0_NS - 20_000_000);
    let samples: Vec<_> =
        (0..=28).map(|k| scenario.imu_sample(t0, k as f64 * 0.005, &gravity)).collect();
    let params = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid");
    let state = scenario.nav_state(start.seconds_since(t0));
    ImuMotion::new(&params, Scheme::Tangent, &ImuBias::zero(), &state, &samples, start, end)
        .expect("samples cover the sweep")
}

fn main() {
    let json = std::env::args().any(|a| a == "--json");
    let base = Timestamp::from_nanos(T0_NS);
    let (points_3d, offsets_3d) = sweep_3d();
    let times_3d = PointTimes::OffsetsF32 { base, offsets_s: &offsets_3d };
    let (points_2d, offsets_2d) = sweep_2d();
    let times_2d = PointTimes::OffsetsF32 { base, offsets_s: &offsets_2d };
    let end = times_3d.time(SWEEP_3D_POINTS - 1).expect("a time");

    let twist = Vector6::new(0.02, -0.01, 0.5, 10.0, 0.3, 0.1);
    let cv =
        ConstantVelocity::from_body_twist(&twist, base, Interpolation::Geodesic).expect("finite");
    let cv_deskewer = Deskewer::new(cv, config());
    let imu = imu_motion(base, end);
    let imu_deskewer = Deskewer::new(imu.clone(), config());

    let points_3d_f64: Vec<[f64; 3]> = points_3d.iter().map(|p| p.map(f64::from)).collect();
    let stamps_3d: Vec<Timestamp> =
        (0..SWEEP_3D_POINTS).map(|i| times_3d.time(i).expect("a time")).collect();
    let in_place = {
        let mut work = points_3d.clone();
        let best = best_s(|| {
            work.copy_from_slice(&points_3d);
            black_box(cv_deskewer.deskew_in_place(&mut work, times_3d).expect("valid"));
        });
        // The copy is inside the timed region: this is an upper bound on the in-place cost.
        SWEEP_3D_POINTS as f64 / best
    };
    let exact_deskewer =
        Deskewer::new(cv, DeskewConfig { sampling: Sampling::PerPoint, ..config() });
    let table_build_us = {
        let best = best_s(|| {
            black_box(
                imu_deskewer
                    .table::<f32>(times_3d, TimeDelta::from_nanos(1_000_000))
                    .expect("valid"),
            );
        });
        best * 1e6
    };
    let max_range_m = points_3d
        .iter()
        .map(|p| p.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>().sqrt())
        .fold(0.0, f64::max);

    let results: Vec<(&str, f64)> = vec![
        ("points_per_s_cv_3d_1t", rate(&cv_deskewer, &points_3d, times_3d, false)),
        ("points_per_s_imu_3d_1t", rate(&imu_deskewer, &points_3d, times_3d, false)),
        ("points_per_s_cv_2d_1t", rate(&cv_deskewer, &points_2d, times_2d, false)),
        ("points_per_s_cv_3d_all", rate(&cv_deskewer, &points_3d, times_3d, true)),
        ("points_per_s_imu_3d_all", rate(&imu_deskewer, &points_3d, times_3d, true)),
        ("points_per_s_cv_2d_all", rate(&cv_deskewer, &points_2d, times_2d, true)),
        (
            "points_per_s_cv_3d_f64_1t",
            rate(&cv_deskewer, &points_3d_f64, PointTimes::Absolute(&stamps_3d), false),
        ),
        ("points_per_s_cv_3d_in_place_1t", in_place),
        ("points_per_s_cv_3d_exact_1t", rate(&exact_deskewer, &points_3d, times_3d, false)),
        ("table_build_us_imu_3d", table_build_us),
        ("max_table_error_m_cv_3d", table_error(&cv, &points_3d, times_3d)),
        ("table_error_bound_m_cv_3d", table_error_bound(&cv.motion_bounds(), 1e-3, max_range_m)),
        ("max_table_error_m_imu_3d", table_error(&imu, &points_3d, times_3d)),
    ];
    if !json {
        for (k, v) in &results {
            eprintln!("{k:>34}: {v:12.4e}");
        }
    }
    let body: Vec<String> = results.iter().map(|(k, v)| format!("\"{k}\": {v:e}")).collect();
    println!(
        "{{\"bench\": \"deskew\", \"points_3d\": {SWEEP_3D_POINTS}, \"points_2d\": {SWEEP_2D_POINTS}, \
         \"threads\": {}, {}}}",
        rayon::current_num_threads(),
        body.join(", ")
    );
}
