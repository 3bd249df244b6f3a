//! Smallest eigenpair of a large sparse symmetric matrix, for the SE-Sync optimality
//! certificate (theory.md §E.6: a candidate is globally optimal when `λ_min(Q̃ − Λ) ≥ −η`).
//!
//! # Method: LOBPCG
//!
//! [`smallest_eigenvalue`] runs the locally optimal block preconditioned conjugate gradient
//! method (Knyazev, SIAM J. Sci. Comput. 23(2), 2001) without a preconditioner, in the
//! robust orthonormal-basis form of Hetmaniuk & Lehoucq (J. Comput. Phys. 218, 2006):
//! every iteration
//!
//! 1. builds the trial basis `[X, R, P]` (current Ritz block, its residuals `R = SX − XΘ`,
//!    and the previous search directions `P`) and orthonormalises it by classical Gram–Schmidt
//!    applied twice ("twice is enough"), *dropping* columns that are numerically dependent on
//!    the earlier ones (converged residuals, stagnating directions) — this is what keeps the
//!    method stable near convergence, where `P` and `R` become nearly parallel;
//! 2. forms `S·Q` by sparse mat-vecs (the only use of `S`; no dense `n × n` matrix is ever
//!    formed) and solves the small projected problem `QᵀSQ c = θ c` (at most `3·block_size`
//!    square) with nalgebra's dense symmetric eigen-solver (Rayleigh–Ritz);
//! 3. keeps the `block_size` smallest Ritz pairs as the new `X` and the part of their
//!    coefficient vectors outside the old `X` as the new `P`.
//!
//! It stops when the residual `‖Sx − λx‖` of the *smallest* Ritz pair is at most
//! [`EigenOptions::tolerance`] times an upper bound on `‖S‖₂` (the Gershgorin bound, the
//! largest absolute row sum). Because `|λ − λ_true| ≤ ‖Sx − λx‖` for a unit `x`, the returned
//! value is then within `tolerance·‖S‖` of an eigenvalue (and usually far closer: the error
//! is `O(‖r‖²/gap)`).
//!
//! LOBPCG was chosen over Lanczos because SE-Sync uses it (`verify_solution`), because it
//! needs only a few `n`-vectors of storage with no restart logic, and because the block
//! handles the `d`-fold (near-)zero eigenvalue of `S` at a certified optimum (`S R̂ᵀ = 0`)
//! gracefully: with `block_size ≥ d` the whole cluster is resolved together, so convergence
//! is governed by the gap to the next eigenvalue outside the block.
//!
//! As with every iterative eigen-solver, convergence means the smallest Ritz value is close to
//! *an* eigenvalue; it is always an upper bound on `λ_min` (Courant–Fischer), and missing a
//! lower eigenvalue would require the random start block to be numerically orthogonal to its
//! eigenvector, which does not happen in practice.
//!
//! Cost per iteration: about `3·block_size` mat-vecs and `O(n·block_size²)` vector work;
//! storage is a few `n × 3·block_size` blocks. On the 15 123-dimensional connection Laplacian
//! of a 71 × 71 grid (3 × 3 blocks, 194 k non-zeros, 3-fold zero eigenvalue) the defaults take
//! 471 iterations, about 3.6 s in release on one core; `tolerance = 1e-6, block_size = 3` take
//! 298 iterations, about 1.4 s.
//!
//! # No spectral shift is needed
//!
//! The trial subspace `span{X, SX, P}` is the same for `S` and for `S − σI`, so Rayleigh–Ritz
//! on it is *shift-invariant*: the iterates for `λ_min(S)` and for `λ_max(σI − S)` are the
//! same in exact arithmetic. The shift trick SE-Sync applies (computing `λ_max(S)` first and
//! then the largest eigenvalue of `λ_max·I − S`) exists for power-type / largest-magnitude
//! solvers and would buy nothing here, so it is not done; callers pass `S` directly. (The
//! test suite checks `λ_min(S + σI) = λ_min(S) + σ` with the same iteration count.)
//!
//! # Input
//!
//! The matrix must be square, non-empty and finite. With [`Storage::Full`] (the default) both
//! triangles are stored and the solver works with the symmetric part `(S + Sᵀ)/2` (equal to
//! `S` for a symmetric matrix; symmetry itself is not checked). With [`Storage::Upper`] only
//! entries with `row ≤ col` are read and the lower triangle is taken as their mirror.
//! Duplicate entries are summed. The start block is a fixed-seed pseudo-random block
//! (SplitMix64), so results are deterministic.

