//! `slam sim`: writes the folder and prints the JSON keys of architecture.md §7; bad input is
//! an error, not a panic.

use std::process::{Command, Output};

fn slam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slam")).args(args).output().expect("the slam binary runs")
}

#[test]
fn sim_writes_the_folder_and_reports_the_contract_keys() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("slam-sim-cli");
    let out_dir = dir.to_str().expect("utf-8 path");
    let out = slam(&[
        "sim",
        "--scenario",
        "crowd",
        "--seed",
        "3",
        "--out",
        out_dir,
        "--duration-s",
        "1",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["scans"], 20);
    assert_eq!(v["imu_samples"], 200);
    assert_eq!(v["odometry_samples"], 120);
    assert_eq!(v["duration_s"], 1.0);
    for f in [
        "scans.csv",
        "imu.csv",
        "odometry.csv",
        "detections.csv",
        "groundtruth.tum",
        "world.json",
        "meta.json",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
}

#[test]
fn sim_rejects_bad_input() {
    let out = slam(&["sim", "--scenario", "moon", "--seed", "1", "--out", "unused"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown scenario `moon`"));
    let out = slam(&["sim", "--scenario", "office", "--out", "unused", "--duration-s", "-5"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("duration"));
}
