//! `slam deskew` (architecture.md §7): the contract's JSON keys, output rows equal to the
//! closed-form `Exp((t − t_ref)·ξ)·p` for a planar circle, the same columns in the same row
//! order, and bad input reported with its file and line.

use std::path::PathBuf;
use std::process::{Command, Output};

use serde_json::Value;

fn slam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slam")).args(args).output().expect("the slam binary runs")
}

/// A fresh temporary folder for one test.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("slam-cli-deskew-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn json_of(out: &Output) -> Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout.clone()).expect("utf-8");
    assert_eq!(stdout.lines().count(), 1, "exactly one JSON object on stdout: {stdout}");
    serde_json::from_str(&stdout).expect("JSON")
}

/// A sweep of `n` points over 100 ms starting at an epoch time, with an intensity column.
fn scan_text(n: usize) -> String {
    let mut text = String::from("t,x,y,z,intensity\n");
    for k in 0..n {
        let a = k as f64 * 0.37;
        let r = 5.0 + (k % 17) as f64 * 3.1;
        text.push_str(&format!(
            "1700000000.{:09},{},{},{},{}\n",
            k * 100_000_000 / (n - 1),
            r * a.cos(),
            r * a.sin(),
            (k % 5) as f64 * 0.4 - 1.0,
            k % 256
        ));
    }
    text
}

fn rows(text: &str) -> Vec<Vec<String>> {
    text.lines().skip(1).map(|l| l.split(',').map(str::to_owned).collect()).collect()
}

#[test]
fn deskews_a_circle_exactly_and_keeps_the_columns() {
    let dir = temp_dir("circle");
    let input = dir.join("scan.csv");
    let text = scan_text(400);
    std::fs::write(&input, &text).expect("write");
    let (w, v) = (0.7, 9.0);
    for (reference, t_ref_ns) in [("start", 0i64), ("mid", 50_000_000), ("end", 100_000_000)] {
        let output = dir.join(format!("out-{reference}.csv"));
        let out = slam(&[
            "deskew",
            "--scan",
            input.to_str().unwrap(),
            "--twist",
            &v.to_string(),
            "0",
            "0",
            "0",
            "0",
            &w.to_string(),
            "--reference",
            reference,
            "--out",
            output.to_str().unwrap(),
            "--json",
        ]);
        let report = json_of(&out);
        assert_eq!(report["points"], 400);
        assert_eq!(report["reference_time_ns"], 1_700_000_000_000_000_000i64 + t_ref_ns);
        assert!(
            (report["reference_time"].as_f64().unwrap() - 1.7e9 - t_ref_ns as f64 * 1e-9).abs()
                < 1e-6
        );
        assert_eq!(report["sampling"], "exact");
        let written = std::fs::read_to_string(&output).expect("output");
        assert_eq!(written.lines().next(), Some("t,x,y,z,intensity"));
        let (ins, outs) = (rows(&text), rows(&written));
        assert_eq!(ins.len(), outs.len());
        for (a, b) in ins.iter().zip(&outs) {
            assert_eq!((&a[0], &a[4]), (&b[0], &b[4]), "t and intensity are carried through");
            let t_ns: i64 = a[0].split('.').nth(1).unwrap().parse().unwrap();
            let tau = (t_ns - t_ref_ns) as f64 * 1e-9;
            let p: Vec<f64> = a[1..4].iter().map(|s| s.parse().unwrap()).collect();
            let q: Vec<f64> = b[1..4].iter().map(|s| s.parse().unwrap()).collect();
            let (c, s) = ((w * tau).cos(), (w * tau).sin());
            let expected =
                [c * p[0] - s * p[1] + v / w * s, s * p[0] + c * p[1] + v / w * (1.0 - c), p[2]];
            for k in 0..3 {
                assert!((q[k] - expected[k]).abs() < 1e-9, "{reference}: {q:?} vs {expected:?}");
            }
        }
    }
}

#[test]
fn the_table_path_is_close_to_the_exact_one() {
    let dir = temp_dir("table");
    let input = dir.join("scan.csv");
    std::fs::write(&input, scan_text(300)).expect("write");
    let twist = ["3", "-1", "0.2", "0.1", "-0.2", "1.1"];
    let mut outputs = Vec::new();
    for segment in [None, Some("0.001")] {
        let output = dir.join(format!("out-{}.csv", segment.is_some()));
        let mut args = vec!["deskew", "--scan", input.to_str().unwrap(), "--twist"];
        args.extend(twist);
        args.extend(["--out", output.to_str().unwrap(), "--json"]);
        if let Some(s) = segment {
            args.extend(["--segment", s]);
        }
        let report = json_of(&slam(&args));
        assert_eq!(report["sampling"], if segment.is_some() { "table" } else { "exact" });
        outputs.push(std::fs::read_to_string(&output).expect("output"));
    }
    for (a, b) in rows(&outputs[0]).iter().zip(&rows(&outputs[1])) {
        for k in 1..4 {
            let (x, y): (f64, f64) = (a[k].parse().unwrap(), b[k].parse().unwrap());
            // (B1) at ≤ 55 m, |ω| ≈ 1.13 rad/s, 1 ms segments: ≈ 9e-6 m.
            assert!((x - y).abs() < 2e-5, "{x} vs {y}");
        }
    }
}

