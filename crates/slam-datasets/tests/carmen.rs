//! The CARMEN reader: the shared Intel and ACES logs (message counts, every relation's times
//! found among the FLASER stamps, streaming = in-memory events), plain/gzip/bzip2 giving the
//! same records, beam geometry, every kind of bad line, and property tests (a valid line
//! round-trips, a mutated one errors without a panic).

use std::collections::HashSet;
use std::f64::consts::{FRAC_PI_2, PI};
use std::io::Write;

use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use slam_core::event::TimeOrdered;
use slam_core::{LieGroup, Se2, SensorEvent, TimeDelta, Timestamp};
use slam_datasets::carmen::{
    CarmenEvents, CarmenStamp, carmen_events_from, format_carmen_message, parse_carmen_line,
};
use slam_datasets::{
    CarmenLaser, CarmenLog, CarmenMessage, CarmenOdom, CarmenOptions, CarmenReader, Compression,
    DatasetError, LaserKind, carmen_events, open_text, read_relations,
};

fn line_of(e: &DatasetError) -> Option<usize> {
    match e {
        DatasetError::Malformed { line, .. }
        | DatasetError::NonFinite { line, .. }
        | DatasetError::OutOfOrder { line, .. } => Some(*line),
        _ => None,
    }
}

struct Expected {
    name: &'static str,
    flaser: usize,
    odom: usize,
    params: usize,
    relations: usize,
    first_stamp: &'static str,
    last_stamp: &'static str,
}

const LOGS: [Expected; 2] = [
    Expected {
        name: "intel",
        flaser: 13_631,
        odom: 26_915,
        params: 2,
        relations: 2984,
        first_stamp: "976052857.337284",
        last_stamp: "976055548.633890",
    },
    Expected {
        name: "aces",
        flaser: 7374,
        odom: 7375,
        params: 4,
        relations: 1279,
        first_stamp: "70.179699",
        last_stamp: "1435.900000",
    },
];

