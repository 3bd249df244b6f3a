//! Victoria Park, MR.CLAM and the IMU CSV: every shared file parsed with its row counts, the
//! event streams (streaming = in memory, time-ordered, dead reckoning by the documented models),
//! facts of the data the conventions must reproduce (MR.CLAM's 11/17 swap), and bad rows.

use std::f64::consts::FRAC_PI_2;

use slam_core::event::TimeOrdered;
use slam_core::{LieGroup, Measurement, Se2, SensorEvent, TimeDelta, Timestamp};
use slam_datasets::DatasetError;
use slam_datasets::frames::DeadReckoning;
use slam_datasets::imu_csv::{ImuCsvReader, imu_csv_events, parse_imu_csv, read_imu_csv};
use slam_datasets::mrclam::{
    MrClam, MrClamOptions, mrclam_events, mrclam_measurements_from, mrclam_odometry_from,
};
use slam_datasets::victoria_park::{
    AckermannVehicle, VictoriaPark, VictoriaParkOptions, VpSensor, victoria_park_events,
    vp_inputs_from, vp_sensors_from, vp_trees_from,
};

fn ordered(events: &[SensorEvent]) -> bool {
    TimeOrdered::new(events.iter().cloned().map(Ok::<_, ()>)).all(|e| e.is_ok())
}

#[test]
fn victoria_park_files_and_events() {
    let root = match slam_testkit::dataset("victoria-park/inputs.dat") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let dir = root.join("victoria-park");
    let vp = VictoriaPark::read(&dir).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(vp.inputs.len(), 61_945);
    assert_eq!(vp.trees.len(), 52_974);
    assert_eq!(vp.frames(), 7230);
    assert_eq!(vp.gps.len(), 4466);
    assert_eq!(vp.sensors.len(), 69_941);
    let count = |s: VpSensor| vp.sensors.iter().filter(|e| e.sensor == s).count();
    assert_eq!(
        (count(VpSensor::Gps), count(VpSensor::Odometry), count(VpSensor::Laser)),
        (948, 61_763, 7230)
    );
    assert_eq!(vp.inputs[0].t, Timestamp::parse_secs("0.973").unwrap());

    let options = VictoriaParkOptions::default();
    let events = vp.events(&options).unwrap();
    assert_eq!(events.len(), 61_945 + 7230 + 4466);
    assert!(ordered(&events));
    let streamed: Vec<_> =
        victoria_park_events(&dir, options).unwrap().collect::<Result<_, _>>().unwrap();
    assert!(streamed == events, "streamed events differ from the sorted ones");

    // Detections: bearing turned to the vehicle frame, the laser's offset, the diameter.
    let SensorEvent::Detections(first) = events.iter().find(|e| e.kind() == "detections").unwrap()
    else {
        unreachable!()
    };
    assert_eq!(first.detections.len(), 8, "the first frame (t = 0.852) has eight trees");
    let Measurement::RangeBearing { range_m, bearing_rad, .. } = first.detections[0].measurement
    else {
        panic!()
    };
    assert_eq!(range_m, 20.46202);
    assert!((bearing_rad - (0.88575 - FRAC_PI_2)).abs() < 1e-15);
    assert_eq!(first.detections[0].extent_m, Some(0.35404));
    assert_eq!(first.base_from_sensor.translation().x, 3.78);

    // The path length dead-reckoned from the inputs: about 4.1 km (shared README).
    let mut length = 0.0;
    let mut prev: Option<Se2> = None;
    for e in &events {
        if let SensorEvent::Odometry(o) = e {
            if let Some(p) = prev {
                length += (o.odom_from_base.translation() - p.translation()).norm();
            }
            prev = Some(o.odom_from_base);
        }
    }
    assert!((4000.0..4200.0).contains(&length), "path length {length} m");
}

#[test]
fn ackermann_model_turns_at_the_documented_rate() {
    let car = AckermannVehicle::default();
    let (v, steer) = (2.0f64, 0.1f64);
    let vc = v / (1.0 - steer.tan() * 0.76 / 2.83);
    assert_eq!(car.centre_speed(v, steer), vc);
    assert_eq!(car.yaw_rate(v, steer), vc * steer.tan() / 2.83);
    // Two readings 1 s apart: the pose after the first is the exact arc of its twist.
    let text = "0.0 2.0 0.1\n1.0 0.0 0.0\n";
    let events =
        VictoriaPark::parse(text, "", "").unwrap().events(&VictoriaParkOptions::default()).unwrap();
    let SensorEvent::Odometry(second) = &events[1] else { panic!() };
    let w = car.yaw_rate(v, steer);
    let r = vc / w;
    let expect = Se2::new(r * w.sin(), r * (1.0 - w.cos()), w);
    assert!((second.odom_from_base.translation() - expect.translation()).norm() < 1e-12);
    assert!((second.odom_from_base.angle_rad() - w).abs() < 1e-12);
}

