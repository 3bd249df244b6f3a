//! `cargo xtask bench lie`: nanoseconds per call of the Lie-group maps. One measurement run;
//! with `--json` the last stdout line is one JSON object (xtask takes medians over runs).

use std::hint::black_box;
use std::time::Instant;

use slam_core::lie::{LieGroup, Se3, So3};
use slam_core::nalgebra::{Vector3, Vector6};

/// Nanoseconds per call of `f` over inputs cycling through `inputs`, timed over about 50 ms.
fn ns_per_call<T, R>(inputs: &[T], mut f: impl FnMut(&T) -> R) -> f64 {
    let mut n = 1usize;
    loop {
        let start = Instant::now();
        for i in 0..n {
            black_box(f(black_box(&inputs[i % inputs.len()])));
        }
        let dt = start.elapsed().as_secs_f64();
        if dt > 0.05 {
            return dt * 1e9 / n as f64;
        }
        n *= 2;
    }
}

fn main() {
    let json = std::env::args().any(|a| a == "--json");
    // Deterministic inputs spread over the rotation range (a Weyl sequence on the sphere).
    let twists: Vec<Vector6<f64>> = (0..64)
        .map(|k| {
            let k = k as f64;
            let axis = Vector3::new((k * 0.618).sin(), (k * 1.414).cos(), (k * 0.333).sin() + 0.1)
                .normalize();
            let w = axis * (3.1 * ((k * 0.754877) % 1.0));
            Vector6::new(w.x, w.y, w.z, k.sin() * 3.0, k.cos() * 2.0, 0.5)
        })
        .collect();
    let rots: Vec<So3> =
        twists.iter().map(|x| So3::exp(&x.fixed_rows::<3>(0).into_owned())).collect();
    let poses: Vec<Se3> = twists.iter().map(Se3::exp).collect();
    let rvecs: Vec<Vector3<f64>> =
        twists.iter().map(|x| x.fixed_rows::<3>(0).into_owned()).collect();

    let results = [
        ("so3_exp_ns", ns_per_call(&rvecs, So3::exp)),
        ("so3_log_ns", ns_per_call(&rots, |r| r.log())),
        ("so3_right_jacobian_ns", ns_per_call(&rvecs, So3::right_jacobian)),
        ("se3_exp_ns", ns_per_call(&twists, Se3::exp)),
        ("se3_log_ns", ns_per_call(&poses, |p| p.log())),
        ("se3_compose_ns", ns_per_call(&poses, |p| p.compose(&poses[3]))),
        ("se3_right_jacobian_ns", ns_per_call(&twists, Se3::right_jacobian)),
        (
            "se3_log_between_with_jacobians_ns",
            ns_per_call(&poses, |p| p.log_between_with_jacobians(&poses[5])),
        ),
    ];
    if !json {
        for (k, v) in &results {
            eprintln!("{k:>36}: {v:8.1}");
        }
    }
    let body: Vec<String> = results.iter().map(|(k, v)| format!("\"{k}\": {v:.3}")).collect();
    println!("{{\"bench\": \"lie\", {}}}", body.join(", "));
}