#[test]
fn shared_logs_parse_with_their_counts_and_relations_name_their_scans() {
    let root = match slam_testkit::dataset("carmen/intel.clf.bz2") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    for exp in &LOGS {
        let path = root.join(format!("carmen/{}.clf.bz2", exp.name));
        assert_eq!(open_text(&path).unwrap().1, Compression::Bzip2);
        let log = CarmenLog::read(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(log.lasers(LaserKind::Front).count(), exp.flaser, "{}", exp.name);
        assert_eq!(log.odometry().count(), exp.odom, "{}", exp.name);
        assert_eq!(log.params().count(), exp.params, "{}", exp.name);
        assert_eq!(log.lasers(LaserKind::Rear).count(), 0);
        assert_eq!(log.lasers(LaserKind::Robot).count(), 0);
        assert!(log.skipped.is_empty(), "{}: {:?}", exp.name, log.skipped);
        assert!(
            log.params().any(|p| p.name == "robot_frontlaser_offset" && p.value == "0.0"),
            "{}",
            exp.name
        );

        // Every FLASER has 180 beams, its laser and robot poses equal (so the laser is the
        // base), and the time span is the documented one.
        let stamps: HashSet<Timestamp> =
            log.lasers(LaserKind::Front).map(|l| l.stamp.ipc_timestamp).collect();
        assert_eq!(stamps.len(), exp.flaser, "{}: FLASER stamps are unique", exp.name);
        for l in log.lasers(LaserKind::Front) {
            assert_eq!(l.ranges_m.len(), 180);
            assert_eq!(l.laser_pose, l.robot_pose);
            assert_eq!(l.base_from_sensor(), slam_core::Se3::identity());
        }
        let events = log.events(&CarmenOptions::default());
        assert_eq!(events.len(), exp.flaser + exp.odom);
        let t0 = events.first().unwrap().time();
        let t1 = events.last().unwrap().time();
        assert_eq!(t0, Timestamp::parse_secs(exp.first_stamp).unwrap(), "{}", exp.name);
        assert_eq!(t1, Timestamp::parse_secs(exp.last_stamp).unwrap(), "{}", exp.name);
        assert!(TimeOrdered::new(events.iter().cloned().map(Ok::<_, ()>)).all(|e| e.is_ok()));

        // Relations refer to FLASER ipc_timestamps exactly.
        let rel = read_relations(&root.join(format!("carmen/{}.relations", exp.name))).unwrap();
        assert_eq!(rel.len(), exp.relations, "{}", exp.name);
        for r in &rel {
            assert!(stamps.contains(&r.t_from) && stamps.contains(&r.t_to), "line {}", r.line);
        }

        // The streaming event reader gives the same sequence as the sorted in-memory one.
        let streamed: Vec<SensorEvent> = carmen_events(&path, CarmenOptions::default())
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(streamed.len(), events.len());
        assert!(streamed == events, "{}: streamed events differ from the sorted ones", exp.name);
    }
}

#[test]
fn intel_is_out_of_time_order_and_a_narrow_window_says_where() {
    let root = match slam_testkit::dataset("carmen/intel.clf.bz2") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let path = root.join("carmen/intel.clf.bz2");
    let log = CarmenLog::read(&path).unwrap();
    let back = log
        .lasers(LaserKind::Front)
        .map(|l| l.stamp.ipc_timestamp)
        .collect::<Vec<_>>()
        .windows(2)
        .filter(|w| w[1] < w[0])
        .count();
    assert_eq!(back, 631);
    let options = CarmenOptions { reorder_window: TimeDelta::ZERO, ..CarmenOptions::default() };
    let first_err = carmen_events(&path, options).unwrap().find_map(Result::err).unwrap();
    assert!(matches!(first_err, DatasetError::OutOfOrder { .. }), "{first_err}");
    assert!(first_err.to_string().contains("intel.clf.bz2: line "), "{first_err}");
}

const SMALL: &str = "\
# message_name [message contents] ipc_timestamp ipc_hostname logger_timestamp
PARAM robot_frontlaser_offset 0.0 nohost 0
ODOM 0.000000 0.000000 -0.002458 0.000000 0.000000 0.000000 976052857.337284 nohost 0.000000
FLASER 4 1.0 2.0 81.83 3.0 0.1 0.2 0.3 0.1 0.2 0.3 976052857.337530 nohost 0.000246

SYNC tag 976052857.4 nohost 0.1
ODOM 1.000000 0.000000 0.5 0.25 0.1 0.0 976052857.5 nohost 0.2
TRUEPOS 1 2 3 4 5 6 976052857.6 nohost 0.3
";

#[test]
fn small_log_records_geometry_and_skipped_kinds() {
    let log = CarmenLog::parse(SMALL, "small.clf").unwrap();
    assert_eq!(log.records.len(), 4);
    assert_eq!(log.skipped.get("SYNC"), Some(&1));
    assert_eq!(log.skipped.get("TRUEPOS"), Some(&1));
    assert_eq!(log.records[2].line, 4);
    let laser = log.lasers(LaserKind::Front).next().unwrap();
    assert_eq!(laser.stamp.ipc_timestamp, Timestamp::from_nanos(976_052_857_337_530_000));
    assert_eq!(laser.stamp.logger_timestamp, Timestamp::from_nanos(246_000));
    // n = 4 (even): δ = π/4 from −π/2.
    assert_eq!(laser.beam_angle(0), -FRAC_PI_2);
    assert!((laser.beam_angle(2) - 0.0).abs() < 1e-15);
    let events = log.events(&CarmenOptions::default());
    assert_eq!(events.iter().filter(|e| e.kind() == "odometry").count(), 2);
    let SensorEvent::Scan(scan) = &events[1] else { panic!("{:?}", events[1]) };
    assert_eq!(scan.beams, 4);
    assert_eq!(scan.scan.len(), 3, "the 81.83 m beam is no return");
    assert_eq!(scan.max_range_m, 50.0);
    assert!(scan.scan.points.iter().all(|p| p.t == scan.scan.stamp));
    let p0 = scan.scan.points[0].p_in_sensor;
    assert!(p0.x.abs() < 1e-15 && (p0.y + 1.0).abs() < 1e-15, "beam 0 points right: {p0}");
    let p2 = scan.scan.points[2].p_in_sensor; // beam 3, at +π/4
    assert!((p2.x - 3.0 * (PI / 4.0).cos()).abs() < 1e-15);
    assert_eq!(scan.odom_from_base, Some(Se2::new(0.1, 0.2, 0.3)));
    assert_eq!(scan.base_from_sensor, slam_core::Se3::identity());
    let SensorEvent::Odometry(o) = &events[2] else { panic!() };
    assert_eq!((o.forward_m_s, o.yaw_rate_rad_s), (0.25, 0.1));
}

#[test]
fn beam_layouts_by_count() {
    for (n, step_deg, last_deg) in
        [(180, 1.0, 89.0), (181, 1.0, 90.0), (360, 0.5, 89.5), (361, 0.5, 90.0)]
    {
        let ranges = vec!["1.0"; n].join(" ");
        let line = format!("FLASER {n} {ranges} 0 0 0 0 0 0 1.0 h 1.0");
        let CarmenMessage::Laser(l) = parse_carmen_line(&line, "f", 1).unwrap() else { panic!() };
        assert!((l.angular_resolution_rad.to_degrees() - step_deg).abs() < 1e-12, "n = {n}");
        assert!((l.beam_angle(n - 1).to_degrees() - last_deg).abs() < 1e-9, "n = {n}");
    }
}

#[test]
fn laser_mounting_from_differing_poses_and_robotlaser1() {
    // Robot at (1, 0, π/2), laser 0.2 m ahead of it: laser pose (1, 0.2, π/2).
    let line = "FLASER 2 1 2 1 0.2 1.5707963267948966 1 0 1.5707963267948966 5.0 h 5.0";
    let CarmenMessage::Laser(l) = parse_carmen_line(line, "f", 1).unwrap() else { panic!() };
    let m = l.base_from_sensor();
    assert!((m.translation().x - 0.2).abs() < 1e-12 && m.translation().y.abs() < 1e-12, "{m:?}");
    assert!(m.rotation().angle_rad().abs() < 1e-12);

    let line = "ROBOTLASER1 0 -1.5 3.0 0.5 8.0 0.01 0 4 1 9 2 3 2 7 7 \
                0 0 0.1 0 0 0 0.3 0.05 0 0 0 12.5 host 2.5";
    let CarmenMessage::Laser(l) = parse_carmen_line(line, "f", 1).unwrap() else { panic!() };
    assert_eq!(l.kind, LaserKind::Robot);
    assert_eq!(
        (l.start_angle_rad, l.angular_resolution_rad, l.max_range_m),
        (-1.5, 0.5, Some(8.0))
    );
    assert_eq!(l.ranges_m, vec![1.0, 9.0, 2.0, 3.0]);
    assert_eq!(l.remissions, vec![7.0, 7.0]);
    assert_eq!(l.velocity, Some((0.3, 0.05)));
    let scan = l.to_scan_event(&CarmenOptions::default());
    assert_eq!((scan.beams, scan.scan.len(), scan.max_range_m), (4, 3, 8.0));
    let m = scan.base_from_sensor;
    assert!((m.rotation().angle_rad() - 0.1).abs() < 1e-12);
}

#[test]
fn plain_gzip_and_bzip2_read_the_same() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("slam-datasets-carmen-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plain = dir.join("small.log");
    std::fs::write(&plain, SMALL).unwrap();
    let gz = dir.join("small.anything");
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(SMALL.as_bytes()).unwrap();
    std::fs::write(&gz, e.finish().unwrap()).unwrap();
    let bz = dir.join("small.clf");
    let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::default());
    e.write_all(SMALL.as_bytes()).unwrap();
    std::fs::write(&bz, e.finish().unwrap()).unwrap();
    let expected = CarmenLog::parse(SMALL, "x").unwrap();
    for (path, c) in
        [(&plain, Compression::Plain), (&gz, Compression::Gzip), (&bz, Compression::Bzip2)]
    {
        assert_eq!(open_text(path).unwrap().1, c);
        assert_eq!(CarmenLog::read(path).unwrap(), expected, "{}", path.display());
    }
    // A corrupt compressed file is an I/O error naming it, not a panic.
    let broken = dir.join("broken.clf");
    let mut bytes = std::fs::read(&bz).unwrap();
    bytes.truncate(bytes.len() / 2);
    std::fs::write(&broken, bytes).unwrap();
    let err = CarmenLog::read(&broken).unwrap_err();
    assert!(
        matches!(err, DatasetError::Io { .. }) && err.to_string().contains("broken.clf"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_lines_are_typed_errors_naming_the_line() {
    let cases: &[(&str, &str)] = &[
        ("ODOM 0 0 0 0 0 1.0 nohost 0", "expected 10 fields"),
        ("ODOM 0 0 x 0 0 0 1.0 nohost 0", "theta"),
        ("ODOM 0 0 nan 0 0 0 1.0 nohost 0", "not finite"),
        ("ODOM 0 0 0 0 0 0 1.0.0 nohost 0", "timestamp"),
        ("FLASER 3 1 2 0 0 0 0 0 0 1.0 nohost 0", "expected 14 fields"),
        ("FLASER 2 1 2 3 0 0 0 0 0 0 1.0 nohost 0", "expected 13 fields"),
        ("FLASER 2 1 inf 0 0 0 0 0 0 1.0 nohost 0", "not finite"),
        ("FLASER x 1 2 0 0 0 0 0 0 1.0 nohost 0", "not a non-negative integer"),
        ("FLASER -2 1 2 0 0 0 0 0 0 1.0 nohost 0", "not a non-negative integer"),
        ("FLASER 0 0 0 0 0 0 0 1.0 nohost 0", "no beams"),
        ("FLASER", "expected 2 fields"),
        ("RLASER 2 1 2 0 0 0 0 0 1.0 nohost 0", "expected 13 fields"),
        ("ROBOTLASER1 0 0 3 0.5 8 0 0 2 1 2 0 0 0 0 0 0 0 0 0 0 0 1.0 h", "expected 26 fields"),
        ("ROBOTLASER1 0 0 3 0.5 8 0 0 99 1 2", "expected 109 fields"),
        ("PARAM onlyname", "expected 5 fields"),
    ];
    for (bad, needle) in cases {
        let text = format!("ODOM 0 0 0 0 0 0 1.0 nohost 0\n# c\n{bad}\n");
        let e = CarmenLog::parse(&text, "bad.clf").expect_err(bad);
        assert_eq!(line_of(&e), Some(3), "{bad}: {e}");
        let msg = e.to_string();
        assert!(msg.contains("bad.clf: line 3") && msg.contains(needle), "{bad}: {msg}");
    }
    // Bytes that are not UTF-8.
    let mut bytes = b"ODOM 0 0 0 0 0 0 1.0 nohost 0\nODOM \xff\n".to_vec();
    bytes.push(b'\n');
    let e = CarmenLog::from_reader(CarmenReader::new(&bytes[..], "bin.clf")).unwrap_err();
    assert_eq!(line_of(&e), Some(2), "{e}");
    // An unknown kind is skipped and counted, never an error.
    let log = CarmenLog::parse("NMEA-GGA 1 2 3 4.0 h 4.0\nWHATEVER\n", "u.clf").unwrap();
    assert!(log.records.is_empty());
    assert_eq!(log.skipped.values().sum::<usize>(), 2);
}

#[test]
fn streaming_reorders_within_the_window_and_errors_beyond_it() {
    let text = "\
ODOM 0 0 0 0 0 0 10.0 h 0
ODOM 0 0 0 0 0 0 11.0 h 0
ODOM 0 0 0 0 0 0 10.5 h 0
ODOM 0 0 0 0 0 0 14.0 h 0
ODOM 0 0 0 0 0 0 12.5 h 0
ODOM 0 0 0 0 0 0 11.5 h 0
";
    let stream = |window_s: i64| -> CarmenEvents<&[u8]> {
        let options = CarmenOptions {
            reorder_window: TimeDelta::from_nanos(window_s * 1_000_000_000),
            ..CarmenOptions::default()
        };
        carmen_events_from(CarmenReader::new(text.as_bytes(), "r.clf"), options)
    };
    let times: Vec<f64> = stream(5).map(|e| e.unwrap().time().as_secs_f64()).collect();
    assert_eq!(times, vec![10.0, 10.5, 11.0, 11.5, 12.5, 14.0]);
    let with_one: Vec<_> = stream(1).collect();
    // With a 1 s window, 14.0 releases 10.5, 11.0 and then 12.5; 11.5 comes after 12.5 was
    // released: an error naming line 6, and the stream goes on.
    assert_eq!(with_one.len(), 6);
    let errors: Vec<_> = with_one.iter().filter_map(|e| e.as_ref().err()).collect();
    assert_eq!(errors.len(), 1);
    assert_eq!(line_of(errors[0]), Some(6), "{}", errors[0]);
    let in_memory = CarmenLog::parse(text, "r.clf").unwrap().events(&CarmenOptions::default());
    let streamed: Vec<_> = stream(5).map(Result::unwrap).collect();
    assert_eq!(in_memory, streamed);
}

// ---------------------------------------------------------------- property tests

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(0x00ca_53e4),
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/carmen.txt",
        ))),
        ..ProptestConfig::default()
    }
}

