//! The pipeline's bookkeeping with stub stages: keyframes and their edges, loop edges, every
//! scan's pose, the correction applied to the front end, motion guesses, bad input.

mod common;

use common::*;
use slam_core::{LieGroup, Se2, SensorEvent};
use slam_pipeline::{EdgeKind, Pipeline, PipelineConfig, PipelineError, PipelineOutput, Variant};

/// The default configuration without the covariance floors, so that edge information is
/// exactly the stub's.
fn config(variant: Variant) -> PipelineConfig {
    let mut c = PipelineConfig { variant, ..PipelineConfig::default() };
    c.graph.odometry_sigma_floor = [0.0; 3];
    c.graph.loop_sigma_floor = [0.0; 3];
    c
}

#[test]
fn the_covariance_floor_is_added_to_the_registration_covariance() {
    let mut c = config(Variant::Lloa);
    c.graph.odometry_sigma_floor = [0.1, 0.2, 0.05];
    let mut p = Pipeline::new(c, stages(FakeOdometry::new(path(4), 2))).expect("valid");
    for e in scans(4) {
        p.push(e).expect("ok");
    }
    let out = p.finish().expect("ok");
    let info = out.graph.edges()[0].information;
    // The stub's information 100·I plus the motion model's 1/σ² (σ = 0.02, 0.02, 0.01),
    // then the floor's σ² added to the covariance.
    for (i, (s, m)) in [(0.1_f64, 0.02_f64), (0.2, 0.02), (0.05, 0.01)].iter().enumerate() {
        let cov = 1.0 / (100.0 + 1.0 / (m * m)) + s * s;
        assert!((info[(i, i)] - 1.0 / cov).abs() < 1e-9, "{info}");
    }
}

fn scans(n: usize) -> Vec<SensorEvent> {
    (0..n).map(|i| scan_event(secs(0.1 * i as f64), None)).collect()
}

fn run(
    variant: Variant,
    stages: TestStages,
    events: Vec<SensorEvent>,
) -> (PipelineOutput, TestStages) {
    let mut p = Pipeline::new(config(variant), stages).expect("valid");
    for e in events {
        p.push(e).expect("event accepted");
    }
    p.finish_with_stages().expect("finishes")
}

#[test]
fn keyframes_get_odometry_edges_with_the_registration_information() {
    let poses = path(10);
    let (out, _) = run(Variant::Lloa, stages(FakeOdometry::new(poses.clone(), 3)), scans(10));
    let kfs = out.graph.keyframes();
    assert_eq!(kfs.len(), 4, "scans 0, 3, 6, 9 are keyframes");
    assert_eq!(out.summary.keyframes, 4);
    assert_eq!(out.summary.scans, 10);
    let edges = out.graph.edges();
    assert_eq!(edges.len(), 3);
    for (k, e) in edges.iter().enumerate() {
        assert_eq!(e.kind, EdgeKind::Odometry);
        assert_eq!((e.from, e.to), (k as u64, k as u64 + 1));
        assert_se2_close(&e.measured, &poses[3 * k].between(&poses[3 * k + 3]), 1e-12);
        // The stub's 100·I plus the motion model's diag(1/σ²) of the default sigmas.
        let expected = slam_core::nalgebra::Matrix3::from_diagonal(
            &slam_core::nalgebra::Vector3::new(100.0 + 2500.0, 100.0 + 2500.0, 100.0 + 10000.0),
        );
        assert!((e.information - expected).norm() < 1e-9, "{}", e.information);
    }
    // Without corrections, every scan's pose is the front end's.
    let traj = out.sensor_trajectory();
    assert_eq!(traj.len(), 10);
    for (i, (t, p)) in traj.iter().enumerate() {
        assert_eq!(*t, secs(0.1 * i as f64));
        assert_se2_close(p, &poses[i], 1e-12);
    }
}

#[test]
fn lloa_never_calls_the_back_end() {
    let mut st = stages(FakeOdometry::new(path(10), 3));
    st.loop_closer.closures.insert(3, vec![(0, Se2::identity())]);
    let (out, st) = run(Variant::Lloa, st, scans(10));
    assert_eq!(out.summary.loop_closures, 0);
    assert!(st.loop_closer.added.is_empty());
    assert!(st.optimizer.graphs.is_empty());
}

