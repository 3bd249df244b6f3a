//! Tests of the sparse smallest-eigenpair solver against nalgebra's dense eigen-solver.

use faer::sparse::{SparseColMat, Triplet};
use nalgebra::DMatrix;
use pgo_core::eigen::{EigenError, EigenOptions, SmallestEigen, Storage, smallest_eigenvalue};
use rand::Rng;

/// Sparse matrix from (row, col, value) triplets (duplicates summed).
fn sparse(n: usize, entries: &[(usize, usize, f64)]) -> SparseColMat<usize, f64> {
    let triplets: Vec<Triplet<usize, usize, f64>> =
        entries.iter().map(|&(r, c, v)| Triplet::new(r, c, v)).collect();
    SparseColMat::try_new_from_triplets(n, n, &triplets).expect("valid triplets")
}

/// Symmetric entries: each off-diagonal `(i, j, v)` is mirrored.
fn symmetric(entries: &[(usize, usize, f64)]) -> Vec<(usize, usize, f64)> {
    let mut out = Vec::with_capacity(2 * entries.len());
    for &(i, j, v) in entries {
        out.push((i, j, v));
        if i != j {
            out.push((j, i, v));
        }
    }
    out
}

fn dense(n: usize, entries: &[(usize, usize, f64)]) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(n, n);
    for &(i, j, v) in entries {
        m[(i, j)] += v;
    }
    m
}

fn dense_min(m: &DMatrix<f64>) -> f64 {
    m.symmetric_eigenvalues().iter().copied().fold(f64::INFINITY, f64::min)
}

fn spectral_norm(m: &DMatrix<f64>) -> f64 {
    m.symmetric_eigenvalues().iter().fold(0.0, |a: f64, v| a.max(v.abs()))
}

/// Checks the eigenpair against the dense reference: value, unit norm, and the residual
/// recomputed densely.
fn check(result: &SmallestEigen, m: &DMatrix<f64>, label: &str) {
    let expected = dense_min(m);
    let scale = spectral_norm(m).max(1e-300);
    assert!(result.converged, "{label}: not converged after {} iterations", result.iterations);
    assert!(
        (result.value - expected).abs() <= 1e-8 * scale,
        "{label}: λ_min {} vs dense {} (‖S‖ = {scale})",
        result.value,
        expected
    );
    let v = nalgebra::DVector::from_column_slice(&result.vector);
    assert!((v.norm() - 1.0).abs() < 1e-12, "{label}: not unit");
    let residual = (m * &v - &v * result.value).norm();
    assert!(residual <= 1e-8 * scale, "{label}: dense residual {residual}");
    assert!((residual - result.residual_norm).abs() <= 1e-10 * scale);
    assert!(result.norm_estimate >= scale * (1.0 - 1e-12), "{label}: Gershgorin bound");
}

/// Random sparse symmetric matrix with about `per_row` off-diagonal entries per row;
/// `diagonal_shift` added to the diagonal.
fn random_symmetric(
    n: usize,
    per_row: usize,
    diagonal_shift: f64,
    seed: u64,
) -> Vec<(usize, usize, f64)> {
    let mut rng = slam_testkit::rng(seed);
    let mut upper = Vec::new();
    for i in 0..n {
        upper.push((i, i, rng.random_range(-1.0..1.0) + diagonal_shift));
        for _ in 0..per_row / 2 {
            let j = rng.random_range(0..n);
            if j != i {
                upper.push((i.min(j), i.max(j), rng.random_range(-1.0..1.0)));
            }
        }
    }
    symmetric(&upper)
}

#[test]
fn random_spd_and_indefinite_match_dense() {
    let options = EigenOptions::default();
    for (case, &n) in [50usize, 97, 160, 300].iter().enumerate() {
        for (kind, shift) in [("indefinite", 0.0), ("spd", 8.0)] {
            let seed = 100 + case as u64;
            let entries = random_symmetric(n, 6, shift, seed);
            let m = dense(n, &entries);
            if kind == "spd" {
                assert!(dense_min(&m) > 0.0, "test matrix should be SPD");
            } else {
                assert!(dense_min(&m) < 0.0, "test matrix should be indefinite");
            }
            let s = sparse(n, &entries);
            let result = smallest_eigenvalue(s.as_ref(), &options).unwrap();
            check(&result, &m, &format!("{kind} n={n}"));
        }
    }
}

