//! `slam optimize --certify`: SE-Sync's cost and certificate in the JSON, the geodesic
//! optimisation seeded with the certified solution, landmark graphs refused; and
//! `--marginals FILE`.

use std::process::Command;

fn slam(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_slam")).args(args).output().expect("slam runs")
}

fn temp_graph(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("slam-cli-certify-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(format!("{name}.g2o"));
    std::fs::write(&path, text).expect("write");
    path
}

/// A planar loop of four poses with a poor initial guess.
const LOOP: &str = "\
VERTEX_SE2 0 0 0 0
VERTEX_SE2 1 1.3 -0.4 2.5
VERTEX_SE2 2 0.2 1.9 -2.0
VERTEX_SE2 3 -0.6 0.3 0.4
EDGE_SE2 0 1 1 0 1.5707963 100 0 0 100 0 400
EDGE_SE2 1 2 1 0.05 1.5707963 100 0 0 100 0 400
EDGE_SE2 2 3 1 0 1.60 100 0 0 100 0 400
EDGE_SE2 3 0 1 0 1.5707963 100 0 0 100 0 400
EDGE_SE2 0 2 1 1 3.14 50 0 0 50 0 200
";

#[test]
fn certify_reports_the_sesync_cost_and_seeds_the_geodesic_optimisation() {
    let input = temp_graph("loop", LOOP);
    let out = slam(&["optimize", input.to_str().unwrap(), "--certify", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["certified"], true, "{v}");
    let sesync = v["sesync_cost"].as_f64().expect("sesync_cost");
    assert!(sesync > 0.0 && sesync.is_finite());
    let lambda = v["lambda_min"].as_f64().expect("lambda_min");
    assert!(lambda >= -v["certificate_tolerance"].as_f64().unwrap(), "{v}");
    // Seeded with the global SE-Sync solution, the geodesic cost starts near its optimum:
    // no higher than the plain run from the file's poor guess ends.
    let plain = slam(&["optimize", input.to_str().unwrap(), "--json"]);
    let p: serde_json::Value = serde_json::from_slice(&plain.stdout).expect("JSON");
    assert!(p["certified"].is_null() && p["sesync_cost"].is_null());
    let seeded = v["final_cost"].as_f64().unwrap();
    assert!(seeded <= p["final_cost"].as_f64().unwrap() * (1.0 + 1e-9), "{v} vs {p}");
    assert!(v["initial_cost"].as_f64().unwrap() < p["initial_cost"].as_f64().unwrap());
}

#[test]
fn certify_refuses_landmark_graphs_naming_the_line() {
    let text = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_XY 5 1 1\n\
                EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2_XY 0 5 1 1 1 0 1\n";
    let input = temp_graph("landmarks", text);
    let out = slam(&["optimize", input.to_str().unwrap(), "--certify", "--json"]);
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 5") && err.contains("landmark"), "{err}");
}

#[test]
fn marginals_are_written_for_every_free_variable() {
    let input = temp_graph("marginals", LOOP);
    let path = input.with_file_name("marginals.json");
    let out = slam(&[
        "optimize",
        input.to_str().unwrap(),
        "--marginals",
        path.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert!(v["marginals_s"].as_f64().unwrap() >= 0.0);
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).expect("written")).expect("JSON");
    assert_eq!(doc["fixed"], serde_json::json!([0]));
    let entries = doc["marginals"].as_array().expect("array");
    assert_eq!(entries.iter().map(|e| e["id"].as_u64().unwrap()).collect::<Vec<_>>(), [1, 2, 3]);
    for e in entries {
        assert_eq!(e["kind"], "SE2");
        let c: Vec<Vec<f64>> = serde_json::from_value(e["covariance"].clone()).unwrap();
        assert_eq!(c.len(), 3);
        for (i, row) in c.iter().enumerate() {
            assert!(row[i] > 0.0);
            for (j, x) in row.iter().enumerate() {
                assert!((x - c[j][i]).abs() <= 1e-15 * x.abs().max(1e-300), "not symmetric");
            }
        }
    }
}