#[test]
fn victoria_park_bad_rows() {
    let cases: &[(&str, &str)] = &[
        ("1.0 2.0\n", "expected 3"),
        ("1.0 x 0.0\n", "field 2 (v)"),
        ("1.0 nan 0.0\n", "not finite"),
        ("0.5 1.0 0.0\n", "does not increase"),
    ];
    for (bad, needle) in cases {
        let text = format!("1.0 0 0\n{bad}");
        let e = vp_inputs_from(text.as_bytes(), "inputs.dat")
            .collect::<Result<Vec<_>, _>>()
            .expect_err(bad);
        let msg = e.to_string();
        assert!(msg.contains("inputs.dat: line 2") && msg.contains(needle), "{bad}: {msg}");
    }
    let e = vp_trees_from("1.0 -2 1.5 0.2\n".as_bytes(), "m.dat").next().unwrap().unwrap_err();
    assert!(e.to_string().contains("m.dat: line 1") && e.to_string().contains("negative"), "{e}");
    let e = vp_sensors_from("1.0 4 1\n".as_bytes(), "s.txt").next().unwrap().unwrap_err();
    assert!(e.to_string().contains("sensor 4"), "{e}");
    let e = vp_sensors_from("1.0 3 1.5\n".as_bytes(), "s.txt").next().unwrap().unwrap_err();
    assert!(e.to_string().contains("1-based integer"), "{e}");
    // Equal times are one frame, not an error.
    let rows: Vec<_> =
        vp_trees_from("1.0 2 1.5 0.2\n1.0 3 1.6 0.2\n".as_bytes(), "m.dat").collect();
    assert!(rows.iter().all(Result::is_ok));
}

#[test]
fn mrclam_files_events_and_the_11_17_swap() {
    let root = match slam_testkit::dataset("mrclam/Barcodes.dat") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let dir = root.join("mrclam");
    let options = MrClamOptions::default();
    let data = MrClam::read(&dir, &options).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(data.barcodes.len(), 20);
    assert_eq!(data.landmarks.len(), 15);
    assert_eq!(data.barcodes[&6], 72);
    assert_eq!(data.subject_of(90), Some(16));
    let counts: Vec<_> = data
        .robots
        .iter()
        .map(|r| (r.id, r.odometry.len(), r.measurements.len(), r.groundtruth.len()))
        .collect();
    assert_eq!(
        counts,
        vec![(1, 75_000, 5723, 75_000), (2, 75_000, 6699, 75_000), (3, 75_000, 8742, 75_000)]
    );
    for robot in &data.robots {
        // Odometry and ground truth on the 50 Hz grid, whatever the printed rounding.
        let last = robot.odometry.last().unwrap();
        assert_eq!(last.t, Timestamp::from_nanos(74_999 * 20_000_000));
        assert_eq!(last.t_printed, Timestamp::from_nanos(1_500_000_000_000));
        let gt = robot.groundtruth_trajectory().unwrap();
        assert_eq!(gt.len(), 75_000);

        let events = robot.events(&options).unwrap();
        assert_eq!(events.len(), 75_000 + robot.frames());
        assert!(ordered(&events));
        let streamed: Vec<_> =
            mrclam_events(&dir, robot.id, options).unwrap().collect::<Result<_, _>>().unwrap();
        assert!(streamed == events, "robot {}: streamed events differ", robot.id);

        // Measurements of landmarks 11 and 17, put in the world with the Vicon pose, land on
        // the surveyed position only once the swap is undone (shared README).
        for (subject, fixed) in [(11u32, true), (17, true), (11, false), (17, false)] {
            let barcode = data.barcodes[&subject];
            let lm = data.landmark(subject, fixed).unwrap();
            let mut errors: Vec<f64> = robot
                .measurements
                .iter()
                .filter(|m| m.barcode == barcode)
                .map(|m| {
                    let k = ((m.t.as_nanos() + 10_000_000) / 20_000_000) as usize;
                    let pose = robot.groundtruth[k.min(74_999)].pose;
                    let p = pose.transform_point(&slam_core::nalgebra::Point2::new(
                        m.range_m * m.bearing_rad.cos(),
                        m.range_m * m.bearing_rad.sin(),
                    ));
                    ((p.x - lm.x_m).powi(2) + (p.y - lm.y_m).powi(2)).sqrt()
                })
                .collect();
            errors.sort_by(f64::total_cmp);
            let median = errors[errors.len() / 2];
            if fixed {
                assert!(median < 0.3, "robot {} landmark {subject}: median {median} m", robot.id);
            } else {
                assert!(
                    median > 1.0,
                    "robot {} landmark {subject} unswapped: {median} m",
                    robot.id
                );
            }
        }
    }
}

