//! OSPA is a metric on finite sets (Schuhmacher, Vo & Vo 2008, for `1 ≤ p < ∞`): identity of
//! indiscernibles, symmetry, the triangle inequality, and bounded by the cut-off `c`.

use eval::ospa;
use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use slam_core::nalgebra::Vector2;

fn points(max: usize) -> impl Strategy<Value = Vec<Vector2<f64>>> {
    prop::collection::vec(
        (-60.0..60.0f64, -60.0..60.0f64).prop_map(|(a, b)| Vector2::new(a, b)),
        0..=max,
    )
}

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(0x0059_a3e7),
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/ospa_metric.txt",
        ))),
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config(300))]

    #[test]
    fn ospa_is_a_metric(x in points(6), y in points(6), z in points(6), c in 1.0..100.0f64, p in 1.0..3.0f64) {
        let d = |a: &[Vector2<f64>], b: &[Vector2<f64>]| ospa(a, b, c, p).unwrap().distance;
        let (dxy, dyz, dxz) = (d(&x, &y), d(&y, &z), d(&x, &z));
        // Identity: d(X, X) = 0, and d(X, Y) = 0 only for Y = X (as sets).
        prop_assert!(d(&x, &x).abs() < 1e-9);
        let mut shuffled = x.clone();
        shuffled.reverse();
        prop_assert!(d(&x, &shuffled).abs() < 1e-9);
        if dxy < 1e-12 {
            prop_assert_eq!(x.len(), y.len());
            prop_assert!(x.iter().all(|a| y.iter().any(|b| (a - b).norm() < 1e-6)));
        }
        // Symmetry.
        prop_assert!((dxy - d(&y, &x)).abs() <= 1e-9 * (1.0 + dxy));
        // Triangle inequality.
        prop_assert!(dxz <= dxy + dyz + 1e-9 * (1.0 + c), "{dxz} > {dxy} + {dyz}");
        // Bounded by c, and = c against the empty set.
        prop_assert!((0.0..=c + 1e-12).contains(&dxy));
        if !x.is_empty() {
            prop_assert!((d(&x, &[]) - c).abs() < 1e-12);
        }
    }
}

/// Distinct sets of the same size are at a positive distance (the identity, the other way).
#[test]
fn distinct_sets_are_apart() {
    let x = [Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0)];
    let y = [Vector2::new(0.0, 0.0), Vector2::new(10.0, 1e-3)];
    let d = ospa(&x, &y, 100.0, 1.0).unwrap().distance;
    assert!((d - 5e-4).abs() < 1e-12, "{d}");
}
