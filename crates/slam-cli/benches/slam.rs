//! `cargo xtask bench slam`: wall time and real-time factor of `slam run` (default
//! configuration) on every shared log with lloa-pgo, `$SLAM_DATA/carmen/intel.clf.bz2` and
//! `aces.clf.bz2`, and on the built-in scenarios `sim:office` and `sim:fast` (120 s each, their
//! sweeps deskewed) with lloa-pgo and with lloa-imupi-pgo. One measurement run; with `--json`
//! the last stdout line is one JSON object `{"logs": [{log, variant, duration_s, wall_s,
//! realtime_factor, keyframes, loop_closures, scan_time_ms: {p50, p99, max}, ate_rmse_m,
//! deskew}]}` (`ate_rmse_m` null without truth; xtask
//! takes medians over runs). Each log runs the release `slam` binary as a user would, in one
//! process, single-threaded pipeline; `wall_s` is the binary's own pipeline time (reading and
//! decompressing the log included, writing the outputs not).

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::{Value, json};

const LOGS: &[&str] = &["intel", "aces"];
const SCENARIOS: &[&str] = &["sim:office", "sim:fast"];

fn data_dir() -> PathBuf {
    match std::env::var_os("SLAM_DATA") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets"),
    }
}

fn main() {
    let json = std::env::args().any(|a| a == "--json");
    let out_root = std::env::temp_dir().join(format!("slam-bench-{}", std::process::id()));
    let mut logs = Vec::new();
    let mut datasets: Vec<(&str, PathBuf, &str)> = Vec::new();
    for log in LOGS {
        let path = data_dir().join("carmen").join(format!("{log}.clf.bz2"));
        if !path.is_file() {
            eprintln!("bench slam: {} is missing; skipped", path.display());
            continue;
        }
        datasets.push((log, path, "lloa-pgo"));
    }
    for s in SCENARIOS {
        for variant in ["lloa-pgo", "lloa-imupi-pgo"] {
            datasets.push((s, PathBuf::from(s), variant));
        }
    }
    for (log, path, variant) in datasets {
        let out = out_root.join(format!("{}-{variant}", log.replace(':', "-")));
        let result = Command::new(env!("CARGO_BIN_EXE_slam"))
            .args(["--json", "run"])
            .arg(&path)
            .args(["--variant", variant, "--out"])
            .arg(&out)
            .output()
            .expect("the slam binary runs");
        if !result.status.success() {
            eprintln!("{}", String::from_utf8_lossy(&result.stderr));
            panic!("slam run failed on {}", path.display());
        }
        let text = String::from_utf8_lossy(&result.stdout);
        let report: Value = serde_json::from_str(text.trim()).expect("one JSON object");
        logs.push(json!({
            "log": log,
            "variant": variant,
            "duration_s": report["duration_s"],
            "wall_s": report["wall_s"],
            "realtime_factor": report["realtime_factor"],
            "keyframes": report["keyframes"],
            "loop_closures": report["loop_closures"],
            "scan_time_ms": report["scan_time_ms"],
            "ate_rmse_m": report["ate_rmse_m"],
            "deskew": report["deskew"],
        }));
        if !json {
            eprintln!(
                "{log} {variant}: {} s of data in {} s, {}× real time",
                report["duration_s"], report["wall_s"], report["realtime_factor"]
            );
        }
    }
    let _ = std::fs::remove_dir_all(&out_root);
    println!("{}", json!({ "logs": logs }));
}
