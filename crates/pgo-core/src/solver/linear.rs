//! Sparse Cholesky of the (damped) normal equations with faer: the symbolic factorisation is
//! computed once per structure and reused for every numeric factorisation. The matrix arrives
//! already in its fill-reducing order (module `structure`), lower triangle, which is what faer's
//! supernodal factorisation reads without copying or permuting.
//!
//! Factorisation and solves run sequentially (`Par::Seq`) so results do not depend on the
//! thread count.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

use super::structure::Structure;
use crate::error::PgoError;

/// A reusable sparse Cholesky solver for one [`Structure`].
pub(crate) struct SparseCholesky {
    pattern: SymbolicSparseColMat<usize>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    buffer: MemBuffer,
    factored: bool,
}

impl SparseCholesky {
    /// Symbolic analysis of the lower-triangular pattern of `structure`.
    pub(crate) fn new(structure: &Structure) -> Result<Self, PgoError> {
        let n = structure.n;
        let pattern = SymbolicSparseColMat::new_checked(
            n,
            n,
            structure.col_ptr.clone(),
            None,
            structure.row_idx.clone(),
        );
        // With the identity ordering faer's symbolic analysis reads its input as the upper
        // triangle whatever `Side` says; the numeric factorisation then reads the lower one.
        let (upper_ptr, upper_idx) = transpose_pattern(n, &structure.col_ptr, &structure.row_idx);
        let upper = SymbolicSparseColMat::new_checked(n, n, upper_ptr, None, upper_idx);
        let symbolic = factorize_symbolic_cholesky(
            upper.as_ref(),
            Side::Upper,
            SymmetricOrdering::Identity,
            // Pose graphs have dense 3×3 or 6×6 blocks: the supernodal factorisation is 2–3×
            // faster than the simplicial one faer's heuristic picks for some of them
            // (parking-garage: 7 ms against 17 ms per factorisation).
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                ..Default::default()
            },
        )
        .map_err(|e| PgoError::LinearSolver(format!("symbolic factorisation failed: {e:?}")))?;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        let buffer = MemBuffer::try_new(req)
            .map_err(|_| PgoError::LinearSolver("out of memory for the factorisation".into()))?;
        let l_values = vec![0.0; symbolic.len_val()];
        Ok(Self { pattern, symbolic, l_values, buffer, factored: false })
    }

    /// Number of stored entries of the Cholesky factor.
    pub(crate) fn factor_nnz(&self) -> usize {
        self.symbolic.len_val()
    }

    /// Factorises the matrix with the structure's pattern and `values` (lower triangle).
    /// Returns `false` if it is not numerically positive definite.
    pub(crate) fn factorize(&mut self, values: &[f64]) -> bool {
        let a = SparseColMatRef::new(self.pattern.as_ref(), values);
        let result = self.symbolic.factorize_numeric_llt::<f64>(
            &mut self.l_values,
            a,
            Side::Lower,
            LltRegularization::default(),
            Par::Seq,
            MemStack::new(&mut self.buffer),
            Default::default(),
        );
        self.factored = result.is_ok();
        self.factored
    }

    /// Solves `A x = rhs` in place with the last successful factorisation.
    pub(crate) fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), PgoError> {
        if !self.factored {
            return Err(PgoError::LinearSolver("solve without a factorisation".into()));
        }
        let llt = LltRef::new(&self.symbolic, &self.l_values);
        let n = rhs.len();
        let rhs = MatMut::from_column_major_slice_mut(rhs, n, 1);
        llt.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, MemStack::new(&mut self.buffer));
        Ok(())
    }
}

/// The CSC pattern of the transpose of the `n × n` CSC pattern `(col_ptr, row_idx)`, with
/// sorted row indices.
fn transpose_pattern(n: usize, col_ptr: &[usize], row_idx: &[usize]) -> (Vec<usize>, Vec<usize>) {
    let mut counts = vec![0usize; n + 1];
    for &r in row_idx {
        counts[r + 1] += 1;
    }
    for i in 0..n {
        counts[i + 1] += counts[i];
    }
    let t_ptr = counts.clone();
    let mut next = counts;
    let mut t_idx = vec![0usize; row_idx.len()];
    for c in 0..n {
        for &r in &row_idx[col_ptr[c]..col_ptr[c + 1]] {
            t_idx[next[r]] = c;
            next[r] += 1;
        }
    }
    (t_ptr, t_idx)
}