#[test]
fn bad_input_names_the_file_and_line() {
    let dir = temp_dir("bad");
    let output = dir.join("out.csv");
    let cases = [
        ("nan.csv", "t,x,y,z\n0.0,1,2,3\n0.1,NaN,2,3\n", "line 3"),
        ("notime.csv", "x,y,z\n1,2,3\n", "no per-point timestamps"),
        ("empty.csv", "t,x,y,z\n", "no data rows"),
        ("short.csv", "t,x,y,z\n0.0,1,2\n", "line 2"),
        ("badtime.csv", "t,x,y,z\n0.0,1,2,3\n1:2,1,2,3\n", "line 3: column t"),
    ];
    for (name, text, expected) in cases {
        let input = dir.join(name);
        std::fs::write(&input, text).expect("write");
        let out = slam(&[
            "deskew",
            "--scan",
            input.to_str().unwrap(),
            "--twist",
            "1",
            "0",
            "0",
            "0",
            "0",
            "1",
            "--out",
            output.to_str().unwrap(),
            "--json",
        ]);
        assert_eq!(out.status.code(), Some(1), "{name}");
        assert!(out.stdout.is_empty(), "{name} printed on stdout");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expected) && err.contains(name), "{name}: {err}");
    }
    let input = dir.join("ok.csv");
    std::fs::write(&input, "t,x,y,z\n0,1,2,3\n").expect("write");
    for bad in [["nan", "0", "0", "0", "0", "1"], ["1", "0", "0", "0", "0", "inf"]] {
        let mut args = vec!["deskew", "--scan", input.to_str().unwrap(), "--twist"];
        args.extend(bad);
        args.extend(["--out", output.to_str().unwrap()]);
        let out = slam(&args);
        assert_ne!(out.status.code(), Some(0));
    }
    let out = slam(&[
        "deskew",
        "--scan",
        dir.join("missing.csv").to_str().unwrap(),
        "--twist",
        "1",
        "0",
        "0",
        "0",
        "0",
        "1",
        "--out",
        "x.csv",
    ]);
    assert_eq!(out.status.code(), Some(1));
}

/// The composition the pipeline uses: deskew with imu-preint's IMU-propagated motion. Ideal
/// 200 Hz samples of a constant-twist drive reproduce `Exp((t − t_ref)·ξ)·p` up to the IMU
/// integration's own discretisation, and the pose table stays within its bound (B1) of the
/// exact per-point poses.
#[test]
fn deskews_with_imu_preint_motion() {
    use deskew::bound::{MotionBounds, table_error_bound};
    use deskew::{DeskewConfig, Deskewer, PointTimes, Sampling};
    use imu_preint::{ImuMotion, PreintegrationParams, Scheme};
    use slam_core::nalgebra::{Vector3, Vector6};
    use slam_core::{ImuBias, LieGroup, Se3, TimeDelta, Timestamp};
    use slam_testkit::scenario::{ConstantTwistScenario, Scenario};

    let (w, v) = (Vector3::new(0.0, 0.0, 0.5), Vector3::new(10.0, 0.0, 0.0));
    let scenario = ConstantTwistScenario { omega_body: w, v_body: v, start: Se3::identity() };
    let gravity = Vector3::new(0.0, 0.0, -9.81);
    let t0 = Timestamp::from_nanos(1_000_000_000);
    let samples: Vec<_> =
        (0..=24).map(|k| scenario.imu_sample(t0, k as f64 * 0.005, &gravity)).collect();
    let params = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid");
    let (start, end) = (Timestamp::from_nanos(1_005_000_000), Timestamp::from_nanos(1_105_000_000));
    let state = scenario.nav_state(start.seconds_since(t0));
    let motion =
        ImuMotion::new(&params, Scheme::Manifold, &ImuBias::zero(), &state, &samples, start, end)
            .expect("the samples cover the sweep");

    let n = 5000;
    let points: Vec<[f64; 3]> = (0..n)
        .map(|k| {
            let a = k as f64 * 0.011;
            let r = 2.0 + (k % 97) as f64;
            [r * a.cos(), r * a.sin(), (k % 7) as f64 - 3.0]
        })
        .collect();
    let times: Vec<Timestamp> = (0..n)
        .map(|k| {
            Timestamp::from_nanos(start.as_nanos() + (k as i64 * 100_000_000) / (n as i64 - 1))
        })
        .collect();
    let times = PointTimes::Absolute(&times);
    let segment = TimeDelta::from_nanos(1_000_000);
    let table = Deskewer::new(
        motion.clone(),
        DeskewConfig { sampling: Sampling::Table { segment }, ..Default::default() },
    );
    let exact =
        Deskewer::new(motion, DeskewConfig { sampling: Sampling::PerPoint, ..Default::default() });
    let (mut a, mut b) = (vec![[0.0; 3]; n], vec![[0.0; 3]; n]);
    table.par_deskew_into(&points, times, &mut a).expect("deskews");
    exact.deskew_into(&points, times, &mut b).expect("deskews");
    let twist = Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z);
    let bounds =
        MotionBounds::from_imu_samples(&samples, &ImuBias::zero(), 9.81, v.norm(), segment);
    let dist = |p: [f64; 3], q: [f64; 3]| {
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    };
    for k in 0..n {
        let tau = times.time(k).unwrap().seconds_since(end);
        let truth = Se3::exp(&(twist * tau)).transform_point(&points[k].into());
        // The IMU integration holds each reading over its 5 ms step while the body turns (the
        // centripetal acceleration rotates by 2.5 mrad per step): 3e-5 m over 100 ms.
        let gap = dist(b[k], [truth.x, truth.y, truth.z]);
        assert!(gap < 1e-4, "IMU motion vs the scenario at {k}: {gap:e}, {:?} vs {truth:?}", b[k]);
        let r = dist(points[k], [0.0; 3]);
        assert!(
            dist(a[k], b[k]) <= table_error_bound(&bounds, 1e-3, r) + 1e-9,
            "table vs exact at {k}"
        );
    }
}