use faer::sparse::SparseColMatRef;
use nalgebra::{DMatrix, SymmetricEigen};
use thiserror::Error;

/// Which triangles of the symmetric matrix are stored.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Storage {
    /// Both triangles are stored; the solver uses the symmetric part `(S + Sᵀ)/2`.
    #[default]
    Full,
    /// Only the upper triangle (`row ≤ col`, diagonal included) is read; entries below the
    /// diagonal are ignored and the lower triangle is their mirror.
    Upper,
}

/// Options of [`smallest_eigenvalue`].
#[derive(Clone, Debug, PartialEq)]
pub struct EigenOptions {
    /// Maximum number of LOBPCG iterations (default 10 000). Reaching it is not an error:
    /// the best estimate is returned with `converged = false`.
    pub max_iterations: usize,
    /// Stopping tolerance on the residual `‖Sx − λx‖` of the smallest Ritz pair, relative to
    /// the Gershgorin upper bound on `‖S‖₂` (default `1e-9`). Must be positive and finite.
    pub tolerance: f64,
    /// Number of Ritz vectors iterated together, `1..=16` (default 4; clamped to the matrix
    /// dimension). Use at least the expected multiplicity of `λ_min` (`d` for SE-Sync).
    pub block_size: usize,
    /// Seed of the deterministic pseudo-random start block (default `0x5E5_F00D`).
    pub seed: u64,
    /// Stored triangles (default [`Storage::Full`]).
    pub storage: Storage,
}

impl Default for EigenOptions {
    fn default() -> Self {
        Self {
            max_iterations: 10_000,
            tolerance: 1e-9,
            block_size: 4,
            seed: 0x5E5_F00D,
            storage: Storage::Full,
        }
    }
}

/// The smallest eigenpair found by [`smallest_eigenvalue`].
#[derive(Clone, Debug, PartialEq)]
pub struct SmallestEigen {
    /// Estimate of `λ_min` (the Rayleigh quotient of `vector`).
    pub value: f64,
    /// Unit-norm eigenvector estimate, of the matrix dimension.
    pub vector: Vec<f64>,
    /// Residual `‖S·vector − value·vector‖₂`, recomputed with a final mat-vec.
    pub residual_norm: f64,
    /// The Gershgorin upper bound on `‖S‖₂` that the tolerance is relative to.
    pub norm_estimate: f64,
    /// Number of LOBPCG iterations performed.
    pub iterations: usize,
    /// Whether the residual tolerance was met within `max_iterations`.
    pub converged: bool,
}