#[test]
fn block_sizes_one_to_four_agree() {
    let n = 120;
    let entries = random_symmetric(n, 6, 0.0, 7);
    let m = dense(n, &entries);
    let s = sparse(n, &entries);
    for block_size in 1..=4 {
        let options = EigenOptions { block_size, ..EigenOptions::default() };
        let result = smallest_eigenvalue(s.as_ref(), &options).unwrap();
        check(&result, &m, &format!("block {block_size}"));
    }
}

/// Weighted Laplacian of a 2-D grid graph plus a few random chords.
fn laplacian(rows: usize, cols: usize, seed: u64) -> (usize, Vec<(usize, usize, f64)>) {
    let mut rng = slam_testkit::rng(seed);
    let n = rows * cols;
    let mut edges = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            let i = r * cols + c;
            if c + 1 < cols {
                edges.push((i, i + 1));
            }
            if r + 1 < rows {
                edges.push((i, i + cols));
            }
        }
    }
    for _ in 0..n / 10 {
        let (i, j) = (rng.random_range(0..n), rng.random_range(0..n));
        if i != j {
            edges.push((i, j));
        }
    }
    let mut entries = Vec::new();
    for (i, j) in edges {
        let w = rng.random_range(0.5..2.0);
        entries.extend([(i, i, w), (j, j, w), (i, j, -w), (j, i, -w)]);
    }
    (n, entries)
}

#[test]
fn graph_laplacian_is_singular_with_constant_null_vector() {
    let (n, entries) = laplacian(12, 15, 11);
    let m = dense(n, &entries);
    let s = sparse(n, &entries);
    let result = smallest_eigenvalue(s.as_ref(), &EigenOptions::default()).unwrap();
    check(&result, &m, "laplacian");
    let scale = spectral_norm(&m);
    assert!(result.value.abs() <= 1e-8 * scale, "λ_min = {}", result.value);
    let alignment: f64 = result.vector.iter().sum::<f64>() / (n as f64).sqrt();
    assert!((alignment.abs() - 1.0).abs() < 1e-8, "eigenvector not ∝ 1: |⟨v, 1⟩|/√n = {alignment}");
}

#[test]
fn laplacian_with_negative_rank_one_perturbation() {
    let (n, mut entries) = laplacian(12, 15, 12);
    // S = L − α u uᵀ with a sparse u: λ_min < 0.
    let u = [(3usize, 1.0), (40, -0.5), (77, 0.7), (150, 0.3)];
    let alpha = 0.05;
    for &(i, ui) in &u {
        for &(j, uj) in &u {
            entries.push((i, j, -alpha * ui * uj));
        }
    }
    let m = dense(n, &entries);
    assert!(dense_min(&m) < -1e-6);
    let s = sparse(n, &entries);
    let result = smallest_eigenvalue(s.as_ref(), &EigenOptions::default()).unwrap();
    check(&result, &m, "perturbed laplacian");
    assert!(result.value < 0.0);
}

#[test]
fn block_diagonal_with_known_minimum() {
    // 2×2 blocks [[a, c], [c, a]] with eigenvalues a ± c; plus 3×3 blocks 2I + t·J-ish.
    let mut entries = Vec::new();
    let mut known = f64::INFINITY;
    let mut offset = 0;
    for b in 0..40 {
        let a = 1.0 + 0.1 * b as f64;
        let c = 0.9 - 0.02 * b as f64;
        entries.extend([
            (offset, offset, a),
            (offset + 1, offset + 1, a),
            (offset, offset + 1, c),
            (offset + 1, offset, c),
        ]);
        known = known.min(a - c.abs());
        offset += 2;
    }
    for b in 0..20 {
        // 3×3 block d·I + e·(11ᵀ): eigenvalues d (twice) and d + 3e.
        let d = 0.5 + 0.05 * b as f64;
        let e = -0.1 + 0.01 * b as f64;
        for i in 0..3 {
            for j in 0..3 {
                let v = if i == j { d + e } else { e };
                entries.push((offset + i, offset + j, v));
            }
        }
        known = known.min(d).min(d + 3.0 * e);
        offset += 3;
    }
    let n = offset;
    let m = dense(n, &entries);
    assert!((dense_min(&m) - known).abs() < 1e-12);
    let s = sparse(n, &entries);
    let result = smallest_eigenvalue(s.as_ref(), &EigenOptions::default()).unwrap();
    check(&result, &m, "block diagonal");
    assert!((result.value - known).abs() <= 1e-9);
}