fn stamp() -> impl Strategy<Value = CarmenStamp> {
    (0i64..4_000_000_000_000_000_000, "[a-z]{1,8}", 0i64..100_000_000_000_000).prop_map(
        |(ipc, host, logger)| CarmenStamp {
            ipc_timestamp: Timestamp::from_nanos(ipc),
            hostname: host,
            logger_timestamp: Timestamp::from_nanos(logger),
        },
    )
}

fn pose() -> impl Strategy<Value = Se2> {
    (-1e4f64..1e4, -1e4f64..1e4, -3.1f64..3.1).prop_map(|(x, y, t)| Se2::new(x, y, t))
}

fn message() -> impl Strategy<Value = CarmenMessage> {
    let odom = (pose(), -5f64..5.0, -5f64..5.0, -5f64..5.0, stamp()).prop_map(
        |(pose, tv, rv, accel, stamp)| {
            CarmenMessage::Odom(CarmenOdom {
                pose,
                tv_m_s: tv,
                rv_rad_s: rv,
                accel_m_s2: accel,
                stamp,
            })
        },
    );
    let laser = (prop::collection::vec(0f64..90.0, 1..400), pose(), pose(), stamp(), any::<bool>())
        .prop_map(|(ranges, laser_pose, robot_pose, stamp, front)| {
            let n = ranges.len();
            CarmenMessage::Laser(CarmenLaser {
                kind: if front { LaserKind::Front } else { LaserKind::Rear },
                start_angle_rad: -FRAC_PI_2,
                angular_resolution_rad: if n % 2 == 0 {
                    PI / n as f64
                } else {
                    PI / (n - 1).max(1) as f64
                },
                max_range_m: None,
                ranges_m: ranges,
                remissions: Vec::new(),
                laser_pose,
                robot_pose,
                velocity: None,
                stamp,
            })
        });
    let robot = (
        prop::collection::vec(0f64..90.0, 0..50),
        prop::collection::vec(0f64..255.0, 0..50),
        -3.2f64..0.0,
        0.001f64..0.1,
        1f64..90.0,
        pose(),
        pose(),
        (-3f64..3.0, -3f64..3.0),
        stamp(),
    )
        .prop_map(|(ranges, rem, start, res, max, lp, rp, vel, stamp)| {
            CarmenMessage::Laser(CarmenLaser {
                kind: LaserKind::Robot,
                start_angle_rad: start,
                angular_resolution_rad: res,
                max_range_m: Some(max),
                ranges_m: ranges,
                remissions: rem,
                laser_pose: lp,
                robot_pose: rp,
                velocity: Some(vel),
                stamp,
            })
        });
    prop_oneof![odom, laser, robot]
}

