//! APE and RPE statistics equal evo 1.38's to 1e-9 on the committed TUM pairs, for every
//! configuration `tools/reference-fixtures/evo_fixtures.py` ran (pose relations, SE(3) and
//! Sim(3) alignment, scale only, the first N poses, frame, metre and all-pairs deltas).

use std::path::PathBuf;

use eval::{
    AlignOptions, Alignment, ApeOptions, EvalError, PoseRelation, RpeDelta, RpeOptions, ape, rpe,
};
use serde_json::Value;

mod common;
use common::read_tum;

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/evo")
}

fn relation(name: &str) -> PoseRelation {
    match name {
        "trans_part" => PoseRelation::TranslationPart,
        "angle_deg" => PoseRelation::RotationAngleDeg,
        "angle_rad" => PoseRelation::RotationAngleRad,
        "full" => PoseRelation::FullTransformation,
        "rot_part" => PoseRelation::RotationPart,
        other => panic!("unknown relation {other}"),
    }
}

const TOL: f64 = 1e-9;

fn compare(what: &str, ours: &eval::Statistics, evo: &Value, worst: &mut (f64, String)) {
    assert_eq!(ours.n as u64, evo["n"].as_u64().unwrap(), "{what}: n");
    for (key, v) in [
        ("rmse", ours.rmse),
        ("mean", ours.mean),
        ("median", ours.median),
        ("std", ours.std),
        ("min", ours.min),
        ("max", ours.max),
        ("sse", ours.sse),
    ] {
        let e = evo[key].as_f64().unwrap();
        let diff = (v - e).abs();
        if diff > worst.0 {
            *worst = (diff, format!("{what} {key}"));
        }
        assert!(diff <= TOL, "{what} {key}: ours {v} evo {e} (diff {diff:e})");
    }
}

#[test]
fn ape_and_rpe_match_evo() {
    let doc: Value = serde_json::from_str(
        &std::fs::read_to_string(fixtures().join("evo.json")).expect("fixture"),
    )
    .expect("JSON");
    let mut worst = (0.0f64, String::new());
    let mut checked = 0;
    for run in doc["runs"].as_array().unwrap() {
        let pair = run["pair"].as_str().unwrap();
        let config = run["config"].as_str().unwrap();
        let evo = &run["evo"];
        let dir = fixtures().join(pair);
        let reference = read_tum(&dir.join("ref.tum"));
        let estimate = read_tum(&dir.join("est.tum"));
        let extra: Vec<&str> =
            run["extra_args"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
        let scale = extra.contains(&"-s");
        let all_pairs = extra.contains(&"--all_pairs");
        let n_to_align = extra
            .iter()
            .position(|a| *a == "--n_to_align")
            .map(|k| extra[k + 1].parse::<usize>().unwrap());
        let rel = relation(evo["pose_relation"].as_str().unwrap());
        let d = evo["rpe_delta"].as_f64().unwrap();
        let delta = match evo["rpe_delta_unit"].as_str().unwrap() {
            "f" => RpeDelta::Frames(d as usize),
            "m" => RpeDelta::Meters(d),
            other => panic!("unit {other}"),
        };
        for (aligned, suffix) in [(false, "noalign"), (true, "align")] {
            let kind = match (aligned, scale) {
                (false, false) => Alignment::None,
                (false, true) => Alignment::ScaleOnly,
                (true, false) => Alignment::Se3,
                (true, true) => Alignment::Sim3,
            };
            let align = AlignOptions { kind, n_to_align: if aligned { n_to_align } else { None } };
            if let Some(e) = evo.get(format!("ape_{suffix}")) {
                let ours = ape(
                    &reference,
                    &estimate,
                    &ApeOptions { relation: rel, align, ..Default::default() },
                )
                .unwrap_or_else(|e| panic!("{pair} {config} ape {suffix}: {e}"));
                compare(&format!("{pair} {config} ape_{suffix}"), &ours.stats, e, &mut worst);
                checked += 1;
            }
            let e = &evo[format!("rpe_{suffix}")];
            let options =
                RpeOptions { relation: rel, delta, all_pairs, align, ..Default::default() };
            let ours = rpe(&reference, &estimate, &options)
                .unwrap_or_else(|e| panic!("{pair} {config} rpe {suffix}: {e}"));
            compare(&format!("{pair} {config} rpe_{suffix}"), &ours.stats, e, &mut worst);
            checked += 1;
        }
    }
    assert!(checked >= 120, "{checked} comparisons");
    // The largest difference (7.8e-10 on an SSE of 1.6e4) is long3d's APE aligned on its first
    // 20 poses, which lie nearly on one line, so the rotation about that line is ill-conditioned.
    eprintln!("{checked} evo comparisons, largest difference {:e} ({})", worst.0, worst.1);
}

#[test]
fn evo_refuses_the_first_side_of_the_square_and_so_do_we() {
    // evo 1.38 on square2d with --n_to_align 10: "Degenerate covariance rank, Umeyama alignment
    // is not possible" (the first 10 poses lie on one side of the square).
    let dir = fixtures().join("square2d");
    let reference = read_tum(&dir.join("ref.tum"));
    let estimate = read_tum(&dir.join("ref.tum"));
    let options = ApeOptions {
        align: AlignOptions { kind: Alignment::Se3, n_to_align: Some(10) },
        ..Default::default()
    };
    let err = ape(&reference, &estimate, &options).unwrap_err();
    assert!(matches!(err, EvalError::DegenerateAlignment { n_points: 10, needed: 2, .. }), "{err}");
    assert!(err.to_string().contains("collinear"));
}
