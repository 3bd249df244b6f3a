//! The `slam-sim` folder reader on a tiny hand-written folder (`tests/fixtures/sim-tiny`): the
//! records, the event stream (per-beam times, returns only, empty detector frames, the tie
//! order), streaming = in memory, and bad files. The round trip against the simulator itself
//! is in slam-cli's tests (this crate may not depend on slam-sim).

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use slam_core::{Measurement, SensorEvent, Timestamp};
use slam_datasets::sim_folder::{SimFolder, SimObject, SimPaths, SimRange, sim_events};
use slam_datasets::{DatasetKind, dataset_info};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sim-tiny")
}

fn ms(ms: i64) -> Timestamp {
    Timestamp::from_nanos(ms * 1_000_000)
}

#[test]
fn tiny_folder_records() {
    let f = SimFolder::read(&fixture()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(f.meta.n_beams, 4);
    assert_eq!((f.sweeps.len(), f.imu.len(), f.odometry.len(), f.detections.len()), (2, 4, 2, 2));
    assert_eq!((f.groundtruth.len(), f.sweep_truth.len()), (2, 2));
    let b = &f.sweeps[0].beams;
    assert_eq!(b[1].range, SimRange::NoReturn);
    assert_eq!(b[3].range, SimRange::Dropout);
    assert_eq!(b[2].object, SimObject::Agent(1));
    assert!(b[2].object.is_moving() && !b[0].object.is_moving());
    assert_eq!(f.detections[1].landmark, None);
    assert_eq!(f.detections[0].landmark, Some(2));
    assert!(f.odometry[1].slipping);
    assert_eq!(f.groundtruth[1].bias.gyro_rad_s.z, 0.003);
    assert_eq!(f.sweep_truth[1].t_end, ms(875));
}

#[test]
fn tiny_folder_events() {
    let f = SimFolder::read(&fixture()).unwrap();
    let events = f.events().unwrap();
    let kinds: Vec<(&str, i64)> =
        events.iter().map(|e| (e.kind(), e.time().as_nanos() / 1_000_000)).collect();
    assert_eq!(
        kinds,
        vec![
            ("imu", 0),
            ("odometry", 0),
            ("detections", 0),
            ("imu", 250),
            ("scan", 375),
            ("imu", 500),
            ("odometry", 500),
            ("detections", 500),
            ("imu", 750),
            ("scan", 875),
        ]
    );
    let streamed: Vec<_> = sim_events(&fixture()).unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(streamed, events);

    let SensorEvent::Scan(s) = &events[4] else { panic!() };
    assert_eq!((s.beams, s.scan.len(), s.max_range_m), (4, 2, 10.0));
    assert_eq!(s.scan.stamp, ms(375), "stamp = the last beam's time");
    // Beam 0 at −π (pointing back), beam 2 at 0.
    let (p0, p2) = (s.scan.points[0], s.scan.points[1]);
    assert_eq!(p0.t, ms(0));
    assert!((p0.p_in_sensor.x + 1.5).abs() < 1e-15 && p0.p_in_sensor.y.abs() < 1e-15);
    assert_eq!(p2.t, ms(250));
    assert!((p2.p_in_sensor.x - 2.0).abs() < 1e-15 && p2.p_in_sensor.y.abs() < 1e-15);
    let SensorEvent::Scan(s1) = &events[9] else { panic!() };
    let last = s1.scan.points.last().unwrap();
    let a = -PI + 2.0 * PI * 3.0 / 4.0;
    assert!((last.p_in_sensor.x - 0.5 * a.cos()).abs() < 1e-15);

    let SensorEvent::Detections(d0) = &events[2] else { panic!() };
    assert_eq!(d0.detections.len(), 2);
    let Measurement::RangeBearing { range_m, bearing_rad, covariance } =
        d0.detections[0].measurement
    else {
        panic!()
    };
    assert_eq!((range_m, bearing_rad), (4.0, 0.5));
    assert!((covariance[(0, 0)] - 0.05f64.powi(2)).abs() < 1e-18);
    assert_eq!(d0.detections[0].extent_m, Some(0.3));
    let SensorEvent::Detections(d1) = &events[7] else { panic!() };
    assert!(d1.detections.is_empty(), "frame 0.5 s saw nothing and is still an event");

    let info = dataset_info(&fixture()).unwrap();
    assert_eq!(info.kind, DatasetKind::SimFolder);
    assert_eq!((info.scans, info.odometry, info.imu, info.detections), (2, 2, 4, 2));
    assert_eq!(info.duration_s(), 0.875);
}

/// A copy of the fixture with one file replaced.
fn broken(name: &str, file: &str, text: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("slam-datasets-sim-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for entry in std::fs::read_dir(fixture()).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), dir.join(entry.file_name())).unwrap();
    }
    std::fs::write(dir.join(file), text).unwrap();
    dir
}

#[test]
fn bad_folders_are_errors_naming_file_and_line() {
    let scans = std::fs::read_to_string(fixture().join("scans.csv")).unwrap();
    let cases: Vec<(&str, &str, String, &str)> = vec![
        ("header", "scans.csv", scans.replacen("t,beam", "t,beams", 1), "scans.csv: line 1"),
        ("beam", "scans.csv", scans.replace("0.625000000,1,", "0.625000000,2,"), "line 7"),
        (
            "short",
            "scans.csv",
            scans.lines().take(7).collect::<Vec<_>>().join("\n"),
            "ends inside a sweep",
        ),
        ("kind", "scans.csv", scans.replace("2.0,m,a1", "2.0,s,a1"), "hit_kind"),
        ("object", "scans.csv", scans.replace("w3", "x3"), "object `x3`"),
        ("range", "scans.csv", scans.replace("4.0,s,w3", "-4.0,s,w3"), "negative range"),
        ("fields", "scans.csv", scans.replace("1.5,s,w0", "1.5,s"), "expected 5 comma-separated"),
        ("time", "scans.csv", scans.replace("0.625000000", "0.425000000"), "does not increase"),
        (
            "frame",
            "detections.csv",
            "t,range,bearing,diameter,landmark\n0.100000000,4.0,0.5,0.3,2\n".into(),
            "not at a detector frame",
        ),
        (
            "landmark",
            "detections.csv",
            "t,range,bearing,diameter,landmark\n0.000000000,4.0,0.5,0.3,x\n".into(),
            "landmark",
        ),
        ("meta", "meta.json", "{\"format\": \"slam-sim 1\"}".into(), "meta.json"),
        ("json", "meta.json", "{".into(), "not JSON"),
        (
            "slip",
            "odometry.csv",
            "t,x,y,yaw,v,w,slipping,true_x,true_y,true_yaw\n0.0,0,0,0,1,0,2,0,0,0\n".into(),
            "slipping",
        ),
    ];
    for (name, file, text, needle) in cases {
        let dir = broken(name, file, &text);
        let e = SimFolder::read(&dir).and_then(|f| f.events()).expect_err(name);
        let msg = e.to_string();
        assert!(msg.contains(file) && msg.contains(needle), "{name}: {msg}");
        let streamed = sim_events(&dir).map(|s| s.collect::<Result<Vec<_>, _>>());
        assert!(matches!(streamed, Err(_) | Ok(Err(_))), "{name}: the stream must fail too");
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert!(SimPaths::is_sim_folder(&fixture()));
}
