//! Marginal covariances: blocks of `Σ = H⁻¹` for the Gauss–Newton Hessian `H` at given values,
//! computed from its sparse Cholesky factor without forming the dense inverse.
//!
//! With `H = L Lᵀ` (in the elimination order of module `structure`), `Σ` satisfies
//! `Lᵀ Σ = L⁻¹`, whose right side is lower triangular. Take a supernode of `L` with columns
//! `J`, diagonal block `L_JJ` and off-diagonal rows `I` (block `L_IJ`; column `J` of `L` is
//! zero elsewhere). The block rows `J` of that identity read
//! `L_JJᵀ Σ_JX + L_IJᵀ Σ_IX = (L⁻¹)_JX`: for `X = I` the right side is zero and for `X = J` it
//! is `L_JJ⁻¹`, so with `Y = L_IJ L_JJ⁻¹`
//!
//! ```text
//! Σ_IJ = −Σ_II Y,        Σ_JJ = L_JJ⁻ᵀ L_JJ⁻¹ − Yᵀ Σ_IJ   (= (L_JJ L_JJᵀ)⁻¹ + Yᵀ Σ_II Y).
//! ```
//!
//! `I` lies in supernodes later in the order (ancestors in the elimination tree), and every
//! pair of rows of `I` is itself in the pattern of `L` (the rows of a column of a Cholesky
//! factor form a clique of the filled graph), so processing the supernodes from the last to
//! the first, `Σ_II` can be gathered from blocks already computed. This is the Takahashi
//! recursion (selected inversion) in supernodal form: it yields `Σ` on the whole pattern of
//! `L`, one dense block per supernode laid out exactly as `L`'s values (it overwrites them).
//! The products `Σ_II Y` mirror the factorisation's updates `L_IJ L_IJᵀ` at twice their flops
//! (a rectangular result rather than a symmetric one), so the inversion costs 1.5–2 numeric
//! factorisations (M3500: 3.0 ms against 1.8 ms). Each supernode uses dense kernels (faer's
//! triangular inverse, triangular solve and matrix products), a gather of `Σ_II` that locates
//! the rows once per ancestor supernode, and runs sequentially, so the result does not depend
//! on the thread count.

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::linalg::triangular_inverse::invert_lower_triangular;
use faer::linalg::triangular_solve::solve_upper_triangular_in_place;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::DMatrix;
use slam_core::graph::{FactorGraph, KeyId, Values};

use super::linear::{FactorLayout, SparseCholesky};
use super::structure::Structure;
use super::{OptimizerOptions, hessian_at};
use crate::error::PgoError;

/// A factorisation is taken as singular when a pivot satisfies `L_jj² < SINGULAR_PIVOT · H_jj`
/// even though faer found it positive: for an exactly singular `H` (a free gauge, an
/// unconstrained variable) rounding leaves pivots of order `ε · H_jj` of either sign. A pivot
/// ratio `L_jj² / H_jj` is the reciprocal of `H_jj` times the variance of variable `j`
/// conditioned on those eliminated after it, so legitimate graphs stay many orders of
/// magnitude above this.
const SINGULAR_PIVOT: f64 = 1e-12;

/// Where the time of [`marginal_covariances`] went, in seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MarginalsTiming {
    /// Structure analysis (block pattern, AMD ordering) and linearisation of every factor
    /// into `H`.
    pub linearization_s: f64,
    /// Symbolic analysis of the Cholesky factor.
    pub symbolic_s: f64,
    /// The numeric Cholesky factorisation of `H` (the work of one Gauss–Newton or
    /// Levenberg–Marquardt iteration's factorisation, here on freshly allocated buffers).
    pub factorization_s: f64,
    /// The selected inversion: `H⁻¹` on the pattern of the factor.
    pub inversion_s: f64,
    /// Copying out the requested blocks.
    pub extraction_s: f64,
}

