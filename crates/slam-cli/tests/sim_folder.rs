//! Round trip: a folder written by slam-sim, read back by slam-datasets, gives the simulator's
//! own measurements: every scan point (its time, position and what it hit), IMU sample,
//! odometry reading and detection; and `slam dataset info` on a `slam sim` folder reports the
//! counts `slam sim` printed. (Here because slam-datasets may not depend on slam-sim.)

use std::collections::BTreeMap;
use std::process::Command;

use serde_json::Value;
use slam_core::{Measurement, SensorEvent};
use slam_datasets::sim_folder::{SimFolder, SimObject, SimRange, sim_events};
use slam_sim::{Hit, Return, Scenario, SimConfig, Simulation};

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("slam-cli-simfolder-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn a_simulated_folder_reads_back_as_the_simulators_measurements() {
    let config = SimConfig { duration_s: 1.5, ..SimConfig::new(Scenario::Crowd, 11) };
    let sim = Simulation::new(config).unwrap();
    let dir = temp_dir("crowd");
    let summary = sim.write_to(&dir).unwrap();
    let folder = SimFolder::read(&dir).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(folder.sweeps.len(), summary.scans);
    assert_eq!(folder.sweeps.iter().map(|s| s.beams.len()).sum::<usize>(), summary.beams);
    assert_eq!(folder.imu.len(), summary.imu_samples);
    assert_eq!(folder.odometry.len(), summary.odometry_samples);
    assert_eq!(folder.detections.len(), summary.detections);

    // Beams: time, range (or no return / dropout) and the static/moving label, exactly.
    let mut moving = 0;
    for (k, sweep) in folder.sweeps.iter().enumerate() {
        let truth = sim.sweep(k).unwrap();
        assert_eq!(sweep.beams.len(), truth.beams.len());
        for (b, t) in sweep.beams.iter().zip(&truth.beams) {
            assert_eq!(b.t, t.t);
            match (b.range, t.measured) {
                (SimRange::Return(r), Return::Range(s)) => assert_eq!(r, s),
                (SimRange::NoReturn, Return::NoReturn) | (SimRange::Dropout, Return::Dropout) => {}
                other => panic!("sweep {k} beam {}: {other:?}", b.beam),
            }
            let same = match (b.object, t.hit) {
                (SimObject::Nothing, Hit::Nothing) => true,
                (SimObject::Segment(i), Hit::Segment(j))
                | (SimObject::Landmark(i), Hit::Landmark(j))
                | (SimObject::Agent(i), Hit::Agent(j)) => i == j,
                _ => false,
            };
            assert!(same, "sweep {k} beam {}: {:?} vs {:?}", b.beam, b.object, t.hit);
            moving += usize::from(b.object.is_moving());
        }
    }
    assert!(moving > 0, "the crowd scenario has returns from people");

    // Scan events: the returns at their own times and bearings.
    let events = folder.events().unwrap();
    let scans: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            SensorEvent::Scan(s) => Some(s),
            _ => None,
        })
        .collect();
    assert_eq!(scans.len(), summary.scans);
    for (k, scan) in scans.iter().enumerate() {
        let truth = sim.sweep(k).unwrap();
        let returns: Vec<_> = truth
            .beams
            .iter()
            .filter_map(|b| match b.measured {
                Return::Range(r) => Some((b.t, r, b.bearing_rad)),
                _ => None,
            })
            .collect();
        assert_eq!(scan.scan.len(), returns.len());
        assert_eq!(scan.beams, truth.beams.len());
        assert_eq!(scan.scan.stamp, truth.beams.last().unwrap().t);
        for (p, (t, r, bearing)) in scan.scan.points.iter().zip(returns) {
            assert_eq!(p.t, t);
            let (x, y) = (r * bearing.cos(), r * bearing.sin());
            assert!((p.p_in_sensor.x - x).abs() < 1e-12 && (p.p_in_sensor.y - y).abs() < 1e-12);
        }
    }

    // IMU and odometry, exactly (times to the nanosecond, shortest round-trip floats).
    let imu: Vec<_> = folder.imu.iter().map(|r| r.sample).collect();
    assert_eq!(imu, sim.imu().samples);
    for (read, truth) in folder.odometry.iter().zip(sim.odometry()) {
        let (a, b) = (read.odometry, truth.odometry);
        assert_eq!((a.t, a.forward_m_s, a.yaw_rate_rad_s), (b.t, b.forward_m_s, b.yaw_rate_rad_s));
        assert_eq!(a.odom_from_base.translation(), b.odom_from_base.translation());
        assert!((a.odom_from_base.angle_rad() - b.odom_from_base.angle_rad()).abs() < 1e-15);
        assert_eq!(read.slipping, truth.slipping);
    }

    // Detections, frame by frame, empty frames included.
    let mut by_time: BTreeMap<_, Vec<_>> = BTreeMap::new();
    for d in sim.detections().unwrap() {
        by_time.entry(d.detection.t).or_default().push(d.detection);
    }
    let frames: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            SensorEvent::Detections(d) => Some(d),
            _ => None,
        })
        .collect();
    let expected_frames = (1.5f64 * sim.config().detector.rate_hz).ceil() as usize;
    assert_eq!(frames.len(), expected_frames);
    for f in frames {
        let truth = by_time.remove(&f.t).unwrap_or_default();
        assert_eq!(f.detections.len(), truth.len(), "frame {}", f.t);
        for (a, b) in f.detections.iter().zip(&truth) {
            let (
                Measurement::RangeBearing { range_m: ra, bearing_rad: ba, covariance: ca },
                Measurement::RangeBearing { range_m: rb, bearing_rad: bb, covariance: cb },
            ) = (a.measurement, b.measurement)
            else {
                panic!("range-bearing expected")
            };
            assert_eq!((ra, ba, a.extent_m), (rb, bb, b.extent_m));
            assert!((ca - cb).amax() < 1e-18);
        }
    }
    assert!(by_time.is_empty(), "every simulated detection is in a frame");

    // The stream gives the same events.
    let streamed: Vec<_> = sim_events(&dir).unwrap().collect::<Result<_, _>>().unwrap();
    assert!(streamed == events);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn dataset_info_reports_what_slam_sim_wrote() {
    let dir = temp_dir("cli");
    let slam = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_slam")).args(args).output().unwrap();
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<Value>(&out.stdout).unwrap()
    };
    let d = dir.to_str().unwrap();
    let sim = slam(&[
        "sim",
        "--scenario",
        "park",
        "--seed",
        "2",
        "--duration-s",
        "2",
        "--out",
        d,
        "--json",
    ]);
    let info = slam(&["dataset", "info", d, "--json"]);
    assert_eq!(info["kind"], "slam-sim");
    assert_eq!(info["scans"], sim["scans"]);
    assert_eq!(info["odometry"], sim["odometry_samples"]);
    assert_eq!(info["imu"], sim["imu_samples"]);
    assert_eq!(info["detections"], 10, "2 s at 5 Hz");
    let span = info["duration_s"].as_f64().unwrap();
    assert!(span > 1.99 && span < 2.0, "{span}");
    let _ = std::fs::remove_dir_all(&dir);
}
