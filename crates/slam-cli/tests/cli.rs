//! The `slam` binary's contract: `--help` lists every subcommand of architecture.md §7, and
//! usage errors exit with status 2 and name the offending argument.

use std::process::{Command, Output};

fn slam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slam")).args(args).output().expect("the slam binary runs")
}

#[test]
fn help_lists_every_subcommand() {
    let out = slam(&["--help"]);
    assert!(out.status.success());
    let help = String::from_utf8(out.stdout).expect("utf-8");
    for sub in ["optimize", "preint", "deskew", "track", "sim", "dataset", "eval", "run"] {
        assert!(help.lines().any(|l| l.trim_start().starts_with(sub)), "{sub} missing:\n{help}");
    }
    let eval = String::from_utf8(slam(&["eval", "--help"]).stdout).expect("utf-8");
    for sub in ["ape", "rpe", "relations"] {
        assert!(eval.lines().any(|l| l.trim_start().starts_with(sub)), "eval {sub} missing");
    }
    let dataset = String::from_utf8(slam(&["dataset", "--help"]).stdout).expect("utf-8");
    assert!(dataset.lines().any(|l| l.trim_start().starts_with("info")));
}

#[test]
fn bad_arguments_are_usage_errors() {
    let out = slam(&["optimize", "x.g2o", "--solver", "simplex"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("simplex"));
    let out = slam(&["frobnicate"]);
    assert_eq!(out.status.code(), Some(2));
}

/// A small planar loop with a landmark, written to a fresh temporary folder.
fn temp_graph(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("slam-cli-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(format!("{name}.g2o"));
    std::fs::write(&path, text).expect("write");
    path
}

const SQUARE: &str = "\
VERTEX_SE2 0 0 0 0
VERTEX_SE2 1 1.1 0.1 1.5
VERTEX_SE2 2 0.9 1.2 3.0
VERTEX_SE2 3 -0.1 0.9 -1.6
VERTEX_XY 10 0.4 0.6
EDGE_SE2 0 1 1 0 1.5707963 100 0 0 100 0 400
EDGE_SE2 1 2 1 0 1.5707963 100 0 0 100 0 400
EDGE_SE2 2 3 1 0 1.5707963 100 0 0 100 0 400
EDGE_SE2 3 0 1 0 1.5707963 100 0 0 100 0 400
EDGE_SE2_XY 0 10 0.5 0.5 50 0 50
EDGE_SE2_XY 2 10 0.5 0.5 50 0 50
";

#[test]
fn optimize_prints_the_contract_keys_and_writes_the_graph() {
    let input = temp_graph("square", SQUARE);
    let out_path = input.with_file_name("square-opt.g2o");
    for solver in ["lm", "gn", "dogleg"] {
        let out = slam(&[
            "optimize",
            input.to_str().unwrap(),
            "--out",
            out_path.to_str().unwrap(),
            "--solver",
            solver,
            "--json",
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let stdout = String::from_utf8(out.stdout).expect("utf-8");
        assert_eq!(stdout.lines().count(), 1, "exactly one JSON object on stdout");
        let v: serde_json::Value = serde_json::from_str(&stdout).expect("JSON");
        for key in [
            "vertices",
            "edges",
            "landmarks",
            "initial_cost",
            "final_cost",
            "chi2",
            "iterations",
            "optimize_s",
            "converged",
            "certified",
        ] {
            assert!(v.get(key).is_some(), "{key} missing in {v}");
        }
        assert_eq!(v["vertices"], 4);
        assert_eq!(v["landmarks"], 1);
        assert_eq!(v["edges"], 6);
        assert!(v["certified"].is_null());
        let (c0, c1) = (v["initial_cost"].as_f64().unwrap(), v["final_cost"].as_f64().unwrap());
        assert!(c1 < c0 && c1 < 1e-3, "{solver}: {c0} -> {c1}");
        assert!((v["chi2"].as_f64().unwrap() - 2.0 * c1).abs() <= 1e-15);
        // The written graph reads back and is already optimal.
        let again = slam(&["optimize", out_path.to_str().unwrap(), "--json"]);
        let w: serde_json::Value = serde_json::from_slice(&again.stdout).expect("JSON");
        assert!((w["initial_cost"].as_f64().unwrap() - c1).abs() <= 1e-9 * (1.0 + c1));
    }
    for init in ["file", "odometry", "chordal"] {
        let out = slam(&["optimize", input.to_str().unwrap(), "--init", init, "--json"]);
        assert!(out.status.success(), "{init}: {}", String::from_utf8_lossy(&out.stderr));
    }
}

#[test]
fn optimize_reports_malformed_input_with_its_line() {
    let bad = temp_graph(
        "bad",
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 nan\n",
    );
    let out = slam(&["optimize", bad.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 3"), "{err}");
    let not_pd = temp_graph(
        "notpd",
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 -1\n",
    );
    let out = slam(&["optimize", not_pd.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("line 3"));
    let out = slam(&["optimize", not_pd.to_str().unwrap(), "--repair-information", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["pd_repairs"], 1);
}

#[test]
fn optimize_with_g2os_se3_error_gives_g2os_cost() {
    // tinyGrid3D at its file vertices: g2o's chi2 (quaternions normalised) is
    // 213.0643706354569, so the cost is half of it (pgo-core's tests/fixtures/g2o_lm.json).
    let dir = match slam_testkit::dataset("g2o/3d/tinyGrid3D.g2o") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let file = dir.join("g2o/3d/tinyGrid3D.g2o");
    let run = |error: &str| -> serde_json::Value {
        let out = slam(&["optimize", file.to_str().unwrap(), "--se3-error", error, "--json"]);
        assert!(out.status.success(), "{error}: {}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).expect("JSON")
    };
    let g2o = run("g2o");
    assert_eq!(g2o["se3_error"], "g2o");
    let initial = g2o["initial_cost"].as_f64().unwrap();
    assert!((initial - 213.0643706354569 / 2.0).abs() <= 1e-12 * initial, "{initial}");
    let final_cost = g2o["final_cost"].as_f64().unwrap();
    assert!(final_cost <= 6.727881617021555 / 2.0 * (1.0 + 1e-6), "{final_cost}");
    // The default is the SE(3) log, GTSAM's error: another cost.
    let log = run("log");
    assert_eq!(log["se3_error"], "log");
    assert!((log["initial_cost"].as_f64().unwrap() - initial).abs() > 1e-3 * initial);
}

#[test]
fn optimize_with_the_gtsam_preset_takes_gtsams_iterations() {
    // M3500 from its file guess: GTSAM 4.3's LM takes 5 iterations to 68.95743913407
    // (tests/fixtures/gtsam_lm.json of pgo-core); pgo-core's own defaults take 6.
    let dir = match slam_testkit::dataset("g2o/2d/M3500.g2o") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let file = dir.join("g2o/2d/M3500.g2o");
    let run = |preset: &str| -> serde_json::Value {
        let out = slam(&["optimize", file.to_str().unwrap(), "--preset", preset, "--json"]);
        assert!(out.status.success(), "{preset}: {}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).expect("JSON")
    };
    let gtsam = run("gtsam");
    assert_eq!(gtsam["preset"], "gtsam");
    assert_eq!(gtsam["iterations"], 5, "{gtsam}");
    let cost = gtsam["final_cost"].as_f64().unwrap();
    assert!((cost - 68.95743913407).abs() <= 1e-9 * cost, "{cost}");
    let own = run("pgo-core");
    assert_eq!(own["iterations"], 6, "{own}");
    let out = slam(&["optimize", file.to_str().unwrap(), "--preset", "g2o"]);
    assert_eq!(out.status.code(), Some(2), "an unknown preset is a usage error");
}