impl MarginalsTiming {
    /// The total.
    pub fn total_s(&self) -> f64 {
        self.linearization_s
            + self.symbolic_s
            + self.factorization_s
            + self.inversion_s
            + self.extraction_s
    }
}

/// Marginal covariances of the variables of a graph: the diagonal blocks of `H⁻¹`, where `H`
/// is the Gauss–Newton Hessian (`Σ w JᵀΩJ`, robust weights included) at the values it was
/// computed at with the fixed variables held constant, i.e. the covariance of the Laplace
/// approximation conditioned on the gauge.
///
/// Each block is `dim × dim` in the variable's tangent order (the order of its Jacobian
/// columns, e.g. `[x, y, θ]` for `Se2`). Fixed variables that were requested have a zero
/// block: they are known exactly given the gauge.
///
/// Also keeps `H⁻¹` on the whole pattern of the Cholesky factor (as many numbers as the
/// factor has), from which [`Marginals::joint`] reads cross-covariances.
#[derive(Clone, Debug)]
pub struct Marginals {
    /// The requested blocks, sorted by key.
    blocks: Vec<(KeyId, DMatrix<f64>)>,
    inverse: SelectedInverse,
    fixed: BTreeMap<KeyId, usize>,
    timing: MarginalsTiming,
}

/// `H⁻¹` on the pattern of `L`, with the variable layout.
#[derive(Clone, Debug)]
struct SelectedInverse {
    /// Free variables in key order.
    keys: Vec<KeyId>,
    /// Offset of each free variable (in key order) in the elimination order.
    offsets: Vec<usize>,
    /// Tangent dimension of each free variable.
    dims: Vec<usize>,
    layout: FactorLayout,
    values: Vec<f64>,
}

impl SelectedInverse {
    /// Index of `key` among the free variables.
    fn var(&self, key: KeyId) -> Option<usize> {
        self.keys.binary_search(&key).ok()
    }

    /// The block `Σ_ab` of free variables `a`, `b`, if all of it is in the pattern.
    fn block(&self, a: usize, b: usize) -> Option<DMatrix<f64>> {
        let (oa, ob) = (self.offsets[a], self.offsets[b]);
        let mut out = DMatrix::zeros(self.dims[a], self.dims[b]);
        for c in 0..self.dims[b] {
            for r in 0..self.dims[a] {
                out[(r, c)] = self.values[self.layout.position(oa + r, ob + c)?];
            }
        }
        Some(out)
    }

    /// The covariance block of free variable `v` (read directly: its columns' rows below
    /// their supernode are located by binary search only when the variable straddles one).
    fn diagonal_block(&self, v: usize) -> Result<DMatrix<f64>, PgoError> {
        let (o, d) = (self.offsets[v], self.dims[v]);
        let lay = &self.layout;
        let mut out = DMatrix::zeros(d, d);
        for c in 0..d {
            let col = o + c;
            let s = lay.supernode_of[col];
            let (b, e) = (lay.begin[s], lay.begin[s + 1]);
            let pattern = lay.pattern(s);
            let column = &self.values[lay.val_ptr[s] + (col - b) * (e - b + pattern.len())..];
            for r in c..d {
                let row = o + r;
                let local = if row < e {
                    row - b
                } else {
                    e - b
                        + pattern.binary_search(&row).map_err(|_| {
                            PgoError::LinearSolver(format!(
                                "a diagonal block is missing from the factor pattern (variable {})",
                                self.keys[v]
                            ))
                        })?
                };
                let x = column[local];
                out[(r, c)] = x;
                out[(c, r)] = x;
            }
        }
        Ok(out)
    }
}

impl Marginals {
    /// The covariance block of `key`, if it was requested (or, when all were, if it is a free
    /// variable).
    pub fn covariance(&self, key: KeyId) -> Option<&DMatrix<f64>> {
        let i = self.blocks.binary_search_by_key(&key, |(k, _)| *k).ok()?;
        Some(&self.blocks[i].1)
    }