#[test]
fn loop_edges_are_added_once_and_trigger_an_optimisation_that_moves_the_front_end() {
    let poses = path(13);
    let mut st = stages(FakeOdometry::new(poses.clone(), 3));
    let z = Se2::new(0.1, -0.2, 0.05);
    // Keyframe 3 closes on 0; keyframe 4 proposes 0 twice (one kept), its neighbour 3
    // (skipped: the odometry edge holds it) and an unknown keyframe 9 (skipped).
    st.loop_closer.closures.insert(3, vec![(0, z)]);
    st.loop_closer.closures.insert(4, vec![(1, z), (1, z), (3, z), (9, z)]);
    // The "optimiser" moves keyframe 3 and 4 to known poses.
    let x3 = Se2::new(1.5, 0.5, 0.3);
    let x4 = Se2::new(2.0, 0.9, 0.4);
    st.optimizer.targets.insert(3, x3);
    st.optimizer.targets.insert(4, x4);
    let (out, st) = run(Variant::LloaPgo, st, scans(13));
    let loops: Vec<_> = out.graph.edges().iter().filter(|e| e.kind == EdgeKind::Loop).collect();
    assert_eq!(loops.len(), 2);
    assert_eq!((loops[0].from, loops[0].to), (0, 3));
    assert_eq!((loops[1].from, loops[1].to), (1, 4));
    assert_eq!(loops[0].measured, z);
    assert_eq!(out.summary.loop_closures, 2);
    assert_eq!(out.summary.closures_skipped, 3);
    assert_eq!(out.summary.optimizations, 2);
    // Graph sizes seen by the optimiser: prior + 3 odometry + 1 loop on 4 keyframes, then
    // prior + 4 odometry + 2 loops on 5.
    assert_eq!(st.optimizer.graphs, vec![(5, 4), (7, 5)]);
    // The front end was corrected so that its latest keyframe sits at the optimised pose.
    assert_eq!(st.odometry.corrections.len(), 2);
    let c0 = st.odometry.corrections[0];
    assert_se2_close(&c0.compose(&poses[9]), &x3, 1e-12);
    // The loop closer got the poses whose value changed: every keyframe the first time
    // (none was taken from the optimiser before), then the new keyframe 4 at its target but
    // not keyframe 3, which the optimiser left where it was (this stub is a batch optimiser:
    // the others are written back as the pipeline holds them, rounded, so they may appear).
    assert_eq!(st.loop_closer.updates.len(), 2);
    let ids = |u: &[(u64, Se2)]| u.iter().map(|(id, _)| *id).collect::<Vec<_>>();
    assert_eq!(ids(&st.loop_closer.updates[0]), [0, 1, 2, 3]);
    assert_se2_close(&st.loop_closer.updates[0][3].1, &x3, 1e-12);
    let second = &st.loop_closer.updates[1];
    assert!(!ids(second).contains(&3), "{:?}", ids(second));
    assert_eq!(second.last().map(|u| u.0), Some(4));
    assert_se2_close(&second[second.len() - 1].1, &x4, 1e-12);
    // Every scan: its keyframe's final pose × its odometry relative to it.
    let kfs = out.graph.keyframes();
    assert_se2_close(&kfs[3].world_from_sensor, &x3, 1e-12);
    assert_se2_close(&kfs[4].world_from_sensor, &x4, 1e-12);
    let traj = out.sensor_trajectory();
    // Scan 10 and 11 hang off keyframe 3 (scan 9)... no: keyframe 3 is scan 9, keyframe 4
    // scan 12; scans 10 and 11 are anchored at keyframe 3 with their raw relative motion.
    for i in [10, 11] {
        let expected = x3.compose(&poses[9].between(&poses[i]));
        assert_se2_close(&traj[i].1, &expected, 1e-12);
        assert_eq!(out.scans[i].keyframe, 3);
    }
    assert_se2_close(&traj[12].1, &x4, 1e-12);
    // Scans before the closures keep their keyframe's (unmoved) pose × relative motion.
    for i in 0..9 {
        assert_se2_close(&traj[i].1, &poses[i], 1e-12);
    }
}