/// Equal up to the ulp-level change of an angle through `(cos θ, sin θ)` and back.
fn same(a: &CarmenMessage, b: &CarmenMessage) -> bool {
    fn pose_eq(a: &Se2, b: &Se2) -> bool {
        a.translation() == b.translation() && (a.angle_rad() - b.angle_rad()).abs() < 1e-14
    }
    match (a, b) {
        (CarmenMessage::Odom(x), CarmenMessage::Odom(y)) => {
            pose_eq(&x.pose, &y.pose)
                && (x.tv_m_s, x.rv_rad_s, x.accel_m_s2) == (y.tv_m_s, y.rv_rad_s, y.accel_m_s2)
                && x.stamp == y.stamp
        }
        (CarmenMessage::Laser(x), CarmenMessage::Laser(y)) => {
            x.kind == y.kind
                && x.ranges_m == y.ranges_m
                && x.remissions == y.remissions
                && x.start_angle_rad == y.start_angle_rad
                && x.angular_resolution_rad == y.angular_resolution_rad
                && x.max_range_m == y.max_range_m
                && x.velocity == y.velocity
                && pose_eq(&x.laser_pose, &y.laser_pose)
                && pose_eq(&x.robot_pose, &y.robot_pose)
                && x.stamp == y.stamp
        }
        _ => false,
    }
}