    /// The blocks in key order.
    pub fn iter(&self) -> impl Iterator<Item = (KeyId, &DMatrix<f64>)> + '_ {
        self.blocks.iter().map(|(k, m)| (*k, m))
    }

    /// The keys with a block, in order.
    pub fn keys(&self) -> impl Iterator<Item = KeyId> + '_ {
        self.blocks.iter().map(|(k, _)| *k)
    }

    /// Number of blocks.
    pub fn len(&self) -> usize {
        self.blocks.len()
    }

    /// Whether there are no blocks.
    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    /// The cross-covariance `Σ_ab` (`dim a × dim b`, tangent orders; `joint(b, a)` is its
    /// transpose and `joint(a, a)` the covariance of `a`) of any two variables of the graph,
    /// requested or not, when it can be read from the inverse on the factor's pattern: always
    /// for variables sharing a factor, and for others when elimination filled their block.
    /// `None` when the block is outside that pattern or a key is not a variable of the
    /// graph; a zero block when either variable is fixed.
    pub fn joint(&self, a: KeyId, b: KeyId) -> Option<DMatrix<f64>> {
        let dim = |k: KeyId| {
            self.inverse
                .var(k)
                .map(|v| self.inverse.dims[v])
                .or_else(|| self.fixed.get(&k).copied())
        };
        let (da, db) = (dim(a)?, dim(b)?);
        match (self.inverse.var(a), self.inverse.var(b)) {
            (Some(va), Some(vb)) => self.inverse.block(va, vb),
            _ => Some(DMatrix::zeros(da, db)),
        }
    }

    /// Where the time of the computation went.
    pub fn timing(&self) -> MarginalsTiming {
        self.timing
    }
}

/// Marginal covariances of `keys` (`None`: every free variable) for `graph` linearised at
/// `values` with the variables in `fixed` held constant (normally at the optimum, with the
/// gauge the optimiser used).
///
/// Builds the Gauss–Newton Hessian `H` (with [`OptimizerOptions::default`]: robust kernels
/// weight it as in the optimiser), factorises it without damping and computes `H⁻¹` on the
/// pattern of the factor (module documentation), in place of the factor: no dense `n × n`
/// matrix is formed, the memory is that of one factor, and the inversion takes 1.5–2
/// factorisations' time (on top of the linearisation, the structure analysis and the
/// factorisation itself; [`Marginals::timing`] says how long each took). Deterministic: the
/// result does not depend on the thread count.
///
/// A requested fixed key gets a zero block. Errors: a requested key that is not in `values`
/// ([`PgoError::Input`], naming the key); `H` singular or numerically so, e.g. a free gauge
/// (no fixed pose or prior) or an unconstrained variable ([`PgoError::LinearSolver`]); no free
/// variables ([`PgoError::NothingToOptimize`]); and those of the linearisation.
pub fn marginal_covariances(
    graph: &FactorGraph,
    values: &Values,
    fixed: &BTreeSet<KeyId>,
    keys: Option<&[KeyId]>,
) -> Result<Marginals, PgoError> {
    check_requested(values, keys)?;
    let mut timing = MarginalsTiming::default();
    let clock = Instant::now();
    let (structure, hessian) = hessian_at(graph, values, fixed, &OptimizerOptions::default())?;
    timing.linearization_s = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let solver = SparseCholesky::new(&structure)?;
    timing.symbolic_s = clock.elapsed().as_secs_f64();
    from_hessian(structure, &hessian, solver, values, fixed, keys, timing)
}

/// Checks that every requested key is a variable of `values`.
pub(crate) fn check_requested(values: &Values, keys: Option<&[KeyId]>) -> Result<(), PgoError> {
    if let Some(keys) = keys
        && let Some(key) = keys.iter().find(|k| !values.contains(**k))
    {
        return Err(PgoError::Input(format!(
            "marginal covariance requested for {key}, which is not a variable of the values"
        )));
    }
    Ok(())
}