#[test]
fn one_by_one_and_two_by_two() {
    let s = sparse(1, &[(0, 0, 3.5)]);
    let r = smallest_eigenvalue(s.as_ref(), &EigenOptions::default()).unwrap();
    assert!(r.converged);
    assert!((r.value - 3.5).abs() < 1e-15);
    assert!((r.vector[0].abs() - 1.0).abs() < 1e-15);

    let entries = [(0, 0, 2.0), (1, 1, 2.0), (0, 1, 1.0), (1, 0, 1.0)];
    let s = sparse(2, &entries);
    for block_size in [1, 2, 4] {
        let options = EigenOptions { block_size, ..EigenOptions::default() };
        let r = smallest_eigenvalue(s.as_ref(), &options).unwrap();
        assert!(r.converged, "block {block_size}");
        assert!((r.value - 1.0).abs() < 1e-12, "block {block_size}: {}", r.value);
        assert!((r.vector[0] + r.vector[1]).abs() < 1e-10);
    }
}

#[test]
fn zero_matrix() {
    let s = sparse(5, &[(2, 2, 0.0)]);
    let r = smallest_eigenvalue(s.as_ref(), &EigenOptions::default()).unwrap();
    assert!(r.converged);
    assert_eq!(r.value, 0.0);
}

#[test]
fn upper_storage_matches_full() {
    let n = 90;
    let full = random_symmetric(n, 6, 0.0, 21);
    let upper: Vec<_> = full.iter().copied().filter(|&(i, j, _)| i <= j).collect();
    let m = dense(n, &full);
    let options = EigenOptions { storage: Storage::Upper, ..EigenOptions::default() };
    let r = smallest_eigenvalue(sparse(n, &upper).as_ref(), &options).unwrap();
    check(&r, &m, "upper");
    // Upper storage ignores entries below the diagonal.
    let r_full_input = smallest_eigenvalue(sparse(n, &full).as_ref(), &options).unwrap();
    assert_eq!(r.value, r_full_input.value);
}

#[test]
fn full_storage_uses_symmetric_part() {
    // An asymmetric input is treated as (S + Sᵀ)/2.
    let entries = [(0, 0, 1.0), (1, 1, 1.0), (0, 1, 2.0)];
    let r = smallest_eigenvalue(sparse(2, &entries).as_ref(), &EigenOptions::default()).unwrap();
    assert!((r.value - 0.0).abs() < 1e-12, "{}", r.value);
}

#[test]
fn shift_invariance() {
    let (n, entries) = laplacian(10, 10, 31);
    let sigma = 3.0;
    let mut shifted = entries.clone();
    shifted.extend((0..n).map(|i| (i, i, sigma)));
    let options = EigenOptions::default();
    let a = smallest_eigenvalue(sparse(n, &entries).as_ref(), &options).unwrap();
    let b = smallest_eigenvalue(sparse(n, &shifted).as_ref(), &options).unwrap();
    assert!(a.converged && b.converged);
    assert!((b.value - sigma - a.value).abs() < 1e-8 * b.norm_estimate);
    // Same Krylov-type subspaces: the iteration counts agree up to the stopping test's
    // dependence on the (shifted) norm estimate.
    assert!(b.iterations <= a.iterations + 2, "{} vs {}", b.iterations, a.iterations);
}

#[test]
fn deterministic_and_seed_dependent_start() {
    let n = 80;
    let entries = random_symmetric(n, 6, 0.0, 41);
    let s = sparse(n, &entries);
    let options = EigenOptions::default();
    let a = smallest_eigenvalue(s.as_ref(), &options).unwrap();
    let b = smallest_eigenvalue(s.as_ref(), &options).unwrap();
    assert_eq!(a, b);
    let c = smallest_eigenvalue(s.as_ref(), &EigenOptions { seed: 99, ..options }).unwrap();
    assert!((a.value - c.value).abs() < 1e-8 * a.norm_estimate);
}

