//! SE-Sync on the benchmark graphs of `$SLAM_DATA/g2o`: every one is certified globally
//! optimal, and the optimal costs match the values published by Rosen et al. (IJRR 2019,
//! Tables 1–2; `../shared/datasets/README.md`) to 4 significant digits — manhattan excepted,
//! see below — at rank d, without climbing the staircase.

use std::path::PathBuf;

use pgo_core::g2o::{ReadOptions, complete_initial_guess, read_g2o_file};
use pgo_core::sesync::{SeSyncOptions, SeSyncProblem, solve};

fn data_dir() -> Option<PathBuf> {
    let dir = match std::env::var_os("SLAM_DATA") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets"),
    };
    if dir.join("g2o").is_dir() {
        Some(dir)
    } else {
        eprintln!("skipped: no g2o datasets at {} (set SLAM_DATA)", dir.display());
        None
    }
}

/// Whether `x` rounds to `published` at 4 significant digits.
fn four_digits(x: f64, published: f64) -> bool {
    let e = published.abs().log10().floor() as i32 - 3;
    (x / 10f64.powi(e)).round() == (published / 10f64.powi(e)).round()
}

#[test]
fn benchmark_graphs_are_certified_at_the_published_optima() {
    let Some(dir) = data_dir() else { return };
    // (file, published optimum). kitti_00: Cartan-Sync's half-value 6.285e1, doubled.
    let cases = [
        ("2d/intel", 5.235e1),
        ("2d/CSAIL", 3.170e1),
        ("2d/kitti_00", 1.257e2),
        ("3d/sphere2500", 1.687e3),
        ("3d/torus3D", 2.423e4),
        ("3d/parking-garage", 1.263e0),
        ("2d/manhattan", 6.432e3),
    ];
    for (name, published) in cases {
        let mut g = read_g2o_file(dir.join(format!("g2o/{name}.g2o")), &ReadOptions::default())
            .expect("parses");
        complete_initial_guess(&mut g).expect("guess");
        let p = SeSyncProblem::from_g2o(&g).expect("pose graph");
        let s = solve(&p, &SeSyncOptions::default()).expect("solves");
        let c = &s.certificate;
        eprintln!(
            "{name}: F* {:.7e} (published {published:e}) certified {} λ_min {:.2e} η {:.2e}",
            s.cost, c.certified, c.lambda_min, c.tolerance
        );
        assert!(c.certified, "{name}: λ_min {} η {}", c.lambda_min, c.tolerance);
        // Certified at rank d from the chordal start: the staircase never climbs here.
        assert_eq!((s.rank, s.staircase.len()), (p.dimension(), 1), "{name}");
        assert!(c.lambda_min >= -c.tolerance && c.eigen_converged, "{name}");
        if name == "2d/manhattan" {
            // Certified at 6431.39 (6.431e3), 9e-5 below the published 6.432e3; Cartan-Sync's
            // half-value 3.216e3 agrees with ours (3215.70). A lower certified value cannot
            // be beaten, so the published figure is taken to be rounded up or from a run
            // stopped short of the optimum.
            assert!(s.cost < published && (published - s.cost) / published < 2e-4, "{}", s.cost);
            assert!(four_digits(s.cost / 2.0, 3.216e3), "{}", s.cost);
        } else {
            assert!(four_digits(s.cost, published), "{name}: {} vs {published}", s.cost);
        }
    }
}