#[test]
fn the_keyframe_added_after_a_correction_continues_from_the_optimised_pose() {
    let poses = path(13);
    let mut st = stages(FakeOdometry::new(poses.clone(), 3));
    st.loop_closer.closures.insert(2, vec![(0, Se2::identity())]);
    let x2 = Se2::new(1.0, 1.0, 0.5);
    st.optimizer.targets.insert(2, x2);
    let (out, st) = run(Variant::LloaPgo, st, scans(13));
    let kfs = out.graph.keyframes();
    // Keyframe 3 = x2 × (front-end motion from scan 6 to scan 9).
    let expected = x2.compose(&poses[6].between(&poses[9]));
    assert_se2_close(&kfs[3].world_from_sensor, &expected, 1e-12);
    // The odometry edge 2 → 3 is the raw relative motion, unchanged by the correction.
    let e = out
        .graph
        .edges()
        .iter()
        .find(|e| e.kind == EdgeKind::Odometry && e.from == 2)
        .expect("edge 2 → 3");
    assert_eq!(e.to, 3);
    assert_se2_close(&e.measured, &poses[6].between(&poses[9]), 1e-12);
    // The loop closer was given keyframe 3 at the corrected estimate.
    assert_se2_close(&st.loop_closer.added[3].1, &expected, 1e-12);
}

#[test]
fn the_loop_search_gets_the_drift_accumulated_since_the_last_closure() {
    let mut st = stages(FakeOdometry::new(path(13), 3));
    st.loop_closer.closures.insert(2, vec![(0, Se2::identity())]);
    let (_, st) = run(Variant::LloaPgo, st, scans(13));
    let u: Vec<f64> =
        st.loop_closer.uncertainties.iter().map(|m| m.as_ref().expect("given").trace()).collect();
    assert_eq!(u.len(), 5);
    assert_eq!(u[0], 0.0, "the first keyframe is the map");
    assert!(u[1] > 0.0 && u[2] > u[1], "drift grows along the chain: {u:?}");
    // After the closure at keyframe 2 it restarts.
    assert!(u[3] < u[2] && (u[3] - u[1]).abs() < 1e-9, "{u:?}");
}

#[test]
fn an_incremental_optimiser_is_updated_at_every_keyframe_with_the_graph_grown_by_its_edges() {
    let mut st = stages(FakeOdometry::new(path(13), 3));
    st.optimizer.incremental = true;
    st.loop_closer.closures.insert(2, vec![(0, Se2::identity())]);
    let (out, st) = run(Variant::LloaPgo, st, scans(13));
    assert_eq!(out.summary.keyframes, 5);
    // keyframes 1..4, each with its odometry edge (keyframe 2 with its closure too), then one
    // final iteration at the end (the stub converges at once)
    let factors: Vec<usize> = st.optimizer.graphs.iter().map(|(f, _)| *f).collect();
    assert_eq!(factors, vec![2, 4, 5, 6, 6], "prior + edges, appended: {:?}", st.optimizer.graphs);
    let variables: Vec<usize> = st.optimizer.graphs.iter().map(|(_, v)| *v).collect();
    assert_eq!(variables, vec![2, 3, 4, 5, 5]);
    assert_eq!(out.summary.optimizations, 5);
    // a batch optimiser is called only for the closure
    let mut st = stages(FakeOdometry::new(path(13), 3));
    st.loop_closer.closures.insert(2, vec![(0, Se2::identity())]);
    let (out, st) = run(Variant::LloaPgo, st, scans(13));
    assert_eq!(st.optimizer.graphs, vec![(4, 3)]);
    assert_eq!(out.summary.optimizations, 1);
}

#[test]
fn every_scan_has_a_processing_time() {
    let (out, _) = run(Variant::LloaPgo, stages(FakeOdometry::new(path(10), 3)), scans(10));
    let s = &out.summary;
    assert_eq!(s.scan_times_ms.len(), 10);
    assert!(s.scan_times_ms.iter().all(|t| t.is_finite() && *t >= 0.0));
    let (p50, max) = (s.scan_time_quantile_ms(0.5).unwrap(), s.scan_time_quantile_ms(1.0).unwrap());
    assert!(p50 <= max);
    assert_eq!(max, f64::from(s.scan_times_ms.iter().copied().fold(0.0f32, f32::max)));
}

#[test]
fn embedded_odometry_poses_give_the_motion_guess() {
    let odom: Vec<Se2> = (0..5).map(|i| Se2::new(0.3 * i as f64, 0.0, 0.1 * i as f64)).collect();
    let events: Vec<_> = (0..5).map(|i| scan_event(secs(0.1 * i as f64), Some(odom[i]))).collect();
    let (out, st) = run(Variant::Lloa, stages(FakeOdometry::new(path(5), 1)), events);
    assert_eq!(out.summary.odometry_guesses, 4);
    assert_eq!(st.odometry.guesses[0], None);
    for i in 1..5 {
        let g = st.odometry.guesses[i].expect("a guess");
        assert_se2_close(&g, &odom[i - 1].between(&odom[i]), 1e-12);
    }
}

