//! The `slam` binary's contract while its capabilities are being built: `--help` lists every
//! subcommand of architecture.md §7, and each one that is not built yet exits with status 2,
//! names the missing capability on stderr and prints nothing on stdout.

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
fn unbuilt_commands_exit_2_and_name_what_is_missing() {
    let cases: &[(&[&str], &str)] = &[
        (&["optimize", "x.g2o", "--json"], "pgo-core"),
        (&["preint", "--csv", "x.csv", "--json"], "imu-preint"),
        (
            &[
                "deskew", "--scan", "s.csv", "--twist", "1", "0", "0", "0", "0", "1", "--out",
                "o.csv",
            ],
            "deskew",
        ),
        (&["track", "--scenario", "s.json"], "rfs-cbmember"),
        (&["sim", "--scenario", "office", "--seed", "1", "--out", "d"], "slam-sim"),
        (&["dataset", "info", "x.clf"], "slam-datasets"),
        (&["eval", "ape", "a.tum", "b.tum", "--align", "se3"], "eval"),
        (&["eval", "rpe", "a.tum", "b.tum"], "eval"),
        (&["eval", "relations", "r.relations", "b.tum"], "eval"),
        (&["run", "x.clf", "--out", "d"], "slam-pipeline"),
    ];
    for (args, capability) in cases {
        let out = slam(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(out.stdout.is_empty(), "{args:?} printed on stdout");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("not available yet") && err.contains(capability), "{args:?}: {err}");
    }
}

#[test]
fn bad_arguments_are_usage_errors() {
    let out = slam(&["optimize", "x.g2o", "--solver", "simplex"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("simplex"));
    let out = slam(&["frobnicate"]);
    assert_eq!(out.status.code(), Some(2));
}
