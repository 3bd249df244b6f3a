//! `slam preint` (architecture.md §7): the contract's JSON keys, agreement with the gtsam 4.3.0
//! wheel on the shared dataset (`$SLAM_DATA/imu/imu_seed0_10s.csv` and its `.gtsam.json`), and
//! bad rows reported with their line.

use std::path::PathBuf;
use std::process::{Command, Output};

use serde_json::Value;

fn slam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slam")).args(args).output().expect("the slam binary runs")
}

/// A CSV written to a fresh temporary folder.
fn temp_csv(name: &str, text: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("slam-cli-preint-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(format!("{name}.csv"));
    std::fs::write(&path, text).expect("write");
    path
}

fn json_of(out: &Output) -> Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout.clone()).expect("utf-8");
    assert_eq!(stdout.lines().count(), 1, "exactly one JSON object on stdout: {stdout}");
    serde_json::from_str(&stdout).expect("JSON")
}

fn numbers(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(items) => items.iter().flat_map(numbers).collect(),
        Value::Number(n) => vec![n.as_f64().expect("f64")],
        other => panic!("not numeric: {other}"),
    }
}

/// `|a − b| ≤ 1e-9 |b|`, or `≤ 1e-12 · min(1, max |b|)` near zero.
fn agree(what: &str, ours: &Value, theirs: &Value) -> f64 {
    let (a, b) = (numbers(ours), numbers(theirs));
    assert_eq!(a.len(), b.len(), "{what}");
    let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let mut worst = 0.0f64;
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        let d = (x - y).abs();
        assert!(
            d <= 1e-9 * y.abs() || d <= 1e-12 * scale.min(1.0),
            "{what}[{k}]: {x:e} vs GTSAM {y:e}"
        );
        if y.abs() >= 1e-6 * scale && *y != 0.0 {
            worst = worst.max(d / y.abs());
        }
    }
    worst
}

const KEYS: [&str; 11] = [
    "n_integrations",
    "delta_t",
    "delta_R",
    "delta_p",
    "delta_v",
    "cov",
    "d_R_d_bg",
    "d_p_d_ba",
    "d_p_d_bg",
    "d_v_d_ba",
    "d_v_d_bg",
];

fn fmt(x: &Value) -> String {
    x.as_f64().expect("number").to_string()
}