#[test]
fn mrclam_unicycle_and_bad_rows() {
    // v = 1 m/s, ω = 0.5 rad/s for 0.02 s each: the pose after k rows is the arc of k·0.02 s.
    let text: String = (0..11).map(|k| format!("{} 1 0.5\n", k as f64 * 0.02)).collect();
    let rows: Vec<_> =
        mrclam_odometry_from(text.as_bytes(), "o.dat", Some(TimeDelta::from_nanos(20_000_000)))
            .collect::<Result<_, _>>()
            .unwrap();
    let mut dr = DeadReckoning::new();
    let last = rows.iter().map(|o| dr.step(o.t, o.v_m_s, o.omega_rad_s)).last().unwrap();
    let expect = Se2::exp(&slam_core::nalgebra::Vector3::new(0.2, 0.0, 0.1));
    assert!((last.odom_from_base.translation() - expect.translation()).norm() < 1e-14);
    assert_eq!(last.t, Timestamp::from_nanos(200_000_000));

    // A row off its 50 Hz slot, a bad barcode, a negative range.
    let e = mrclam_odometry_from(
        "0 0 0\n0.02 0 0\n0.2 0 0\n".as_bytes(),
        "o.dat",
        Some(TimeDelta::from_nanos(20_000_000)),
    )
    .collect::<Result<Vec<_>, _>>()
    .unwrap_err();
    assert!(e.to_string().contains("o.dat: line 3") && e.to_string().contains("slot"), "{e}");
    let e = mrclam_measurements_from("1.0 7.5 2 0.1\n".as_bytes(), "m.dat")
        .next()
        .unwrap()
        .unwrap_err();
    assert!(e.to_string().contains("barcode 7.5"), "{e}");
    let e =
        mrclam_measurements_from("1.0 7 -2 0.1\n".as_bytes(), "m.dat").next().unwrap().unwrap_err();
    assert!(e.to_string().contains("m.dat: line 1") && e.to_string().contains("negative"), "{e}");
    let e = mrclam_measurements_from("1.0 7 2\n".as_bytes(), "m.dat").next().unwrap().unwrap_err();
    assert!(e.to_string().contains("expected 4"), "{e}");
}

#[test]
fn imu_csv_shared_file_and_bad_rows() {
    let root = match slam_testkit::dataset("imu/imu_seed0_10s.csv") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let path = root.join("imu/imu_seed0_10s.csv");
    let rows = read_imu_csv(&path).unwrap();
    assert_eq!(rows.len(), 2001);
    assert_eq!(rows[0].line, 2);
    assert_eq!(rows[1].sample.t, Timestamp::from_nanos(5_000_000));
    assert_eq!(rows[2000].sample.t, Timestamp::from_nanos(10_000_000_000));
    assert_eq!(rows[0].sample.accel_m_s2.z, 9.787_568_710_109_632);
    assert_eq!(imu_csv_events(&path).unwrap().count(), 2001);

    let cases: &[(&str, &str)] = &[
        ("1,0,0,0,0,0\n", "expected 7 comma-separated"),
        ("1,0,0,x,0,0,0\n", "field 4 (az)"),
        ("1,0,0,0,0,inf,0\n", "not finite"),
        ("0,0,0,0,0,0,0\n", "does not increase"),
        ("t,ax,ay,az,gx,gy,gz\n", "timestamp"),
    ];
    for (bad, needle) in cases {
        let text = format!("T,AX,AY,AZ,GX,GY,GZ\n# c\n0,0,0,9.8,0,0,0\n{bad}");
        let e = parse_imu_csv(&text, "imu.csv").expect_err(bad);
        let msg = e.to_string();
        assert!(msg.contains("imu.csv: line 4") && msg.contains(needle), "{bad}: {msg}");
    }
    assert!(matches!(
        parse_imu_csv("t,ax,ay,az,gx,gy,gz\n", "e.csv"),
        Err(DatasetError::Empty { .. })
    ));
    assert_eq!(ImuCsvReader::new(" 0 , 1,2,3,4,5,6\n".as_bytes(), "s").count(), 1);
}