/// The marginals from an assembled Hessian and a solver whose symbolic factorisation matches
/// `structure` (fresh, or an optimiser's, whose numeric factor is overwritten): factorises `H`
/// undamped, inverts on the pattern and extracts the requested blocks. `timing` comes with the
/// linearisation and symbolic times filled in.
pub(crate) fn from_hessian(
    structure: Structure,
    hessian: &[f64],
    mut solver: SparseCholesky,
    values: &Values,
    fixed: &BTreeSet<KeyId>,
    keys: Option<&[KeyId]>,
    mut timing: MarginalsTiming,
) -> Result<Marginals, PgoError> {
    let clock = Instant::now();
    let layout = solver.layout()?;
    timing.symbolic_s += clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let factored = solver.factorize_or_pivot(hessian);
    timing.factorization_s = clock.elapsed().as_secs_f64();
    if let Err(column) = factored {
        return Err(singular(variable_at(&structure, column)));
    }
    let mut factor = solver.into_l_values().ok_or_else(|| singular(None))?;
    check_pivots(&structure, hessian, &layout, &factor)?;

    let clock = Instant::now();
    selected_inverse_in_place(&layout, &mut factor)?;
    timing.inversion_s = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let inverse = SelectedInverse {
        keys: structure.keys,
        offsets: structure.offsets,
        dims: structure.dims,
        layout,
        values: factor,
    };
    let fixed: BTreeMap<KeyId, usize> =
        fixed.iter().map(|k| values.dim(*k).map(|d| (*k, d))).collect::<Result<_, _>>()?;
    let blocks: Vec<(KeyId, DMatrix<f64>)> = match keys {
        None => (0..inverse.keys.len())
            .map(|v| inverse.diagonal_block(v).map(|m| (inverse.keys[v], m)))
            .collect::<Result<_, _>>()?,
        Some(keys) => {
            let mut keys = keys.to_vec();
            keys.sort_unstable();
            keys.dedup();
            keys.iter()
                .map(|key| match inverse.var(*key) {
                    Some(v) => inverse.diagonal_block(v).map(|m| (*key, m)),
                    None => {
                        let d = values.dim(*key)?;
                        Ok((*key, DMatrix::zeros(d, d)))
                    }
                })
                .collect::<Result<_, _>>()?
        }
    };
    timing.extraction_s = clock.elapsed().as_secs_f64();
    Ok(Marginals { blocks, inverse, fixed, timing })
}

/// Benchmark support for the `marginals` example: builds `H` as [`marginal_covariances`]
/// does and times `runs` numeric factorisations of it, after an untimed one, reusing the
/// solver's buffers as an optimiser's iterations do. Seconds per factorisation.
#[doc(hidden)]
pub fn factorization_seconds(
    graph: &FactorGraph,
    values: &Values,
    fixed: &BTreeSet<KeyId>,
    runs: usize,
) -> Result<Vec<f64>, PgoError> {
    let (structure, hessian) = hessian_at(graph, values, fixed, &OptimizerOptions::default())?;
    let mut solver = SparseCholesky::new(&structure)?;
    let mut seconds = Vec::with_capacity(runs);
    for run in 0..=runs {
        let clock = Instant::now();
        let factored = solver.factorize(&hessian);
        let elapsed = clock.elapsed().as_secs_f64();
        if !factored {
            return Err(singular(None));
        }
        if run > 0 {
            seconds.push(elapsed);
        }
    }
    Ok(seconds)
}

/// The error for a singular `H`, naming the variable whose pivot failed if known.
fn singular(key: Option<KeyId>) -> PgoError {
    let at = key.map(|k| format!(" (at variable {k})")).unwrap_or_default();
    PgoError::LinearSolver(format!(
        "the Hessian is singular{at}, so the marginal covariances do not exist: the gauge is \
         probably free (fix a pose or add a prior) or a variable is unconstrained"
    ))
}

