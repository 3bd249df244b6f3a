//! `slam run`: a short built-in scenario end to end (the §7 JSON keys, the three output files),
//! the same bytes whatever the thread count, and bad input as an error, not a panic.

use std::path::PathBuf;
use std::process::{Command, Output};

fn slam(args: &[&str], threads: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slam"))
        .args(args)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .expect("the slam binary runs")
}

fn out_dir(name: &str) -> PathBuf {
    std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(name)
}

#[test]
fn a_simulated_office_runs_end_to_end_and_identically_on_one_and_two_threads() {
    let mut outputs = Vec::new();
    for threads in ["1", "2"] {
        let dir = out_dir(&format!("slam-run-office-{threads}"));
        let d = dir.to_str().expect("utf-8 path");
        let out =
            slam(&["--json", "run", "sim:office:6", "--variant", "lloa-pgo", "--out", d], threads);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
        for key in
            ["variant", "keyframes", "loop_closures", "duration_s", "wall_s", "realtime_factor"]
        {
            assert!(!v[key].is_null(), "key {key} in {v}");
        }
        assert_eq!(v["variant"], "lloa-pgo");
        assert_eq!(v["scans"], 120);
        // A few metres of a corridor at 20 Hz: the estimate stays within decimetres.
        let ate = v["ate_rmse_m"].as_f64().expect("ATE for a simulated run");
        assert!(ate < 0.3, "ATE RMSE {ate} m");
        let tum = std::fs::read_to_string(dir.join("trajectory.tum")).expect("trajectory");
        assert_eq!(tum.lines().filter(|l| !l.starts_with('#')).count(), 120);
        let g2o = std::fs::read_to_string(dir.join("graph.g2o")).expect("graph");
        assert!(g2o.contains("VERTEX_SE2 0 ") && g2o.contains("EDGE_SE2 0 1 "));
        assert!(dir.join("map.png").is_file());
        outputs.push((tum, g2o));
    }
    assert!(outputs[0] == outputs[1], "trajectory or graph differ between 1 and 2 threads");
    // the seed is the third field (1 by default): another seed, another world's noise
    let dir = out_dir("slam-run-office-seed2");
    let d = dir.to_str().expect("utf-8 path");
    let out = slam(&["--json", "run", "sim:office:6:2", "--out", d], "1");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let tum = std::fs::read_to_string(dir.join("trajectory.tum")).expect("trajectory");
    assert_ne!(tum, outputs[0].0, "seed 2 gives other scans");
}

#[test]
fn bad_datasets_and_configs_are_errors_naming_them() {
    let d = out_dir("slam-run-bad");
    let d = d.to_str().expect("utf-8 path");
    let out = slam(&["run", "/no/such/log.clf", "--out", d], "1");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/no/such/log.clf"));
    let out = slam(&["run", "sim:atlantis", "--out", d], "1");
    assert!(!out.status.success());
    let out = slam(&["run", "sim:office:1:minus-one", "--out", d], "1");
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a seed"));
    let config = out_dir("slam-run-bad.toml");
    std::fs::write(&config, "[pipeline]\nvariant = \"lloa\"\ntypo = 1\n").expect("write");
    let out = slam(
        &["run", "sim:office:1", "--config", config.to_str().expect("utf-8"), "--out", d],
        "1",
    );
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("typo"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // An IMU variant on a log without IMU stops at once, exit code 2, naming the dataset and
    // the missing stream (a tiny CARMEN log: two laser lines).
    let log = out_dir("slam-run-no-imu.clf");
    let laser = |t: f64| format!("FLASER 3 1.0 1.0 1.0 0 0 0 0 0 0 {t} host {t}\n");
    std::fs::write(&log, format!("{}{}", laser(1.0), laser(1.2))).expect("write");
    let log = log.to_str().expect("utf-8");
    for variant in ["lloa-imupi-pgo", "lloa-imupi-pgo-cbmember"] {
        let out = slam(&["run", log, "--variant", variant, "--out", d], "1");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains(log) && stderr.contains("IMU stream"), "{stderr}");
    }
    // A variant whose stages are not wired yet is refused with a clear message.
    let out = slam(&["run", "sim:office:1", "--variant", "lloa-pgo-cbmember", "--out", d], "1");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("CBMeMBer"));
}

#[test]
fn an_imu_variant_on_a_simulated_run_estimates_the_bias_and_writes_it() {
    let dir = out_dir("slam-run-imu");
    let d = dir.to_str().expect("utf-8 path");
    let out =
        slam(&["--json", "run", "sim:office:4", "--variant", "lloa-imupi-pgo", "--out", d], "1");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["variant"], "lloa-imupi-pgo");
    assert_eq!(v["imu_samples"], 800);
    assert!(v["deskew"].as_str().expect("a string").starts_with("imu: "), "{v}");
    let gyro = v["bias_final"]["gyro_rad_s"].as_array().expect("the final bias");
    assert_eq!(gyro.len(), 3);
    let csv = std::fs::read_to_string(dir.join("imu_bias.csv")).expect("written");
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t,bax,bay,baz,bgx,bgy,bgz"));
    let rows: Vec<Vec<f64>> =
        lines.map(|l| l.split(',').map(|f| f.parse().expect("a number")).collect()).collect();
    assert!(rows.len() > 5 && rows.iter().all(|r| r.len() == 7 && r.iter().all(|x| x.is_finite())));
    assert!(rows.windows(2).all(|w| w[0][0] < w[1][0]), "times increase");
    // a lloa-pgo run writes no bias
    let dir = out_dir("slam-run-no-imu");
    let d = dir.to_str().expect("utf-8 path");
    let out = slam(&["--json", "run", "sim:office:2", "--out", d], "1");
    assert!(out.status.success());
    assert!(!dir.join("imu_bias.csv").exists());
}