#[test]
fn preint_agrees_with_gtsam_on_the_shared_dataset() {
    let dir = match slam_testkit::dataset("imu/imu_seed0_10s.csv") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let csv = dir.join("imu/imu_seed0_10s.csv");
    let reference: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("imu/imu_seed0_10s.gtsam.json")).expect("readable"),
    )
    .expect("JSON");
    let p = &reference["params"];
    let (ba, bg) = (&reference["bias_hat"]["acc"], &reference["bias_hat"]["gyro"]);
    for (scheme, variant) in [("tangent", "imu_tangent"), ("manifold", "imu_manifold")] {
        let args: Vec<String> = [
            "preint",
            "--csv",
            csv.to_str().expect("utf-8 path"),
            "--scheme",
            scheme,
            "--gravity",
            &fmt(&p["gravity"]),
            "--accel-sigma",
            &fmt(&p["accel_sigma"]),
            "--gyro-sigma",
            &fmt(&p["gyro_sigma"]),
            "--integration-sigma",
            &fmt(&p["integration_sigma"]),
            "--bias-acc",
            &fmt(&ba[0]),
            &fmt(&ba[1]),
            &fmt(&ba[2]),
            "--bias-gyro",
            &fmt(&bg[0]),
            &fmt(&bg[1]),
            &fmt(&bg[2]),
            "--json",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let out = slam(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let v = json_of(&out);
        for key in KEYS {
            assert!(v.get(key).is_some(), "{key} missing in {v}");
        }
        assert_eq!(v["n_integrations"], reference["n_integrations"]);
        let g = &reference["variants"][variant];
        let j = &g["bias_jacobians"];
        let worst = [
            agree("delta_t", &v["delta_t"], &g["deltaTij"]),
            agree("delta_R", &v["delta_R"], &g["deltaRij"]["matrix_row_major"]),
            agree("delta_p", &v["delta_p"], &g["deltaPij"]),
            agree("delta_v", &v["delta_v"], &g["deltaVij"]),
            agree("cov", &v["cov"], &g["preintMeasCov"]),
            agree("d_R_d_bg", &v["d_R_d_bg"], &j["dR_dbg"]),
            agree("d_p_d_ba", &v["d_p_d_ba"], &j["dP_dba"]),
            agree("d_p_d_bg", &v["d_p_d_bg"], &j["dP_dbg"]),
            agree("d_v_d_ba", &v["d_v_d_ba"], &j["dV_dba"]),
            agree("d_v_d_bg", &v["d_v_d_bg"], &j["dV_dbg"]),
        ];
        eprintln!(
            "{scheme}: worst relative error against GTSAM {:.2e}",
            worst.iter().cloned().fold(0.0, f64::max)
        );
        assert_eq!(v["scheme"], scheme);
    }
}

#[test]
fn a_level_imu_at_rest() {
    let mut text = String::from("t,ax,ay,az,gx,gy,gz\n");
    for k in 0..=100 {
        text.push_str(&format!("{}.{:03},0,0,9.81,0,0,0\n", 1000 + k / 100, (k % 100) * 10));
    }
    let path = temp_csv("rest", &text);
    let v = json_of(&slam(&["preint", "--csv", path.to_str().unwrap(), "--json"]));
    assert_eq!(v["n_integrations"], 100);
    assert!((v["delta_t"].as_f64().unwrap() - 1.0).abs() < 1e-15);
    assert_eq!(numbers(&v["delta_R"]), vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    let dv = numbers(&v["delta_v"]);
    assert!(dv[0].abs() < 1e-15 && dv[1].abs() < 1e-15 && (dv[2] - 9.81).abs() < 1e-12, "{dv:?}");
    let dp = numbers(&v["delta_p"]);
    assert!((dp[2] - 0.5 * 9.81).abs() < 1e-12, "{dp:?}");
    // Defaults are reported, not hidden.
    assert_eq!(v["params"]["accel_sigma"], 2.0e-3);
    assert_eq!(v["params"]["gyro_sigma"], 1.7e-4);
    assert_eq!(v["params"]["integration_sigma"], 1.0e-4);
    assert_eq!(v["params"]["n_gravity"], serde_json::json!([0.0, 0.0, -9.81]));
    let cov = numbers(&v["cov"]);
    assert_eq!(cov.len(), 81);
    // θθ block = σ_g² T I, symmetric.
    assert!((cov[0] - 1.7e-4f64.powi(2)).abs() < 1e-20, "{}", cov[0]);
    for r in 0..9 {
        for c in 0..9 {
            assert_eq!(cov[r * 9 + c], cov[c * 9 + r]);
        }
    }
    // A bias estimate equal to the reading cancels it.
    let v = json_of(&slam(&[
        "preint",
        "--csv",
        path.to_str().unwrap(),
        "--scheme",
        "manifold",
        "--bias-acc",
        "0",
        "0",
        "9.81",
        "--bias-gyro",
        "-0.1",
        "0",
        "0",
        "--json",
    ]));
    assert_eq!(numbers(&v["delta_v"]), vec![0.0, 0.0, 0.0]);
    let rotvec = numbers(&v["delta_R_rotvec"]);
    assert!((rotvec[0] - 0.1).abs() < 1e-14, "{rotvec:?}");
    assert_eq!(v["bias_acc"], serde_json::json!([0.0, 0.0, 9.81]));
}

#[test]
fn bad_rows_are_errors_naming_the_line() {
    let header = "t,ax,ay,az,gx,gy,gz\n";
    let good = |t: &str| format!("{t},0.1,0.2,9.8,0.01,0.02,0.03\n");
    let cases: Vec<(&str, String, &[&str])> = vec![
        (
            "repeat",
            format!("{header}{}{}{}", good("0.0"), good("0.01"), good("0.01")),
            &["line 4", "does not increase"],
        ),
        (
            "back",
            format!("{header}{}{}{}", good("0.0"), good("0.02"), good("0.01")),
            &["line 4", "line 3"],
        ),
        (
            "nan",
            format!("{header}{}0.01,0.1,nan,9.8,0,0,0\n{}", good("0.0"), good("0.02")),
            &["line 3", "ay", "not finite"],
        ),
        (
            "inf",
            format!("{header}{}{}0.02,0.1,0.2,9.8,0,inf,0\n", good("0.0"), good("0.01")),
            &["line 4", "gy"],
        ),
        (
            "short",
            format!("{header}{}0.01,0.1,0.2\n", good("0.0")),
            &["line 3", "7 comma-separated fields"],
        ),
        (
            "word",
            format!("{header}{}0.01,0.1,x,9.8,0,0,0\n", good("0.0")),
            &["line 3", "column ay"],
        ),
        (
            "time",
            format!("{header}{}abc,0.1,0.2,9.8,0,0,0\n", good("0.0")),
            &["line 3", "column t"],
        ),
        ("one", format!("{header}{}", good("0.0")), &["1 data row", "at least two"]),
        ("empty", String::new(), &["0 data row"]),
    ];
    for (name, text, needles) in cases {
        let path = temp_csv(name, &text);
        let out = slam(&["preint", "--csv", path.to_str().unwrap(), "--json"]);
        assert_eq!(out.status.code(), Some(1), "{name}");
        assert!(out.stdout.is_empty(), "{name}: printed on stdout");
        let err = String::from_utf8_lossy(&out.stderr);
        for needle in needles {
            assert!(err.contains(needle), "{name}: `{needle}` not in {err}");
        }
    }
    let out = slam(&["preint", "--csv", "/nonexistent/imu.csv", "--json"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/imu.csv"));
    let path = temp_csv("ok", &format!("{header}{}{}", good("0"), good("0.01")));
    let out = slam(&["preint", "--csv", path.to_str().unwrap(), "--accel-sigma=-1", "--json"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("accelerometer noise density"));
    let out = slam(&["preint", "--csv", path.to_str().unwrap(), "--scheme", "euler"]);
    assert_eq!(out.status.code(), Some(2), "a usage error");
}