/// The free variable whose tangent block holds position `column` of the elimination order.
fn variable_at(structure: &Structure, column: usize) -> Option<KeyId> {
    let v = structure
        .offsets
        .iter()
        .zip(&structure.dims)
        .position(|(o, d)| (*o..o + d).contains(&column))?;
    Some(structure.keys[v])
}

/// Rejects a factorisation that succeeded on a numerically singular `H` (see
/// [`SINGULAR_PIVOT`]).
fn check_pivots(
    structure: &Structure,
    hessian: &[f64],
    layout: &FactorLayout,
    l: &[f64],
) -> Result<(), PgoError> {
    for s in 0..layout.n_supernodes() {
        let (b, e) = (layout.begin[s], layout.begin[s + 1]);
        let nrows = e - b + layout.pattern(s).len();
        for j in b..e {
            let pivot = l[layout.val_ptr[s] + (j - b) * nrows + (j - b)];
            let h = hessian[structure.diagonal[j]];
            // Also rejects NaN.
            let healthy = h > 0.0 && pivot * pivot >= SINGULAR_PIVOT * h;
            if !healthy {
                return Err(singular(variable_at(structure, j)));
            }
        }
    }
    Ok(())
}

/// Overwrites the values of `L` with `Σ = (L Lᵀ)⁻¹` on the pattern of `L` (the selected
/// inverse; module documentation): per supernode a dense column-major block whose top is
/// `Σ_JJ` (both triangles) and whose bottom is `Σ_IJ`. A supernode's `L` block is read only
/// while it is processed, and the blocks it gathers from, its ancestors', are finished.
fn selected_inverse_in_place(layout: &FactorLayout, values: &mut [f64]) -> Result<(), PgoError> {
    // Work arrays, grown to the largest supernode.
    let mut s_ii: Vec<f64> = Vec::new();
    let mut y: Vec<f64> = Vec::new();
    let mut z: Vec<f64> = Vec::new();
    let mut local: Vec<usize> = Vec::new();
    for s in (0..layout.n_supernodes()).rev() {
        let (b, e) = (layout.begin[s], layout.begin[s + 1]);
        let nj = e - b;
        let rows = layout.pattern(s);
        let ni = rows.len();
        let (start, end) = (layout.val_ptr[s], layout.val_ptr[s + 1]);
        // Ancestors come later in the value array.
        let (head, done) = values.split_at_mut(end);
        let mut block = MatMut::from_column_major_slice_mut(&mut head[start..], nj + ni, nj);

        // From L: Z = L_JJ⁻¹ (lower triangular, the strict upper part zero) and
        // Y = L_IJ L_JJ⁻¹, i.e. L_JJᵀ Yᵀ = L_IJᵀ.
        z.clear();
        z.resize(nj * nj, 0.0);
        let mut z_mat = MatMut::from_column_major_slice_mut(&mut z, nj, nj);
        {
            let (l_jj, l_ij) = block.rb().split_at_row(nj);
            invert_lower_triangular(z_mat.rb_mut(), l_jj, Par::Seq);
            // Overwritten whole by the copy: grown, never cleared.
            if y.len() < ni * nj {
                y.resize(ni * nj, 0.0);
            }
            let mut y_mat = MatMut::from_column_major_slice_mut(&mut y[..ni * nj], ni, nj);
            y_mat.copy_from(l_ij);
            solve_upper_triangular_in_place(l_jj.transpose(), y_mat.transpose_mut(), Par::Seq);
        }
        let z_mat = z_mat.rb();
        let y_mat = MatRef::from_column_major_slice(&y[..ni * nj], ni, nj);

        // Σ_JJ ← Zᵀ Z (lower triangle), overwriting L_JJ.
        let (mut out_jj, mut out_ij) = block.rb_mut().split_at_row_mut(nj);
        triangular::matmul(
            out_jj.rb_mut(),
            BlockStructure::TriangularLower,
            Accum::Replace,
            z_mat.transpose(),
            BlockStructure::TriangularUpper,
            z_mat,
            BlockStructure::TriangularLower,
            1.0,
            Par::Seq,
        );
        if ni > 0 {
            gather(layout, done, end, rows, &mut s_ii, &mut local)?;
            let s_ii = MatRef::from_column_major_slice(&s_ii[..ni * ni], ni, ni);
            // Σ_IJ = −Σ_II Y, overwriting L_IJ.
            matmul(out_ij.rb_mut(), Accum::Replace, s_ii, y_mat, -1.0, Par::Seq);
            // Σ_JJ −= Yᵀ Σ_IJ, lower triangle.
            triangular::matmul(
                out_jj.rb_mut(),
                BlockStructure::TriangularLower,
                Accum::Add,
                y_mat.transpose(),
                BlockStructure::Rectangular,
                out_ij.rb(),
                BlockStructure::Rectangular,
                -1.0,
                Par::Seq,
            );
        }
        // Mirror Σ_JJ's lower triangle into its upper one, so that the gathers read either.
        for c in 0..nj {
            for r in c + 1..nj {
                out_jj[(c, r)] = out_jj[(r, c)];
            }
        }
    }
    Ok(())
}

