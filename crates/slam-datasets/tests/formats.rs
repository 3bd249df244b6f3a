//! The TUM, KITTI and relations readers: known files, every kind of bad line (each a typed
//! error naming its line), and property tests (write → read round trips; arbitrary text never
//! panics).

use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use slam_core::nalgebra::Vector3;
use slam_core::{LieGroup, Se3, StampedPose, Timestamp, Trajectory};
use slam_datasets::{
    DatasetError, RelationRecord, format_kitti, format_relations, format_tum, kitti_trajectory,
    parse_kitti, parse_kitti_times, parse_relations, parse_tum,
};

fn line_of(e: &DatasetError) -> Option<usize> {
    match e {
        DatasetError::Malformed { line, .. }
        | DatasetError::NonFinite { line, .. }
        | DatasetError::NonMonotonicTime { line, .. }
        | DatasetError::ZeroQuaternion { line, .. }
        | DatasetError::NotARotation { line, .. } => Some(*line),
        _ => None,
    }
}

#[test]
fn tum_reads_times_exactly_and_normalises_quaternions() {
    let text =
        "\u{feff}# header\n\n1305031102.175304 1 2 3 0 0 0 2\n\t1305031102.211214  4 5 6 0 0 1 1\n";
    let t = parse_tum(text, "x.tum").expect("parses");
    assert_eq!(t.len(), 2);
    assert_eq!(t.as_slice()[0].t, Timestamp::from_nanos(1_305_031_102_175_304_000));
    assert_eq!(t.as_slice()[0].pose.rotation().angle_rad(), 0.0);
    assert!(
        (t.as_slice()[1].pose.rotation().angle_rad() - std::f64::consts::FRAC_PI_2).abs() < 1e-15
    );
    assert_eq!(*t.as_slice()[1].pose.translation(), Vector3::new(4.0, 5.0, 6.0));
}

#[test]
fn tum_bad_lines_are_typed_errors_with_their_line() {
    let good = "0 0 0 0 0 0 0 1\n";
    let cases: &[(&str, usize, &str)] = &[
        ("0 0 0 0 0 0 1\n", 2, "expected 8"),
        ("1 0 0 0 0 0 0 1 9\n", 2, "expected 8"),
        ("1 0 x 0 0 0 0 1\n", 2, "ty"),
        ("1 0 0 nan 0 0 0 1\n", 2, "not finite"),
        ("1 0 0 inf 0 0 0 1\n", 2, "not finite"),
        ("1 0 0 0 0 0 0 0\n", 2, "zero norm"),
        ("0 0 0 0 0 0 0 1\n", 2, "does not increase"),
        ("-1 0 0 0 0 0 0 1\n", 2, "does not increase"),
        ("1.2.3 0 0 0 0 0 0 1\n", 2, "timestamp"),
    ];
    for (second, line, needle) in cases {
        let e = parse_tum(&format!("{good}{second}"), "f.tum").expect_err(second);
        assert_eq!(line_of(&e), Some(*line), "{second}: {e}");
        let msg = e.to_string();
        assert!(msg.contains("f.tum: line 2") && msg.contains(needle), "{msg}");
    }
    assert!(matches!(parse_tum("# only\n\n", "e.tum"), Err(DatasetError::Empty { .. })));
}

#[test]
fn kitti_reads_row_major_and_rejects_non_rotations() {
    let text = "1 0 0 1.5 0 1 0 -2 0 0 1 3\n0 -1 0 0 1 0 0 0 0 0 1 0\n";
    let poses = parse_kitti(text, "k.txt").expect("parses");
    assert_eq!(*poses[0].translation(), Vector3::new(1.5, -2.0, 3.0));
    assert!((poses[1].rotation().matrix()[(1, 0)] - 1.0).abs() < 1e-15);
    // Seven printed digits are fine (projected), a shear is not.
    parse_kitti("1.000001 0 0 0 0 1 0 0 0 0 0.9999995 0\n", "k").expect("within tolerance");
    let e = parse_kitti("1 0 0 0\n", "k").unwrap_err();
    assert_eq!(line_of(&e), Some(1));
    let e = parse_kitti("1 0 0 0 0 1 0 0 0 0 1 0\n1 0.1 0 0 0 1 0 0 0 0 1 0\n", "k").unwrap_err();
    assert!(matches!(e, DatasetError::NotARotation { line: 2, .. }), "{e}");
    let e = parse_kitti("-1 0 0 0 0 -1 0 0 0 0 -1 0\n", "k").unwrap_err();
    assert!(matches!(e, DatasetError::NotARotation { line: 1, .. }), "{e}");
    let e = parse_kitti("1 0 0 NaN 0 1 0 0 0 0 1 0\n", "k").unwrap_err();
    assert!(matches!(e, DatasetError::NonFinite { line: 1, field: 4, .. }), "{e}");
}

#[test]
fn kitti_frames_are_stamped_by_index_or_times_file() {
    let poses = parse_kitti("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n", "k").unwrap();
    let t = kitti_trajectory(&poses, None, "k").unwrap();
    assert_eq!(t.as_slice()[1].t, Timestamp::from_nanos(1_000_000_000));
    let times = parse_kitti_times("0.000000e+00\n1.036224e-01\n", "times.txt").unwrap();
    let t = kitti_trajectory(&poses, Some(&times), "k").unwrap();
    assert_eq!(t.as_slice()[1].t, Timestamp::from_nanos(103_622_400));
    assert!(matches!(
        kitti_trajectory(&poses, Some(&times[..1]), "k"),
        Err(DatasetError::LengthMismatch { expected: 2, got: 1, .. })
    ));
    assert!(matches!(
        parse_kitti_times("0.1\n0.1\n", "times.txt"),
        Err(DatasetError::NonMonotonicTime { line: 2, .. })
    ));
}

