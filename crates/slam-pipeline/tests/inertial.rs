//! The IMU in the pipeline with stub stages: a state and a bias per keyframe once the samples
//! cover it, a tie per state, an IMU factor between consecutive states, the first state's
//! priors; scans wait for the samples over their sweep; the IMU's motion guess; bad samples.

mod common;

use common::*;
use slam_core::nalgebra::Vector3;
use slam_core::{ImuSample, SensorEvent, Timestamp};
use slam_pipeline::{Pipeline, PipelineConfig, PipelineError, Variant, bias_key, nav_key};

fn imu_at(t: Timestamp) -> SensorEvent {
    SensorEvent::Imu(ImuSample {
        t,
        accel_m_s2: Vector3::new(0.0, 0.0, 9.81),
        gyro_rad_s: Vector3::zeros(),
    })
}

/// Scans every 0.1 s from `first_scan_s`, IMU samples every 0.02 s from `first_imu_s`, in time
/// order (a sample before a scan of the same time).
fn stream(n_scans: usize, first_scan_s: f64, first_imu_s: f64) -> Vec<SensorEvent> {
    let mut events: Vec<(Timestamp, u8, SensorEvent)> = (0..n_scans)
        .map(|i| {
            let t = secs(first_scan_s + 0.1 * i as f64);
            (t, 1, scan_event(t, None))
        })
        .collect();
    let end_s = first_scan_s + 0.1 * n_scans as f64 + 0.2;
    let n_imu = ((end_s - first_imu_s) / 0.02) as usize;
    events.extend((0..n_imu).map(|k| {
        let t = secs(first_imu_s + 0.02 * k as f64);
        (t, 0, imu_at(t))
    }));
    events.sort_by_key(|(t, order, _)| (*t, *order));
    events.into_iter().map(|(_, _, e)| e).collect()
}

fn imu_config() -> PipelineConfig {
    PipelineConfig { variant: Variant::LloaImupiPgo, ..PipelineConfig::default() }
}

fn run(
    config: PipelineConfig,
    events: Vec<SensorEvent>,
) -> (slam_pipeline::PipelineOutput, TestStages) {
    let n = events.iter().filter(|e| matches!(e, SensorEvent::Scan(_))).count();
    let mut st = stages(FakeOdometry::new(path(n), 2));
    st.optimizer.incremental = true;
    let mut p = Pipeline::new(config, st).expect("valid");
    for e in events {
        p.push(e).expect("event accepted");
    }
    p.finish_with_stages().expect("finishes")
}

#[test]
fn every_keyframe_the_samples_cover_gets_a_state_a_bias_a_tie_and_an_imu_factor() {
    let (out, st) = run(imu_config(), stream(9, 0.0, 0.0));
    // keyframes at scans 0, 2, 4, 6, 8
    assert_eq!(out.summary.keyframes, 5);
    let inertial = out.inertial.as_ref().expect("an IMU variant reports its estimates");
    let ids: Vec<u64> = inertial.keyframes.iter().map(|k| k.0).collect();
    assert_eq!(ids, [0, 1, 2, 3, 4]);
    assert_eq!(inertial.samples, out.summary.imu_samples);
    // an IMU factor per consecutive pair, over exactly the keyframe intervals
    let intervals: Vec<(Timestamp, Timestamp)> =
        st.imu.intervals.iter().map(|i| (i.0, i.1)).collect();
    let stamps: Vec<Timestamp> = out.graph.keyframes().iter().map(|k| k.stamp).collect();
    assert_eq!(intervals, stamps.windows(2).map(|w| (w[0], w[1])).collect::<Vec<_>>());
    // each keyframe is also tied to the older keyframes of the local map (up to 19 before
    // its previous one): 2 ← 0; 3 ← 1, 0; 4 ← 2, 1, 0
    let local: Vec<(u64, u64)> =
        out.graph.edges().iter().filter(|e| e.to > e.from + 1).map(|e| (e.from, e.to)).collect();
    assert_eq!(local, [(0, 2), (1, 3), (0, 3), (2, 4), (1, 4), (0, 4)]);
    // the last optimisation saw: keyframe poses, states and biases; the gauge prior, the
    // odometry and local-map edges, a tie and a body-velocity factor per state, the IMU
    // factors and the first state's two priors
    let (n_factors, n_values) = *st.optimizer.graphs.last().expect("optimised");
    assert_eq!(n_values, 5 + 5 + 5);
    assert_eq!(n_factors, 1 + 4 + 6 + 5 + 5 + 4 + 2);
    // every scan after the first state has the IMU's guess; the stub moves 1 m/s along x
    assert!(out.summary.imu_guesses >= 7, "{}", out.summary.imu_guesses);
    let g = st.odometry.guesses.last().copied().flatten().expect("a guess");
    assert!((g.translation().x - 0.1).abs() < 1e-9 && g.translation().y.abs() < 1e-12, "{g:?}");
    assert_eq!((nav_key(3).id().symbol(), bias_key(3).id().symbol()), (b'v', b'b'));
}

#[test]
fn the_first_state_waits_for_samples_and_scans_wait_for_the_imu() {
    // the IMU starts at 0.25 s: keyframes 0 (0.0 s) and 1 (0.2 s) have no state, 2 (0.4 s) the first
    let (out, st) = run(imu_config(), stream(9, 0.0, 0.25));
    let inertial = out.inertial.as_ref().expect("reported");
    assert_eq!(inertial.keyframes.first().map(|k| k.0), Some(2));
    assert_eq!(st.imu.intervals.len(), 2);
    // every scan was processed, in order, none lost to waiting
    assert_eq!(out.summary.scans, 9);
    assert!(out.scans.windows(2).all(|w| w[0].stamp < w[1].stamp));
}

#[test]
fn a_variant_without_imu_counts_the_samples_and_ignores_them() {
    let config = PipelineConfig { variant: Variant::LloaPgo, ..PipelineConfig::default() };
    let (out, st) = run(config, stream(5, 0.0, 0.0));
    assert!(out.inertial.is_none());
    assert!(out.summary.imu_samples > 0);
    assert_eq!(out.summary.imu_guesses, 0);
    assert!(st.imu.intervals.is_empty() && st.imu.propagations.is_empty());
}

#[test]
fn bad_imu_samples_are_errors_naming_the_event() {
    let mut p = Pipeline::new(imu_config(), stages(FakeOdometry::new(path(3), 1))).expect("valid");
    p.push(imu_at(secs(0.1))).expect("fine");
    let e = p.push(imu_at(secs(0.1))).expect_err("not after the previous one");
    assert!(matches!(e, PipelineError::BadEvent { index: 1, .. }), "{e}");
    assert!(e.to_string().contains("does not come after"), "{e}");
    let nan = SensorEvent::Imu(ImuSample {
        t: secs(0.2),
        accel_m_s2: Vector3::new(f64::NAN, 0.0, 0.0),
        gyro_rad_s: Vector3::zeros(),
    });
    let e = p.push(nan).expect_err("non-finite");
    assert!(e.to_string().contains("non-finite IMU sample"), "{e}");
}
