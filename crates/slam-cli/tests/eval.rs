//! `slam eval ape|rpe|relations`: the §7 JSON keys, evo's numbers on the committed fixtures,
//! TUM/KITTI/g2o inputs, reports, and clear errors (exit 1, file and line on stderr).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn slam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slam")).args(args).output().expect("the slam binary runs")
}

fn fixture(pair: &str, file: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../eval/tests/fixtures/evo")
        .join(pair)
        .join(file)
        .display()
        .to_string()
}

fn evo_runs() -> Value {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../eval/tests/fixtures/evo/evo.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("slam-eval-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn json_ok(out: &Output) -> Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout.clone()).unwrap();
    assert_eq!(stdout.lines().count(), 1, "one JSON object on stdout: {stdout}");
    serde_json::from_str(&stdout).unwrap()
}

const KEYS: [&str; 8] = ["rmse", "mean", "median", "std", "min", "max", "sse", "n"];

fn evo_stats(pair: &str, config: &str, which: &str) -> Value {
    evo_runs()["runs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["pair"] == pair && r["config"] == config)
        .unwrap()["evo"][which]
        .clone()
}

fn assert_matches_evo(ours: &Value, evo: &Value) {
    for key in KEYS {
        let (a, b) = (ours[key].as_f64().unwrap(), evo[key].as_f64().unwrap());
        assert!((a - b).abs() <= 1e-9, "{key}: {a} vs evo {b}");
    }
}

#[test]
fn ape_and_rpe_print_the_contract_keys_and_evos_numbers() {
    let (r, e) = (fixture("jitter3d", "ref.tum"), fixture("jitter3d", "est.tum"));
    let v = json_ok(&slam(&["eval", "ape", &r, &e, "--align", "se3", "--json"]));
    assert_matches_evo(&v, &evo_stats("jitter3d", "trans", "ape_align"));
    let v = json_ok(&slam(&["eval", "ape", &r, &e, "--align", "sim3", "--json"]));
    assert_matches_evo(&v, &evo_stats("jitter3d", "sim3", "ape_align"));
    assert!((v["scale"].as_f64().unwrap() - 1.0 / 1.3).abs() < 0.05, "{}", v["scale"]);
    let v = json_ok(&slam(&["eval", "ape", &r, &e, "--json"]));
    assert_matches_evo(&v, &evo_stats("jitter3d", "trans", "ape_noalign"));
    let v = json_ok(&slam(&["eval", "rpe", &r, &e, "--delta", "1", "--json"]));
    assert_matches_evo(&v, &evo_stats("jitter3d", "trans", "rpe_noalign"));
    let v = json_ok(&slam(&["eval", "rpe", &r, &e, "--delta", "3", "--all-pairs", "--json"]));
    assert_matches_evo(&v, &evo_stats("jitter3d", "all_pairs_d3", "rpe_noalign"));
    let (r, e) = (fixture("long3d", "ref.tum"), fixture("long3d", "est.tum"));
    let v = json_ok(&slam(&[
        "eval",
        "rpe",
        &r,
        &e,
        "--delta",
        "5",
        "--delta-unit",
        "m",
        "--relation",
        "trans",
        "--json",
    ]));
    assert_matches_evo(&v, &evo_stats("long3d", "meters5", "rpe_noalign"));
    let v = json_ok(&slam(&["eval", "ape", &r, &e, "--relation", "angle-deg", "--json"]));
    assert_matches_evo(&v, &evo_stats("long3d", "angle_deg", "ape_noalign"));
    for key in ["relation", "unit", "align", "alignment", "reference_poses", "estimate_poses"] {
        assert!(v.get(key).is_some(), "{key} missing in {v}");
    }
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

#[test]
fn kitti_and_g2o_files_are_read_too() {
    let dir = temp_dir("formats");
    let tum = write(
        &dir,
        "a.tum",
        "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0.7071067811865476 0.7071067811865476\n2 1 1 0 0 0 1 0\n",
    );
    let kitti = write(
        &dir,
        "a.txt",
        "1 0 0 0 0 1 0 0 0 0 1 0\n0 -1 0 1 1 0 0 0 0 0 1 0\n-1 0 0 1 0 -1 0 1 0 0 1 0\n",
    );
    let g2o = write(
        &dir,
        "a.g2o",
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 1.5707963267948966\nVERTEX_SE2 2 1 1 3.141592653589793\nEDGE_SE2 0 1 1 0 1.5707963267948966 1 0 0 1 0 1\n",
    );
    for other in [&kitti, &g2o] {
        for relation in ["trans", "angle-deg"] {
            let v = json_ok(&slam(&["eval", "ape", &tum, other, "--relation", relation, "--json"]));
            assert_eq!(v["n"], 3);
            assert!(v["max"].as_f64().unwrap() < 1e-6, "{other} {relation}: {v}");
        }
    }
}

#[test]
fn relations_error_is_zero_for_relations_of_the_estimate() {
    let dir = temp_dir("relations");
    let tum = write(
        &dir,
        "est.tum",
        "10.5 0 0 0 0 0 0 1\n11.5 1 0 0 0 0 0.7071067811865476 0.7071067811865476\n12.5 1 1 0 0 0 1 0\n",
    );
    // 10.5 → 11.5: (1, 0, yaw π/2); 11.5 → 12.5: (1, 0, yaw π/2); 12.5 → 10.5: (1, 1, yaw π) in
    // the frame at 12.5 (heading −x): the origin is at (+1, +1) there.
    let rel = write(
        &dir,
        "a.relations",
        "10.5 11.5 1 0 0 0 0 1.5707963267948966\n11.5 12.5 1 0 0 0 0 1.5707963267948966\n12.5 10.5 1 1 0 0 0 3.141592653589793\n99 100 0 0 0 0 0 0\n",
    );
    let report = dir.join("report");
    let v = json_ok(&slam(&[
        "eval",
        "relations",
        &rel,
        &tum,
        "--report",
        report.to_str().unwrap(),
        "--json",
    ]));
    for key in ["trans_mean", "trans_std", "rot_mean_deg", "rot_std_deg", "n"] {
        assert!(v.get(key).is_some(), "{key} missing in {v}");
    }
    assert_eq!((v["n"].as_u64(), v["n_unmatched"].as_u64()), (Some(3), Some(1)));
    assert!(
        v["trans_mean"].as_f64().unwrap() < 1e-12 && v["rot_mean_deg"].as_f64().unwrap() < 1e-9,
        "{v}"
    );
    assert!(report.join("report.md").exists() && report.join("report.json").exists());
}

#[test]
fn reports_write_json_markdown_and_pictures() {
    let dir = temp_dir("report");
    let (r, e) = (fixture("square2d", "ref.tum"), fixture("square2d", "est.tum"));
    let v = json_ok(&slam(&[
        "eval",
        "ape",
        &r,
        &e,
        "--align",
        "se2",
        "--accuracy-trans-m",
        "0.2",
        "--report",
        dir.to_str().unwrap(),
        "--json",
    ]));
    assert!(v["processing_accuracy"]["share"].as_f64().unwrap() > 0.0);
    for f in
        ["report.json", "report.md", "trajectory.png", "trajectory.svg", "error.png", "error.svg"]
    {
        assert!(dir.join(f).exists(), "{f}");
    }
    let png = std::fs::read(dir.join("trajectory.png")).unwrap();
    let img = eval::plot::decode_png(&png).unwrap();
    assert!(img.width >= 200);
    // SE(2) on planar data is SE(3): same numbers.
    let w = json_ok(&slam(&["eval", "ape", &r, &e, "--align", "se3", "--json"]));
    assert!((v["rmse"].as_f64().unwrap() - w["rmse"].as_f64().unwrap()).abs() < 1e-9);
}

#[test]
fn relations_can_be_scored_by_the_span_between_their_stamps() {
    let dir = temp_dir("relations-span");
    let tum = write(&dir, "est.tum", "10 0 0 0 0 0 0 1\n11 1 0 0 0 0 0 1\n14 4 0 0 0 0 0 1\n");
    // 10 → 11 right (span 1 s); 10 → 14 off by 0.5 m (span 4 s)
    let rel = write(&dir, "s.relations", "10 11 1 0 0 0 0 0\n10 14 3.5 0 0 0 0 0\n");
    let run = |extra: &[&str]| {
        let mut args = vec!["eval", "relations", &rel, &tum, "--json"];
        args.extend_from_slice(extra);
        json_ok(&slam(&args))
    };
    let all = run(&[]);
    assert_eq!(all["n"], 2);
    assert!((all["trans_mean"].as_f64().unwrap() - 0.25).abs() < 1e-12, "{all}");
    let short = run(&["--max-span", "2"]);
    assert_eq!((short["n"].as_u64(), short["n_outside_span"].as_u64()), (Some(1), Some(1)));
    assert!(short["trans_mean"].as_f64().unwrap() < 1e-12, "{short}");
    let long = run(&["--min-span", "2"]);
    assert!((long["trans_mean"].as_f64().unwrap() - 0.5).abs() < 1e-12, "{long}");
    fails_with(
        &["eval", "relations", &rel, &tum, "--max-span", "0.5", "--json"],
        &["no relation", "--max-span"],
    );
    fails_with(&["eval", "relations", &rel, &tum, "--max-span=-1", "--json"], &["--max-span"]);
}

fn fails_with(args: &[&str], needles: &[&str]) {
    let out = slam(args);
    assert_eq!(out.status.code(), Some(1), "{args:?}");
    assert!(out.stdout.is_empty(), "{args:?} printed on stdout");
    let err = String::from_utf8_lossy(&out.stderr);
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` not in {err}");
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = temp_dir("errors");
    let good = write(&dir, "good.tum", "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 2 0 0 0 0 0 1\n");
    let nan = write(&dir, "nan.tum", "0 0 0 0 0 0 0 1\n1 nan 0 0 0 0 0 1\n");
    let short = write(&dir, "short.tum", "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 1\n");
    let back = write(&dir, "back.tum", "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n0.5 1 0 0 0 0 0 1\n");
    let later = write(&dir, "later.tum", "100 0 0 0 0 0 0 1\n101 1 0 0 0 0 0 1\n");
    let odd = write(&dir, "odd.txt", "1 2 3\n");
    fails_with(&["eval", "ape", &good, &nan, "--json"], &["nan.tum: line 2", "not finite"]);
    fails_with(
        &["eval", "ape", &good, &short, "--format", "tum", "--json"],
        &["short.tum: line 2", "expected 8"],
    );
    fails_with(
        &["eval", "ape", &good, &back, "--json"],
        &["back.tum: line 3", "does not increase"],
    );
    fails_with(&["eval", "ape", &good, &later, "--json"], &["no common timestamps"]);
    fails_with(
        &["eval", "ape", &good, &good, "--align", "se3", "--json"],
        &["degenerate alignment", "collinear"],
    );
    fails_with(&["eval", "ape", &good, &odd, "--json"], &["odd.txt: line 1 has 3 fields"]);
    fails_with(&["eval", "rpe", &good, &good, "--delta", "1.5", "--json"], &["whole number"]);
    fails_with(&["eval", "rpe", &good, &good, "--delta", "10", "--json"], &["selects no pair"]);
    fails_with(
        &["eval", "ape", &good, "/nonexistent/x.tum", "--format", "tum", "--json"],
        &["/nonexistent/x.tum"],
    );
    let rel = write(&dir, "bad.relations", "1 2 0 0 0 0 0 x\n");
    fails_with(&["eval", "relations", &rel, &good, "--json"], &["bad.relations: line 1", "yaw"]);
    let rel = write(&dir, "far.relations", "50 60 0 0 0 0 0 0\n");
    fails_with(&["eval", "relations", &rel, &good, "--json"], &["none of the 1 relations"]);
}

#[test]
fn kitti_metric_on_a_scaled_straight_line() {
    let dir = temp_dir("kitti");
    let gt: String = (0..301).map(|k| format!("1 0 0 {k} 0 1 0 0 0 0 1 0\n")).collect();
    let est: String =
        (0..301).map(|k| format!("1 0 0 {} 0 1 0 0 0 0 1 0\n", 1.02 * k as f64)).collect();
    let (g, e) = (write(&dir, "gt.txt", &gt), write(&dir, "est.txt", &est));
    let v = json_ok(&slam(&["eval", "kitti", &g, &e, "--json"]));
    // Segments of 100 and 200 m: error 2 % of (L + 1) m over L m.
    let t = v["t_err_percent"].as_f64().unwrap();
    assert!(t > 2.0 && t < 2.03, "{v}");
    assert!(v["r_err_deg_per_m"].as_f64().unwrap().abs() < 1e-9);
    fails_with(
        &["eval", "kitti", &g, &write(&dir, "few.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n"), "--json"],
        &["same length"],
    );
}