#[test]
fn odometry_events_are_interpolated_to_the_scan_stamp_and_scans_wait_for_them() {
    // Odometry at 0.0, 0.2, 0.4, ... moving 1 m/s in x; scans at 0.05, 0.15, ... so every
    // scan sits between two readings and arrives before the later one.
    let mut events = Vec::new();
    for k in 0..10 {
        events.push(odometry_event(secs(0.2 * k as f64), Se2::new(0.2 * k as f64, 0.0, 0.0)));
        events.push(scan_event(secs(0.2 * k as f64 + 0.05), None));
        events.push(scan_event(secs(0.2 * k as f64 + 0.15), None));
    }
    let (out, st) = run(Variant::Lloa, stages(FakeOdometry::new(path(20), 1)), events);
    assert_eq!(out.summary.scans, 20);
    // Each guess is the distance between stamps at 1 m/s; the last two scans (1.85 s,
    // 1.95 s) have no reading after them (the last is at 1.8 s), so no odometry pose and no
    // guess: they are processed at the end of the stream without one.
    let guesses = &st.odometry.guesses;
    assert_eq!(guesses[0], None);
    for (i, g) in guesses.iter().enumerate().take(18).skip(1) {
        let g = g.unwrap_or_else(|| panic!("scan {i} has a guess"));
        assert_se2_close(&g, &Se2::new(0.1, 0.0, 0.0), 1e-9);
    }
    assert_eq!(guesses[18], None);
    assert_eq!(guesses[19], None);
}

#[test]
fn an_event_back_in_time_is_an_error_naming_it() {
    let mut p =
        Pipeline::new(config(Variant::Lloa), stages(FakeOdometry::new(path(3), 1))).expect("valid");
    p.push(scan_event(secs(1.0), None)).expect("first");
    let e = p.push(scan_event(secs(0.5), None)).expect_err("back in time");
    assert!(matches!(e, PipelineError::BackInTime { index: 1, kind: "scan", .. }), "{e}");
    assert!(e.to_string().contains("earlier"), "{e}");
}

#[test]
fn a_scan_without_points_is_an_error_naming_its_stamp() {
    let mut p =
        Pipeline::new(config(Variant::Lloa), stages(FakeOdometry::new(path(3), 1))).expect("valid");
    let SensorEvent::Scan(mut s) = scan_event(secs(2.0), None) else { unreachable!() };
    s.scan.points.clear();
    let e = p.push(SensorEvent::Scan(s)).expect_err("empty");
    assert!(matches!(e, PipelineError::EmptyScan { index: 0, .. }), "{e}");
    assert!(e.to_string().contains("no points"), "{e}");
}

#[test]
fn a_stream_without_scans_is_an_error_and_a_failing_stage_is_named() {
    let p =
        Pipeline::new(config(Variant::Lloa), stages(FakeOdometry::new(vec![], 1))).expect("valid");
    assert!(matches!(p.finish(), Err(PipelineError::NoScans)));
    let mut p =
        Pipeline::new(config(Variant::Lloa), stages(FakeOdometry::new(vec![], 1))).expect("valid");
    let e = p.push(scan_event(secs(0.0), None)).expect_err("the fake has no pose");
    assert!(e.to_string().contains("laser odometry"), "{e}");
}

#[test]
fn variants_whose_stages_are_not_wired_are_refused() {
    for v in [Variant::LloaPgoCbmember, Variant::LloaImupiPgoCbmember] {
        let e =
            Pipeline::new(config(v), stages(FakeOdometry::new(vec![], 1))).expect_err("not wired");
        assert!(matches!(e, PipelineError::StageNotWired { .. }), "{e}");
    }
}

#[test]
fn the_same_input_gives_the_same_output_on_any_thread() {
    let go = || {
        let mut st = stages(FakeOdometry::new(path(40), 4));
        st.loop_closer.closures.insert(5, vec![(1, Se2::new(0.1, 0.0, 0.0))]);
        st.loop_closer.closures.insert(9, vec![(2, Se2::new(0.0, 0.1, 0.0))]);
        st.optimizer.targets.insert(5, Se2::new(1.0, 2.0, 0.1));
        let mut out = run(Variant::LloaPgo, st, scans(40)).0;
        // wall times are measurements, not results
        assert_eq!(out.summary.scan_times_ms.len(), 40);
        out.summary.scan_times_ms.clear();
        out
    };
    let here = go();
    let threads: Vec<_> = (0..3).map(|_| std::thread::spawn(go)).collect();
    for t in threads {
        assert_eq!(t.join().expect("no panic"), here);
    }
}