// ---------------------------------------------------------------- property tests

mod properties {
    use proptest::prelude::*;
    use proptest::test_runner::{FileFailurePersistence, RngSeed};
    use slam_core::Timestamp;
    use slam_datasets::imu_csv::parse_imu_csv;
    use slam_datasets::mrclam::{mrclam_measurements_from, mrclam_odometry_from};
    use slam_datasets::sim_folder::{SimSweepReader, sim_detections_from, sim_odometry_from};
    use slam_datasets::victoria_park::{
        vp_gps_from, vp_inputs_from, vp_sensors_from, vp_trees_from,
    };

    fn config(cases: u32) -> ProptestConfig {
        ProptestConfig {
            cases,
            rng_seed: RngSeed::Fixed(0x1a4d_3a2c),
            failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
                "tests/proptest-regressions/landmarks.txt",
            ))),
            ..ProptestConfig::default()
        }
    }

    fn rows() -> impl Strategy<Value = Vec<(i64, [f64; 6])>> {
        prop::collection::vec((1i64..1_000_000_000, prop::array::uniform6(-1e3f64..1e3)), 1..30)
    }

    /// Every reader of this crate's row formats, on the same text.
    fn read_all(text: &str) {
        let b = text.as_bytes();
        let _ = parse_imu_csv(text, "p");
        let _ = slam_datasets::CarmenLog::parse(text, "p");
        let _ = slam_datasets::sim_folder::SimMeta::parse(text, "p");
        let _ = vp_inputs_from(b, "p").count();
        let _ = vp_trees_from(b, "p").count();
        let _ = vp_gps_from(b, "p").count();
        let _ = vp_sensors_from(b, "p").count();
        let _ = mrclam_odometry_from(b, "p", Some(slam_core::TimeDelta::from_nanos(20_000_000)))
            .count();
        let _ = mrclam_measurements_from(b, "p").count();
        let _ = sim_odometry_from(b, "p").count();
        let _ = sim_detections_from(b, "p").count();
        let _ =
            SimSweepReader::new(std::io::Cursor::new(text.to_owned().into_bytes()), "p", 3).count();
    }

    proptest! {
        #![proptest_config(config(64))]

        #[test]
        fn imu_rows_round_trip(rows in rows()) {
            let mut t = 0i64;
            let mut text = String::from("t,ax,ay,az,gx,gy,gz\n");
            let mut expected = Vec::new();
            for (dt, v) in &rows {
                t += dt;
                let ts = Timestamp::from_nanos(t);
                text.push_str(&format!("{ts},{},{},{},{},{},{}\n", v[0], v[1], v[2], v[3], v[4], v[5]));
                expected.push((ts, *v));
            }
            let back = parse_imu_csv(&text, "p").unwrap();
            prop_assert_eq!(back.len(), expected.len());
            for (r, (t, v)) in back.iter().zip(&expected) {
                prop_assert_eq!(r.sample.t, *t);
                prop_assert_eq!(r.sample.accel_m_s2.as_slice(), &v[..3]);
                prop_assert_eq!(r.sample.gyro_rad_s.as_slice(), &v[3..]);
            }
        }

        #[test]
        fn a_mutated_row_errors_naming_its_line(
            rows in rows(),
            which in 0usize..1000,
            field in 0usize..7,
            garbage in prop_oneof![Just("nan"), Just("x"), Just(""), Just("1e999"), Just("-inf"), Just("1..2")],
        ) {
            let mut t = 0i64;
            let mut lines: Vec<String> = rows.iter().map(|(dt, v)| {
                t += dt;
                format!("{},{},{},{},{},{},{}", Timestamp::from_nanos(t), v[0], v[1], v[2], v[3], v[4], v[5])
            }).collect();
            let k = which % lines.len();
            let mut f: Vec<String> = lines[k].split(',').map(str::to_owned).collect();
            f[field] = garbage.to_owned();
            lines[k] = f.join(",");
            let text = lines.join("\n");
            let e = parse_imu_csv(&text, "p").unwrap_err();
            prop_assert!(e.to_string().contains(&format!("p: line {}", k + 1)), "{}", e);
        }

        #[test]
        fn arbitrary_text_never_panics(text in "[0-9a-z.,\\- \\n\\t#%]{0,300}") {
            read_all(&text);
        }
    }
}