/// Invalid input to [`smallest_eigenvalue`].
#[derive(Clone, Debug, Error, PartialEq)]
pub enum EigenError {
    /// The matrix is not square.
    #[error("matrix is not square ({nrows} × {ncols})")]
    NotSquare {
        /// Number of rows.
        nrows: usize,
        /// Number of columns.
        ncols: usize,
    },
    /// The matrix has dimension zero.
    #[error("matrix is empty")]
    Empty,
    /// A stored entry is NaN or infinite.
    #[error("non-finite entry {value} at ({row}, {col})")]
    NonFinite {
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// An option is out of range.
    #[error("invalid option: {0}")]
    InvalidOptions(&'static str),
}

/// Maximum accepted [`EigenOptions::block_size`].
const MAX_BLOCK: usize = 16;

/// Columns whose norm drops below this fraction during orthogonalisation are discarded.
const DROP_TOL: f64 = 1e-10;

/// A symmetric linear operator `y = A x`: all that [`smallest_eigenvalue_of`] needs of the
/// matrix, so that matrices which are never formed (SE-Sync's `Q̃ − Λ`, whose translation
/// part is a Schur complement applied through a sparse Cholesky factor) can be passed too.
pub trait SymmetricOperator {
    /// The dimension `n` of the (square) operator.
    fn dim(&self) -> usize;
    /// `y = A x` (`x` and `y` of length `n`; `y` is overwritten).
    fn apply(&self, x: &[f64], y: &mut [f64]);
    /// An upper bound on `‖A‖₂`, which the stopping tolerance is relative to.
    fn norm_bound(&self) -> f64;
}

/// Compressed copy of the matrix with a symmetric mat-vec.
struct SymCsc {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    val: Vec<f64>,
    storage: Storage,
}

impl SymCsc {
    fn new(matrix: SparseColMatRef<'_, usize, f64>, storage: Storage) -> Result<Self, EigenError> {
        let (nrows, ncols) = (matrix.nrows(), matrix.ncols());
        if nrows != ncols {
            return Err(EigenError::NotSquare { nrows, ncols });
        }
        if nrows == 0 {
            return Err(EigenError::Empty);
        }
        let symbolic = matrix.symbolic();
        let all_rows = symbolic.row_idx();
        let all_vals = matrix.val();
        let mut col_ptr = Vec::with_capacity(ncols + 1);
        let mut row_idx = Vec::new();
        let mut val = Vec::new();
        col_ptr.push(0);
        for j in 0..ncols {
            for k in symbolic.col_range(j) {
                let (i, v) = (all_rows[k], all_vals[k]);
                if !v.is_finite() {
                    return Err(EigenError::NonFinite { row: i, col: j, value: v });
                }
                if storage == Storage::Upper && i > j {
                    continue;
                }
                if v != 0.0 {
                    row_idx.push(i);
                    val.push(v);
                }
            }
            col_ptr.push(row_idx.len());
        }
        Ok(Self { n: nrows, col_ptr, row_idx, val, storage })
    }
}

impl SymmetricOperator for SymCsc {
    fn dim(&self) -> usize {
        self.n
    }

    /// `y = A x` for the symmetric operator `A` represented by the stored entries.
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        match self.storage {
            Storage::Full => {
                // A = (S + Sᵀ)/2: entry (i, j) contributes v/2 to both (i, j) and (j, i).
                for j in 0..self.n {
                    let xj = 0.5 * x[j];
                    let mut acc = 0.0;
                    for k in self.col_ptr[j]..self.col_ptr[j + 1] {
                        let (i, v) = (self.row_idx[k], self.val[k]);
                        y[i] += v * xj;
                        acc += v * x[i];
                    }
                    y[j] += 0.5 * acc;
                }
            }
            Storage::Upper => {
                for j in 0..self.n {
                    let xj = x[j];
                    let mut acc = 0.0;
                    for k in self.col_ptr[j]..self.col_ptr[j + 1] {
                        let (i, v) = (self.row_idx[k], self.val[k]);
                        y[i] += v * xj;
                        if i != j {
                            acc += v * x[i];
                        }
                    }
                    y[j] += acc;
                }
            }
        }
    }

    /// Gershgorin bound: the largest absolute row sum of `A` (≥ ‖A‖₂).
    fn norm_bound(&self) -> f64 {
        let mut rows = vec![0.0_f64; self.n];
        for j in 0..self.n {
            for k in self.col_ptr[j]..self.col_ptr[j + 1] {
                let (i, v) = (self.row_idx[k], self.val[k].abs());
                match self.storage {
                    Storage::Full => {
                        rows[i] += 0.5 * v;
                        rows[j] += 0.5 * v;
                    }
                    Storage::Upper => {
                        rows[i] += v;
                        if i != j {
                            rows[j] += v;
                        }
                    }
                }
            }
        }
        rows.into_iter().fold(0.0, f64::max)
    }
}

/// `A x`, refusing a non-finite result (`col`: the column of `x` in its block, for the error).
fn apply_checked<A: SymmetricOperator + ?Sized>(
    a: &A,
    x: &[f64],
    col: usize,
) -> Result<Vec<f64>, EigenError> {
    let mut y = vec![0.0; x.len()];
    a.apply(x, &mut y);
    match y.iter().position(|v| !v.is_finite()) {
        Some(row) => Err(EigenError::NonFinite { row, col, value: y[row] }),
        None => Ok(y),
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// SplitMix64 step, mapped to a uniform value in `[-1, 1)`.
fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    // 53 random bits → [0, 1) → [-1, 1).
    ((z >> 11) as f64) * (2.0 / (1u64 << 53) as f64) - 1.0
}

/// Appends `v` to the orthonormal set `basis` after orthogonalising it twice against it;
/// returns `false` (and drops `v`) if it is numerically dependent on `basis`.
fn push_orthonormal(basis: &mut Vec<Vec<f64>>, mut v: Vec<f64>) -> bool {
    let original = norm(&v);
    if original == 0.0 || !original.is_finite() {
        return false;
    }
    for _pass in 0..2 {
        let coeffs: Vec<f64> = basis.iter().map(|q| dot(q, &v)).collect();
        for (q, c) in basis.iter().zip(coeffs) {
            v.iter_mut().zip(q).for_each(|(vi, qi)| *vi -= c * qi);
        }
    }
    let remaining = norm(&v);
    if remaining <= DROP_TOL * original {
        return false;
    }
    v.iter_mut().for_each(|vi| *vi /= remaining);
    basis.push(v);
    true
}

/// `Σ_k columns[k] · coeffs[(k, col)]` for `k` in `range`.
fn combine(
    columns: &[Vec<f64>],
    coeffs: &DMatrix<f64>,
    col: usize,
    range: std::ops::Range<usize>,
    n: usize,
) -> Vec<f64> {
    let mut out = vec![0.0; n];
    for k in range {
        let c = coeffs[(k, col)];
        if c != 0.0 {
            out.iter_mut().zip(&columns[k]).for_each(|(o, q)| *o += c * q);
        }
    }
    out
}

/// Rayleigh–Ritz on the orthonormal `basis` with images `images = A·basis`: returns the
/// ascending Ritz values and the matching coefficient matrix (columns = Ritz vectors).
fn rayleigh_ritz(basis: &[Vec<f64>], images: &[Vec<f64>]) -> (Vec<f64>, DMatrix<f64>) {
    let m = basis.len();
    let mut g = DMatrix::<f64>::zeros(m, m);
    for a in 0..m {
        for b in a..m {
            let v = 0.5 * (dot(&basis[a], &images[b]) + dot(&basis[b], &images[a]));
            g[(a, b)] = v;
            g[(b, a)] = v;
        }
    }
    let eig = SymmetricEigen::new(g);
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let values = order.iter().map(|&k| eig.eigenvalues[k]).collect();
    let mut vectors = DMatrix::<f64>::zeros(m, m);
    for (new, &old) in order.iter().enumerate() {
        vectors.set_column(new, &eig.eigenvectors.column(old));
    }
    (values, vectors)
}

/// Computes the smallest eigenvalue `λ_min` of the sparse symmetric `matrix` and a unit
/// eigenvector by LOBPCG (see the [module documentation](self) for the method, the storage
/// conventions, and why no spectral shift is applied).
///
/// Non-convergence within [`EigenOptions::max_iterations`] is not an error: the best
/// estimate is returned with `converged = false`.
///
/// # Errors
///
/// [`EigenError::NotSquare`], [`EigenError::Empty`], [`EigenError::NonFinite`] for invalid
/// matrices and [`EigenError::InvalidOptions`] for a block size outside `1..=16` or a
/// tolerance that is not positive and finite.
pub fn smallest_eigenvalue(
    matrix: SparseColMatRef<'_, usize, f64>,
    options: &EigenOptions,
) -> Result<SmallestEigen, EigenError> {
    check_options(options)?;
    let a = SymCsc::new(matrix, options.storage)?;
    smallest_eigenvalue_of(&a, None, options)
}

fn check_options(options: &EigenOptions) -> Result<(), EigenError> {
    if options.block_size == 0 || options.block_size > MAX_BLOCK {
        return Err(EigenError::InvalidOptions("block_size must be in 1..=16"));
    }
    if !(options.tolerance.is_finite() && options.tolerance > 0.0) {
        return Err(EigenError::InvalidOptions("tolerance must be positive and finite"));
    }
    Ok(())
}

/// [`smallest_eigenvalue`] of any [`SymmetricOperator`] (the `storage` option does not apply:
/// the operator is symmetric by contract), optionally preconditioned.
///
/// `preconditioner`, when given, is a symmetric positive-definite operator `T ≈ (A − σI)⁻¹`
/// for a shift `σ` below the wanted eigenvalue: LOBPCG then expands its basis with `T R`
/// instead of the residuals `R` (Knyazev 2001). The result is still a Rayleigh–Ritz value of
/// `A` on the trial subspace, so an upper bound on `λ_min`, and the stopping test is still on
/// `‖Ax − λx‖`; only the speed changes. With an exact shift-and-invert `T`, a handful of
/// iterations suffice where plain LOBPCG needs thousands on graph Laplacians.
///
/// # Errors
///
/// [`EigenError::Empty`] for an operator of dimension zero, [`EigenError::InvalidOptions`] as
/// for [`smallest_eigenvalue`], and [`EigenError::NonFinite`] (with the first non-finite
/// entry of a product, row and column its position and column index in the block) if the
/// operator returns NaN or infinity.
pub fn smallest_eigenvalue_of<A: SymmetricOperator + ?Sized>(
    a: &A,
    preconditioner: Option<&dyn SymmetricOperator>,
    options: &EigenOptions,
) -> Result<SmallestEigen, EigenError> {
    check_options(options)?;
    let n = a.dim();
    if n == 0 {
        return Err(EigenError::Empty);
    }
    let norm_estimate = a.norm_bound();
    let threshold = options.tolerance * norm_estimate;
    let block = options.block_size.min(n);

    // Deterministic start block, orthonormalised (redraw on the rare dependent column).
    let mut state = options.seed;
    let mut x: Vec<Vec<f64>> = Vec::with_capacity(block);
    let mut attempts = 0;
    while x.len() < block && attempts < 8 * block + 8 {
        attempts += 1;
        let v: Vec<f64> = (0..n).map(|_| splitmix(&mut state)).collect();
        push_orthonormal(&mut x, v);
    }
    let mut ax: Vec<Vec<f64>> = Vec::with_capacity(x.len());
    for (col, xi) in x.iter().enumerate() {
        ax.push(apply_checked(a, xi, col)?);
    }
    let (mut theta, coeffs) = rayleigh_ritz(&x, &ax);
    let nx = x.len();
    let new_x: Vec<Vec<f64>> = (0..nx).map(|c| combine(&x, &coeffs, c, 0..nx, n)).collect();
    let new_ax: Vec<Vec<f64>> = (0..nx).map(|c| combine(&ax, &coeffs, c, 0..nx, n)).collect();
    x = new_x;
    ax = new_ax;
    let mut p: Vec<Vec<f64>> = Vec::new();
    let mut iterations = 0;
    let mut converged;

    loop {
        let residuals: Vec<Vec<f64>> = (0..x.len())
            .map(|k| ax[k].iter().zip(&x[k]).map(|(s, xi)| s - theta[k] * xi).collect())
            .collect();
        converged = norm(&residuals[0]) <= threshold;
        if converged || iterations >= options.max_iterations {
            break;
        }
        iterations += 1;

        // Orthonormal trial basis [X, R, P] with dependent columns dropped.
        let mut basis: Vec<Vec<f64>> = Vec::with_capacity(3 * block);
        for xi in x.drain(..) {
            push_orthonormal(&mut basis, xi);
        }
        let nx = basis.len();
        match preconditioner {
            Some(t) => {
                for r in &residuals {
                    let w = apply_checked(t, r, 0)?;
                    push_orthonormal(&mut basis, w);
                }
                // A preconditioned residual inside span(X) says nothing about convergence:
                // fall back to the residuals themselves.
                if basis.len() == nx {
                    for r in residuals {
                        push_orthonormal(&mut basis, r);
                    }
                }
            }
            None => {
                for r in residuals {
                    push_orthonormal(&mut basis, r);
                }
            }
        }
        for pi in p.drain(..) {
            push_orthonormal(&mut basis, pi);
        }
        let m = basis.len();
        if m == nx {
            // The residuals lie in span(X): X is an invariant subspace.
            x = basis;
            converged = true;
            break;
        }
        let mut images: Vec<Vec<f64>> = Vec::with_capacity(basis.len());
        for (col, q) in basis.iter().enumerate() {
            images.push(apply_checked(a, q, col)?);
        }
        let (t, c) = rayleigh_ritz(&basis, &images);
        let k = block.min(m);
        x = (0..k).map(|col| combine(&basis, &c, col, 0..m, n)).collect();
        ax = (0..k).map(|col| combine(&images, &c, col, 0..m, n)).collect();
        p = (0..k).map(|col| combine(&basis, &c, col, nx..m, n)).collect();
        theta = t;
    }

    // Final answer: the smallest Ritz vector, with its Rayleigh quotient and residual
    // recomputed from a fresh mat-vec.
    let mut vector = x.swap_remove(0);
    let len = norm(&vector);
    vector.iter_mut().for_each(|v| *v /= len);
    let image = apply_checked(a, &vector, 0)?;
    let value = dot(&vector, &image);
    let residual_norm =
        image.iter().zip(&vector).map(|(s, v)| (s - value * v).powi(2)).sum::<f64>().sqrt();
    Ok(SmallestEigen { value, vector, residual_norm, norm_estimate, iterations, converged })
}