#[test]
fn relations_read_the_carmen_convention() {
    let text = "976052905.167303 976052911.885496 -0.056990 -0.128430 0.000000 0.000000 0.000000 -1.682210\n";
    let r = parse_relations(text, "intel.relations").unwrap();
    assert_eq!(r[0].line, 1);
    assert_eq!(r[0].t_from, Timestamp::from_nanos(976_052_905_167_303_000));
    assert_eq!(*r[0].from_from_to.translation(), Vector3::new(-0.05699, -0.12843, 0.0));
    assert!((r[0].from_from_to.rotation().log().z + 1.68221).abs() < 1e-15);
    let e = parse_relations("1 2 0 0 0 0 0\n", "r").unwrap_err();
    assert_eq!(line_of(&e), Some(1));
}

#[test]
fn the_shipped_relations_files_parse() {
    let root = std::env::var_os("SLAM_DATA").map(std::path::PathBuf::from).unwrap_or_else(|| {
        std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/datasets"))
    });
    let path = root.join("carmen/intel.relations");
    if !path.exists() {
        eprintln!("skipped: {} is absent (set SLAM_DATA)", path.display());
        return;
    }
    let r = slam_datasets::read_relations(&path).unwrap();
    assert_eq!(r.len(), 2984);
    let aces = slam_datasets::read_relations(&root.join("carmen/aces.relations")).unwrap();
    assert_eq!(aces.len(), 1279);
}

fn pose3() -> impl Strategy<Value = Se3> {
    slam_testkit::strategies::se3(100.0)
}

/// A fixed seed, and failures recorded in `tests/proptest-regressions/` (to be committed).
fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(0x5eed_e7a1),
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/formats.txt",
        ))),
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config(64))]

    #[test]
    fn tum_round_trips(poses in prop::collection::vec(pose3(), 1..20), start in -1_000_000_000_000i64..1_000_000_000_000, steps in prop::collection::vec(1i64..10_000_000_000, 20)) {
        let mut t = start;
        let stamped: Vec<_> = poses.iter().zip(&steps).map(|(p, dt)| { t += dt; StampedPose { t: Timestamp::from_nanos(t), pose: *p } }).collect();
        let traj = Trajectory::from_poses(stamped).unwrap();
        let back = parse_tum(&format_tum(&traj), "rt").unwrap();
        prop_assert_eq!(back.len(), traj.len());
        for (a, b) in back.iter().zip(traj.iter()) {
            prop_assert_eq!(a.t, b.t);
            prop_assert_eq!(a.pose.translation(), b.pose.translation());
            prop_assert!(a.pose.between(&b.pose).rotation().angle_rad() < 1e-14);
        }
    }

    #[test]
    fn kitti_round_trips(poses in prop::collection::vec(pose3(), 1..20)) {
        let back = parse_kitti(&format_kitti(&poses), "rt").unwrap();
        prop_assert_eq!(back.len(), poses.len());
        for (a, b) in back.iter().zip(&poses) {
            prop_assert_eq!(a.translation(), b.translation());
            prop_assert!(a.between(b).rotation().angle_rad() < 1e-14);
        }
    }

    #[test]
    fn relations_round_trip(x in -50.0..50.0f64, y in -50.0..50.0f64, z in -5.0..5.0f64, roll in -3.1..3.1f64, pitch in -1.5..1.5f64, yaw in -3.1..3.1f64, t in 0i64..2_000_000_000_000_000_000) {
        use slam_core::So3;
        let rot = So3::rz(yaw).compose(&So3::ry(pitch)).compose(&So3::rx(roll));
        let rec = RelationRecord { line: 1, t_from: Timestamp::from_nanos(t), t_to: Timestamp::from_nanos(t + 7), from_from_to: Se3::new(rot, Vector3::new(x, y, z)) };
        let back = parse_relations(&format_relations(&[rec]), "rt").unwrap();
        prop_assert_eq!(back[0].t_from, rec.t_from);
        prop_assert_eq!(back[0].t_to, rec.t_to);
        prop_assert_eq!(back[0].from_from_to.translation(), rec.from_from_to.translation());
        prop_assert!(back[0].from_from_to.between(&rec.from_from_to).rotation().angle_rad() < 1e-12);
    }

    #[test]
    fn arbitrary_text_never_panics(text in "[0-9a-z .eE+#\\-\n\t]{0,300}") {
        let _ = parse_tum(&text, "p");
        let _ = parse_kitti(&text, "p");
        let _ = parse_relations(&text, "p");
        let _ = parse_kitti_times(&text, "p");
    }

    #[test]
    fn numeric_lines_never_panic(values in prop::collection::vec(prop_oneof![(-1e12..1e12f64).prop_map(|v| v.to_string()), Just("nan".to_owned()), Just("-inf".to_owned()), Just("0".to_owned())], 0..30)) {
        let line = values.join(" ");
        let text = format!("{line}\n{line}\n");
        if let Err(e) = parse_tum(&text, "p") { prop_assert!(!e.to_string().is_empty()); }
        if let Err(e) = parse_kitti(&text, "p") { prop_assert!(!e.to_string().is_empty()); }
        if let Err(e) = parse_relations(&text, "p") { prop_assert!(!e.to_string().is_empty()); }
    }
}
