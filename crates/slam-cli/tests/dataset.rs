//! `slam dataset info`: the §7 keys and the counts of every shared dataset, the kind detected
//! from the content (not the name), and a clear error for a file of no known kind.

use std::process::{Command, Output};

use serde_json::Value;

fn slam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slam")).args(args).output().expect("the slam binary runs")
}

fn info(path: &std::path::Path) -> Value {
    let out = slam(&["dataset", "info", path.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(stdout.lines().count(), 1, "one JSON object on one line: {stdout}");
    let v: Value = serde_json::from_str(&stdout).unwrap();
    for key in ["kind", "scans", "odometry", "imu", "duration_s"] {
        assert!(v.get(key).is_some(), "{key} missing: {v}");
    }
    v
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("slam-cli-dataset-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn carmen_logs() {
    let root = match slam_testkit::dataset("carmen/intel.clf.bz2") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    for (name, scans, odometry, duration_s) in
        [("intel", 13_631, 26_915, 2691.296606), ("aces", 7374, 7375, 1365.720301)]
    {
        let v = info(&root.join(format!("carmen/{name}.clf.bz2")));
        assert_eq!(v["kind"], "carmen");
        assert_eq!(v["scans"], scans, "{name}");
        assert_eq!(v["odometry"], odometry, "{name}");
        assert_eq!(v["imu"], 0);
        assert!((v["duration_s"].as_f64().unwrap() - duration_s).abs() < 1e-9, "{name}: {v}");
    }
}

#[test]
fn victoria_park_mrclam_and_imu_csv() {
    let root = match slam_testkit::dataset("victoria-park/inputs.dat") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let _ = slam_testkit::dataset("mrclam/Barcodes.dat");
    let _ = slam_testkit::dataset("imu/imu_seed0_10s.csv");
    // (kind, scans, odometry, imu, detections, positions, duration_s)
    let cases = [
        ("victoria-park", "victoria-park", 0, 61_945, 0, 7230, 4466, 1549.573),
        ("mrclam", "mrclam", 0, 225_000, 0, 12_689, 0, 1499.98),
        ("imu/imu_seed0_10s.csv", "imu-csv", 0, 0, 2001, 0, 0, 10.0),
    ];
    for (rel, kind, scans, odometry, imu, detections, positions, duration_s) in cases {
        let path = root.join(rel);
        if !path.exists() {
            continue;
        }
        let v = info(&path);
        assert_eq!(v["kind"], kind, "{rel}");
        assert_eq!(v["scans"], scans, "{rel}");
        assert_eq!(v["odometry"], odometry, "{rel}");
        assert_eq!(v["imu"], imu, "{rel}");
        assert_eq!(v["detections"], detections, "{rel}");
        assert_eq!(v["positions"], positions, "{rel}");
        assert!((v["duration_s"].as_f64().unwrap() - duration_s).abs() < 1e-9, "{rel}: {v}");
    }
}

#[test]
fn kind_from_content_not_name_and_unknown_content_fails() {
    let dir = temp_dir("kinds");
    // A CARMEN log under a misleading name.
    let log = dir.join("poses.tum");
    std::fs::write(
        &log,
        "# a comment\nODOM 0 0 0 0 0 0 5.0 h 0\nFLASER 2 1 2 0 0 0 0 0 0 4.5 h 0\nSYNC x 6.0 h 0\n",
    )
    .unwrap();
    let v = info(&log);
    assert_eq!(
        (v["kind"].as_str(), v["scans"].as_u64(), v["odometry"].as_u64()),
        (Some("carmen"), Some(1), Some(1))
    );
    assert_eq!(v["skipped"], 1);
    assert!((v["duration_s"].as_f64().unwrap() - 0.5).abs() < 1e-12, "span, not last − first: {v}");
    // Neither a dataset nor readable as one.
    let junk = dir.join("junk.clf");
    std::fs::write(&junk, "hello world\n").unwrap();
    let out = slam(&["dataset", "info", junk.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("junk.clf") && err.contains("not a dataset"), "{err}");
    // A bad line names its line.
    std::fs::write(&junk, "ODOM 0 0 0 0 0 0 5.0 h 0\nODOM 0 0 zero 0 0 0 5.0 h 0\n").unwrap();
    let out = slam(&["dataset", "info", junk.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("junk.clf: line 2"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