proptest! {
    #![proptest_config(config(128))]

    #[test]
    fn a_valid_line_round_trips(m in message()) {
        let line = format_carmen_message(&m).unwrap();
        let back = parse_carmen_line(&line, "p", 1).unwrap();
        prop_assert!(same(&m, &back), "{line}\n{m:?}\n{back:?}");
    }

    #[test]
    fn a_mutated_line_errors_or_parses_without_panic(
        m in message(),
        cut in 0usize..1000,
        which in 0usize..1000,
        garbage in prop_oneof![Just("nan"), Just("x"), Just(""), Just("1e999"), Just("-"), Just("0.0.0")],
    ) {
        let line = format_carmen_message(&m).unwrap();
        let fields: Vec<&str> = line.split_whitespace().collect();
        // Truncated: every strict prefix of the fields (beyond the kind) is an error.
        let keep = 1 + cut % (fields.len() - 1);
        let truncated = fields[..keep].join(" ");
        let e = parse_carmen_line(&truncated, "p", 7);
        prop_assert!(e.is_err(), "{truncated}");
        prop_assert!(e.unwrap_err().to_string().contains("p: line 7"));
        // A numeric field replaced by garbage (the host name excepted) is an error.
        let k = 1 + which % (fields.len() - 1);
        if k != fields.len() - 2 {
            let mut f = fields.clone();
            f[k] = garbage;
            let mutated = f.join(" ");
            prop_assert!(parse_carmen_line(&mutated, "p", 7).is_err(), "{mutated}");
        }
        // Arbitrary bytes never panic.
        let _ = CarmenLog::parse(&line.replace(' ', "\n"), "p");
    }
}