#[test]
fn non_convergence_is_reported_not_an_error() {
    let (n, entries) = laplacian(15, 15, 51);
    let options = EigenOptions {
        max_iterations: 2,
        tolerance: 1e-14,
        block_size: 1,
        ..EigenOptions::default()
    };
    let r = smallest_eigenvalue(sparse(n, &entries).as_ref(), &options).unwrap();
    assert!(!r.converged);
    assert_eq!(r.iterations, 2);
    assert_eq!(r.vector.len(), n);
    assert!(r.value.is_finite() && r.residual_norm > 0.0);
}

#[test]
fn errors() {
    let options = EigenOptions::default();
    let rect = SparseColMat::<usize, f64>::try_new_from_triplets(3, 4, &[Triplet::new(0, 0, 1.0)])
        .unwrap();
    assert_eq!(
        smallest_eigenvalue(rect.as_ref(), &options),
        Err(EigenError::NotSquare { nrows: 3, ncols: 4 })
    );
    let empty = SparseColMat::<usize, f64>::try_new_from_triplets(0, 0, &[]).unwrap();
    assert_eq!(smallest_eigenvalue(empty.as_ref(), &options), Err(EigenError::Empty));
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let s = sparse(3, &[(0, 0, 1.0), (2, 1, bad), (1, 2, 1.0)]);
        match smallest_eigenvalue(s.as_ref(), &options) {
            Err(EigenError::NonFinite { row: 2, col: 1, .. }) => {}
            other => panic!("expected NonFinite, got {other:?}"),
        }
    }
    let s = sparse(2, &[(0, 0, 1.0), (1, 1, 2.0)]);
    for bad in [
        EigenOptions { block_size: 0, ..EigenOptions::default() },
        EigenOptions { block_size: 17, ..EigenOptions::default() },
        EigenOptions { tolerance: 0.0, ..EigenOptions::default() },
        EigenOptions { tolerance: f64::NAN, ..EigenOptions::default() },
    ] {
        assert!(matches!(
            smallest_eigenvalue(s.as_ref(), &bad),
            Err(EigenError::InvalidOptions(_))
        ));
    }
}

/// Connection Laplacian (3×3 blocks) of a `side × side` grid with consistent random
/// rotations: PSD with a 3-fold zero eigenvalue, like `S` at a certified SE-Sync optimum.
fn connection_laplacian(side: usize, seed: u64) -> (usize, Vec<(usize, usize, f64)>) {
    use nalgebra::{Matrix3, Rotation3, Vector3};
    let mut rng = slam_testkit::rng(seed);
    let nodes = side * side;
    let rotations: Vec<Matrix3<f64>> = (0..nodes)
        .map(|_| {
            let axis = Vector3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            );
            Rotation3::from_scaled_axis(axis).into_inner()
        })
        .collect();
    let mut entries = Vec::new();
    let mut add = |i: usize, j: usize, kappa: f64| {
        let rij = rotations[i].transpose() * rotations[j];
        for a in 0..3 {
            entries.push((3 * i + a, 3 * i + a, kappa));
            entries.push((3 * j + a, 3 * j + a, kappa));
            for b in 0..3 {
                entries.push((3 * i + a, 3 * j + b, -kappa * rij[(a, b)]));
                entries.push((3 * j + b, 3 * i + a, -kappa * rij[(a, b)]));
            }
        }
    };
    for r in 0..side {
        for c in 0..side {
            let i = r * side + c;
            if c + 1 < side {
                add(i, i + 1, 1.0);
            }
            if r + 1 < side {
                add(i, i + side, 1.0);
            }
        }
    }
    (3 * nodes, entries)
}

#[test]
fn connection_laplacian_small_has_threefold_zero() {
    let (n, entries) = connection_laplacian(8, 61);
    let m = dense(n, &entries);
    let s = sparse(n, &entries);
    let r = smallest_eigenvalue(s.as_ref(), &EigenOptions::default()).unwrap();
    check(&r, &m, "connection laplacian");
}