/// The first position `≥ from` of the sorted `pattern` holding a value `≥ r`, by exponential
/// then binary search from `from`.
fn gallop(pattern: &[usize], from: usize, r: usize) -> usize {
    let rest = &pattern[from..];
    let mut step = 1;
    while step < rest.len() && rest[step] < r {
        step *= 2;
    }
    let lo = step / 2;
    let hi = (step + 1).min(rest.len());
    from + lo + rest[lo..hi].partition_point(|&x| x < r)
}

/// Gathers `Σ_II` (both triangles, column-major `|I| × |I|`) for the off-diagonal rows `rows`
/// of a supernode from the finished blocks `done` (the value array from position `base` on).
/// The rows fall into runs by supernode; for a run in supernode `K`, the rows after it are
/// all in `K`'s pattern, located once per run (`local`: their row positions in `K`'s block),
/// and each column of the run is then copied by direct indexing.
fn gather(
    layout: &FactorLayout,
    done: &[f64],
    base: usize,
    rows: &[usize],
    s_ii: &mut Vec<f64>,
    local: &mut Vec<usize>,
) -> Result<(), PgoError> {
    let ni = rows.len();
    // Every entry is written below (both triangles): grown, never cleared.
    if s_ii.len() < ni * ni {
        s_ii.resize(ni * ni, 0.0);
    }
    let mut p = 0;
    while p < ni {
        let k = layout.supernode_of[rows[p]];
        let (kb, ke) = (layout.begin[k], layout.begin[k + 1]);
        let q = p + rows[p..].partition_point(|&r| r < ke);
        let pattern = layout.pattern(k);
        local.clear();
        local.extend(rows[p..q].iter().map(|&r| r - kb));
        let mut from = 0;
        for &r in &rows[q..] {
            // Rows come in runs of consecutive indices (a variable's tangent block), which are
            // consecutive in `K`'s pattern too: try the next position, then gallop.
            let at = if pattern.get(from) == Some(&r) { from } else { gallop(pattern, from, r) };
            if pattern.get(at) != Some(&r) {
                return Err(PgoError::LinearSolver(
                    "the Cholesky factor's pattern is not closed under elimination".into(),
                ));
            }
            local.push(ke - kb + at);
            from = at + 1;
        }
        let nrk = ke - kb + pattern.len();
        let block = &done[layout.val_ptr[k] - base..layout.val_ptr[k + 1] - base];
        for c in p..q {
            let column = &block[(rows[c] - kb) * nrk..][..nrk];
            for t in c..ni {
                let v = column[local[t - p]];
                s_ii[c * ni + t] = v;
                s_ii[t * ni + c] = v;
            }
        }
        p = q;
    }
    Ok(())
}
