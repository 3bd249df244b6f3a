//! `slam track` (architecture.md §7) on Vo et al.'s linear scenario: the contract's JSON keys,
//! and the GM-CBMeMBer's mean OSPA(100, 1) against Stone Soup's GM-PHD on exactly the same data
//! (`$SLAM_DATA/tracking/vo2009_seed0.json` and the committed fixtures of
//! `tools/reference-fixtures/tracking_fixtures.py`: seeds 1-4 at λ = 10, seeds 0-4 at λ = 30).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn slam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slam")).args(args).output().expect("the slam binary runs")
}

fn json_of(out: &Output) -> Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8(out.stdout.clone()).expect("utf-8");
    assert_eq!(stdout.lines().count(), 1, "exactly one JSON object on stdout: {stdout}");
    serde_json::from_str(&stdout).expect("JSON")
}

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/tracking")
}

/// Runs `slam track` and returns (mean OSPA, mean |N̂ − N|), checking the keys.
fn track(path: &Path) -> (f64, f64) {
    let out = slam(&["track", "--scenario", path.to_str().expect("utf-8 path"), "--json"]);
    let v = json_of(&out);
    for key in ["steps", "mean_ospa", "ospa", "cardinality", "step_ms"] {
        assert!(v.get(key).is_some(), "missing key {key}");
    }
    let steps = v["steps"].as_u64().expect("steps") as usize;
    assert_eq!(v["ospa"].as_array().expect("ospa").len(), steps);
    assert_eq!(v["cardinality"].as_array().expect("cardinality").len(), steps);
    assert!(
        v["ospa"]
            .as_array()
            .expect("ospa")
            .iter()
            .all(|o| (0.0..=100.0).contains(&o.as_f64().expect("number")))
    );
    (
        v["mean_ospa"].as_f64().expect("mean_ospa"),
        v["mean_abs_cardinality_error"].as_f64().expect("error"),
    )
}

/// Measured ratios of our mean OSPA to GM-PHD's (`slam track`'s configuration: the toolbox's
/// defaults with `pool_legacy`): 0.782 on seed 0 (11.588 m against 14.820 m, mean |N̂ − N|
/// 0.15), 0.747-0.904 on seeds 1-4 at λ = 10, 0.660-0.801 at λ = 30, 0.777 on average over the
/// nine fixtures (the published filter without pooling: 0.848, 0.882-0.922, 0.742-0.865,
/// 0.852). The issue's target is 0.8 on seed 0 (the first test); this one guards the rest:
/// 0.92 on every fixture and 0.79 on average.
const RATIO_BOUND: f64 = 0.92;

#[test]
fn beats_stone_soup_gmphd_on_the_shared_scenario() {
    let root = match slam_testkit::dataset("tracking/vo2009_seed0.json") {
        Ok(root) => root,
        Err(skip) => return eprintln!("{skip}"),
    };
    let (ospa, card) = track(&root.join("tracking/vo2009_seed0.json"));
    eprintln!("vo2009_seed0: mean OSPA {ospa:.3} m (GM-PHD 14.820), mean |N̂ − N| {card:.3}");
    assert!(ospa <= 0.8 * 14.820_382_363_010_065, "{ospa}");
    assert!(card < 0.2, "{card}");
}

#[test]
fn beats_stone_soup_gmphd_on_every_fixture() {
    let text = std::fs::read_to_string(fixtures().join("gmphd_stonesoup.json")).expect("fixture");
    let reference: Value = serde_json::from_str(&text).expect("JSON");
    let runs = reference["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 9);
    let mut ratios = Vec::new();
    for run in runs {
        let name = run["scenario"].as_str().expect("name");
        let gmphd = run["mean_ospa"].as_f64().expect("mean_ospa");
        let (ospa, card) = track(&fixtures().join(name));
        eprintln!(
            "{name}: mean OSPA {ospa:.3} m (GM-PHD {gmphd:.3}, ratio {:.3}), mean |N̂ − N| {card:.3}",
            ospa / gmphd
        );
        assert!(ospa <= RATIO_BOUND * gmphd, "{name}: {ospa} against {gmphd}");
        assert!(card < 0.3, "{name}: cardinality error {card}");
        ratios.push(ospa / gmphd);
    }
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    assert!(mean <= 0.79, "mean ratio {mean}");
}

#[test]
fn a_bad_scenario_names_the_file() {
    let dir = std::env::temp_dir().join(format!("slam-cli-track-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("bad.json");
    std::fs::write(&path, r#"{"seed": 0}"#).expect("write");
    let out = slam(&["track", "--scenario", path.to_str().expect("utf-8"), "--json"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.json"), "{err}");
}
