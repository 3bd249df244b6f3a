//! Sparse Cholesky of the (damped) normal equations. faer computes the symbolic
//! factorisation (supernodal) once per structure; the numeric factorisation and the solves are
//! our multifrontal ones on faer's layout (module `multifrontal`), parallel over independent
//! subtrees of the elimination tree and bit-identical whatever the thread count. The matrix
//! arrives already in its fill-reducing order (module `structure`), lower triangle.
//!
//! faer's own numeric factorisation and solve remain as the fallback (for a layout the
//! multifrontal code cannot use) and as the reference of the unit tests. Its parallel kernels
//! (its `rayon` feature, `Par::rayon(n)`) were measured and dropped in an earlier session:
//! faer's supernodal factorisation visits the supernodes one after another and only splits the
//! dense kernels within one, which on pose graphs are small; with two threads one
//! factorisation of sphere2500 took 38–58 ms against 22–27 ms sequential (load 2.5–3.8), and
//! its matrix-vector products, which its solves use, did not give the same bits on 1 and 2
//! threads.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::{LltError, LltRegularization};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

use super::structure::Structure;
use crate::error::PgoError;

mod multifrontal;
use multifrontal::Multifrontal;

/// A reusable sparse Cholesky solver for one [`Structure`].
pub(crate) struct SparseCholesky {
    /// The pattern of the matrix, kept only for faer's numeric factorisation.
    pattern: Option<SymbolicSparseColMat<usize>>,
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    buffer: MemBuffer,
    factored: bool,
    /// The parallel multifrontal numeric factorisation on faer's symbolic structure (`None`
    /// if the structure does not suit it: faer's own numeric factorisation is used then).
    multifrontal: Option<Multifrontal>,
    /// Its work space (the children's update matrices).
    arena: Vec<f64>,
    /// The work space of its solves (the update vectors).
    solve_work: Vec<f64>,
    /// Positions of the diagonal entries in the matrix's value array.
    diagonal: Vec<usize>,
}

impl SparseCholesky {
    /// Symbolic analysis of the lower-triangular pattern of `structure`, with the parallel
    /// schedule planned for the current rayon pool.
    pub(crate) fn new(structure: &Structure) -> Result<Self, PgoError> {
        Self::with_threads(structure, rayon::current_num_threads())
    }

    /// As [`Self::new`], with the schedule planned for `threads` threads (1: everything on
    /// the calling thread). The results are the same bits for every `threads`.
    pub(crate) fn with_threads(structure: &Structure, threads: usize) -> Result<Self, PgoError> {
        let n = structure.n;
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
        let mut solver = Self {
            pattern: None,
            symbolic,
            l_values,
            buffer,
            factored: false,
            multifrontal: None,
            arena: Vec::new(),
            solve_work: Vec::new(),
            diagonal: structure.diagonal.clone(),
        };
        solver.multifrontal =
            Multifrontal::new(solver.layout()?, &structure.col_ptr, &structure.row_idx, threads);
        if let Some(mf) = &solver.multifrontal {
            solver.arena = vec![0.0; mf.arena_len()];
            solver.solve_work = vec![0.0; mf.solve_work_len()];
        } else {
            solver.keep_pattern(structure);
        }
        Ok(solver)
    }

    /// Keeps a copy of `structure`'s pattern, which faer's numeric factorisation reads.
    fn keep_pattern(&mut self, structure: &Structure) {
        let n = structure.n;
        self.pattern = Some(SymbolicSparseColMat::new_checked(
            n,
            n,
            structure.col_ptr.clone(),
            None,
            structure.row_idx.clone(),
        ));
    }

    /// Number of stored entries of the Cholesky factor.
    pub(crate) fn factor_nnz(&self) -> usize {
        self.symbolic.len_val()
    }

    /// Factorises the matrix with the structure's pattern and `values` (lower triangle).
    /// Returns `false` if it is not numerically positive definite.
    pub(crate) fn factorize(&mut self, values: &[f64]) -> bool {
        self.factorize_or_pivot(values).is_ok()
    }

    /// As [`Self::factorize`], but a failure names the column whose pivot was not positive.
    pub(crate) fn factorize_or_pivot(&mut self, values: &[f64]) -> Result<(), usize> {
        self.factorize_damped_or_pivot(values, 0.0)
    }

    /// Factorises `A + λI`, where `A` has the structure's pattern and `values` (lower
    /// triangle), without forming the damped matrix; `false` if it is not numerically
    /// positive definite.
    pub(crate) fn factorize_damped(&mut self, values: &[f64], lambda: f64) -> bool {
        self.factorize_damped_or_pivot(values, lambda).is_ok()
    }

    fn factorize_damped_or_pivot(&mut self, values: &[f64], lambda: f64) -> Result<(), usize> {
        let Some(mf) = &self.multifrontal else {
            if lambda == 0.0 {
                return self.factorize_with_faer(values);
            }
            let mut damped = values.to_vec();
            for &d in &self.diagonal {
                damped[d] += lambda;
            }
            return self.factorize_with_faer(&damped);
        };
        let result = mf.factorize(values, lambda, &mut self.l_values, &mut self.arena);
        self.factored = result.is_ok();
        result
    }

    /// As [`Self::factorize_or_pivot`], with faer's own (sequential, left-looking) numeric
    /// factorisation.
    fn factorize_with_faer(&mut self, values: &[f64]) -> Result<(), usize> {
        let Some(pattern) = &self.pattern else {
            // Unreachable: `new` keeps the pattern whenever this path can be taken (and the
            // tests keep it to compare with it).
            debug_assert!(false, "faer's factorisation without the matrix pattern");
            self.factored = false;
            return Err(0);
        };
        let a = SparseColMatRef::new(pattern.as_ref(), values);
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
        match result {
            Ok(_) => Ok(()),
            Err(LltError::NonPositivePivot { index }) => Err(index),
        }
    }

    /// The supernodal layout of the factor `L` (see [`FactorLayout`]).
    pub(crate) fn layout(&self) -> Result<FactorLayout, PgoError> {
        let SymbolicCholeskyRaw::Supernodal(sym) = self.symbolic.raw() else {
            // `new` forces the supernodal factorisation.
            return Err(PgoError::LinearSolver("the Cholesky factor is not supernodal".into()));
        };
        let ns = sym.n_supernodes();
        let mut begin = Vec::with_capacity(ns + 1);
        begin.extend_from_slice(sym.supernode_begin());
        begin.push(sym.nrows());
        let val_ptr = sym.col_ptr_for_val().to_vec();
        let mut row_ptr = Vec::with_capacity(ns + 1);
        let mut rows = Vec::new();
        let mut supernode_of = vec![0; sym.nrows()];
        row_ptr.push(0);
        for s in 0..ns {
            let pattern = sym.supernode(s).pattern();
            let ncols = begin[s + 1] - begin[s];
            let sorted = pattern.windows(2).all(|w| w[0] < w[1]);
            let below = pattern.first().is_none_or(|&r| r >= begin[s + 1]);
            if !sorted || !below || val_ptr[s + 1] - val_ptr[s] != (ncols + pattern.len()) * ncols {
                return Err(PgoError::LinearSolver(format!(
                    "unexpected layout of supernode {s} of the Cholesky factor"
                )));
            }
            rows.extend_from_slice(pattern);
            row_ptr.push(rows.len());
            supernode_of[begin[s]..begin[s + 1]].fill(s);
        }
        Ok(FactorLayout { begin, row_ptr, rows, val_ptr, supernode_of })
    }

    /// The values of `L`, laid out as [`FactorLayout`] describes, if the last factorisation
    /// succeeded; consumes the solver (for computations that overwrite the factor).
    pub(crate) fn into_l_values(self) -> Option<Vec<f64>> {
        self.factored.then_some(self.l_values)
    }

    /// Solves `A x = rhs` in place with the last successful factorisation.
    pub(crate) fn solve_in_place(&mut self, rhs: &mut [f64]) -> Result<(), PgoError> {
        if !self.factored {
            return Err(PgoError::LinearSolver("solve without a factorisation".into()));
        }
        if let Some(mf) = &self.multifrontal {
            mf.solve_in_place(&self.l_values, rhs, &mut self.solve_work);
            return Ok(());
        }
        self.solve_with_faer(rhs);
        Ok(())
    }

    /// As [`Self::solve_in_place`], with faer's (sequential) supernodal solve.
    fn solve_with_faer(&mut self, rhs: &mut [f64]) {
        let llt = LltRef::new(&self.symbolic, &self.l_values);
        let n = rhs.len();
        let rhs = MatMut::from_column_major_slice_mut(rhs, n, 1);
        llt.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, MemStack::new(&mut self.buffer));
    }
}

/// The supernodal layout of a Cholesky factor `L` (`A = L Lᵀ`, no permutation: the matrix
/// arrives in its elimination order). Supernode `s` holds the consecutive columns
/// `begin[s]..begin[s + 1]`; its values are one dense column-major block, at
/// `val_ptr[s]..val_ptr[s + 1]` of the value array, whose rows are those columns (the
/// diagonal block, of which only the lower triangle is meaningful) followed by the supernode's
/// off-diagonal rows `rows[row_ptr[s]..row_ptr[s + 1]]` (ascending, all `≥ begin[s + 1]`).
#[derive(Clone, Debug)]
pub(crate) struct FactorLayout {
    /// First column of each supernode, and `n` at the end.
    pub(crate) begin: Vec<usize>,
    /// Start of each supernode's off-diagonal rows in `rows`, and the total at the end.
    pub(crate) row_ptr: Vec<usize>,
    /// Off-diagonal row indices of all supernodes.
    pub(crate) rows: Vec<usize>,
    /// Start of each supernode's block in the value array, and its length at the end.
    pub(crate) val_ptr: Vec<usize>,
    /// The supernode of each column.
    pub(crate) supernode_of: Vec<usize>,
}

impl FactorLayout {
    /// Number of supernodes.
    pub(crate) fn n_supernodes(&self) -> usize {
        self.begin.len() - 1
    }

    /// The off-diagonal rows of supernode `s`.
    pub(crate) fn pattern(&self, s: usize) -> &[usize] {
        &self.rows[self.row_ptr[s]..self.row_ptr[s + 1]]
    }

    /// Position in the value array of the lower-triangle entry `(max(i, j), min(i, j))`, if it
    /// is in the stored pattern.
    pub(crate) fn position(&self, i: usize, j: usize) -> Option<usize> {
        let (i, j) = (i.max(j), i.min(j));
        let s = self.supernode_of[j];
        let (b, e) = (self.begin[s], self.begin[s + 1]);
        let pattern = self.pattern(s);
        let local = if i < e { i - b } else { e - b + pattern.binary_search(&i).ok()? };
        Some(self.val_ptr[s] + (j - b) * (e - b + pattern.len()) + local)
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

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;

    use nalgebra::{DMatrix, Vector3, Vector6};
    use rand::Rng;
    use slam_core::graph::{FactorGraph, Key, NoiseModel, Values};
    use slam_core::{LieGroup, Se3, So3};
    use slam_testkit::rng;

    use super::SparseCholesky;
    use crate::BetweenFactor;
    use crate::solver::{OptimizerOptions, hessian_at};

    /// A random 3-D pose graph: a chain of `n` poses with loop edges to random earlier poses
    /// (random spanning structure, so the elimination tree has subtrees of every size), poses
    /// and measurements perturbed.
    fn graph(n: usize, loops: usize, seed: u64) -> (FactorGraph, Values) {
        let mut r = rng(seed);
        let mut v = Values::new();
        let key = |i: usize| Key::<Se3>::new(b'x', i as u32);
        let mut twist = |s: f64| Vector6::from_fn(|_, _| r.random_range(-s..s));
        let poses: Vec<Se3> = (0..n)
            .map(|i| {
                let t = i as f64 * 0.2;
                Se3::new(So3::rz(t), Vector3::new(t.cos() * 4.0, t.sin() * 4.0, 0.1 * t))
                    .compose(&Se3::exp(&twist(0.3)))
            })
            .collect();
        let info = NoiseModel::from_information(DMatrix::identity(6, 6) * 50.0).unwrap();
        let mut g = FactorGraph::new();
        let mut r = rng(seed + 1);
        for i in 1..n {
            let z = poses[i - 1].between(&poses[i]);
            g.add(BetweenFactor::new(key(i - 1), key(i), z, info.clone()).unwrap());
        }
        for _ in 0..loops {
            let i = r.random_range(0..n);
            let j = r.random_range(0..n);
            if i != j {
                let z = poses[i].between(&poses[j]);
                g.add(BetweenFactor::new(key(i), key(j), z, info.clone()).unwrap());
            }
        }
        for (i, p) in poses.iter().enumerate() {
            // Away from the measurements' poses, so the Hessian is not the noise-free one.
            let t = Vector6::new(0.01, -0.02, 0.03, 0.1, 0.0, -0.1) * (i % 5) as f64;
            v.insert(key(i), p.compose(&Se3::exp(&t))).unwrap();
        }
        (g, v)
    }

    /// Poses on a `k × k` grid with edges to their right and lower neighbours.
    fn grid(k: usize) -> (FactorGraph, Values) {
        let key = |i: usize, j: usize| Key::<Se3>::new(b'x', (i * k + j) as u32);
        let pose = |i: usize, j: usize| {
            let t = Vector6::new(0.01 * i as f64, -0.02 * j as f64, 0.03, i as f64, j as f64, 0.0);
            Se3::exp(&t)
        };
        let info = NoiseModel::from_information(DMatrix::identity(6, 6) * 20.0).unwrap();
        let mut g = FactorGraph::new();
        let mut v = Values::new();
        for i in 0..k {
            for j in 0..k {
                v.insert(key(i, j), pose(i, j).compose(&Se3::exp(&Vector6::repeat(0.01)))).unwrap();
                for (a, b) in [(i + 1, j), (i, j + 1)] {
                    if a < k && b < k {
                        let z = pose(i, j).between(&pose(a, b));
                        g.add(BetweenFactor::new(key(i, j), key(a, b), z, info.clone()).unwrap());
                    }
                }
            }
        }
        (g, v)
    }

    /// Factorises `values` on `threads` threads (the schedule is planned for that many).
    fn factor_on(
        threads: usize,
        structure: &super::Structure,
        values: &[f64],
    ) -> (Result<Vec<f64>, usize>, Result<Vec<f64>, usize>) {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut solver = SparseCholesky::new(structure).unwrap();
            solver.keep_pattern(structure);
            let tasks =
                solver.multifrontal.as_ref().expect("the multifrontal path").parallel_tasks();
            if threads > 1 && structure.n > 1000 {
                assert!(tasks > 1, "{threads} threads: {tasks} parallel tasks");
            }
            let ours = solver.factorize_or_pivot(values).map(|()| solver.l_values.clone());
            let faer = solver.factorize_with_faer(values).map(|()| solver.l_values.clone());
            (ours, faer)
        })
    }

    /// Solves `H x = b` for a fixed pseudo-random `b` on `threads` threads with our solve
    /// and with faer's (both with our factor).
    fn solve_on(
        threads: usize,
        structure: &super::Structure,
        values: &[f64],
    ) -> (Vec<f64>, Vec<f64>) {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut solver = SparseCholesky::new(structure).unwrap();
            solver.keep_pattern(structure);
            solver.factorize_or_pivot(values).expect("positive definite");
            let b: Vec<f64> = (0..structure.n).map(|i| ((i * 7919) % 101) as f64 - 50.0).collect();
            let mut ours = b.clone();
            solver.solve_in_place(&mut ours).unwrap();
            let mut faer = b;
            solver.solve_with_faer(&mut faer);
            (ours, faer)
        })
    }

    #[test]
    fn multifrontal_factor_and_solve_match_faers_and_not_the_thread_count() {
        let cases = [(40, 10, 1), (300, 120, 2), (600, 40, 3), (5, 0, 4), (0, 0, 0)];
        for (n, loops, seed) in cases {
            // The last case: a 24 × 24 grid, whose top separators are large enough for the
            // dense kernels to run on several threads.
            let (g, v) = if n == 0 { grid(24) } else { graph(n, loops, seed) };
            let fixed = BTreeSet::from([Key::<Se3>::new(b'x', 0).id()]);
            let (structure, h) = hessian_at(&g, &v, &fixed, &OptimizerOptions::default()).unwrap();
            let (reference, faer) = factor_on(1, &structure, &h);
            let reference = reference.expect("positive definite");
            let faer = faer.expect("positive definite");
            let layout = SparseCholesky::new(&structure).unwrap().layout().unwrap();
            let scale = reference.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for s in 0..layout.n_supernodes() {
                let nc = layout.begin[s + 1] - layout.begin[s];
                let m = nc + layout.pattern(s).len();
                for j in 0..nc {
                    for i in 0..m {
                        let k = layout.val_ptr[s] + j * m + i;
                        if i < j {
                            assert_eq!(reference[k], 0.0, "strict upper triangle of block {s}");
                        } else {
                            let d = (reference[k] - faer[k]).abs();
                            assert!(
                                d <= 1e-12 * scale,
                                "L[{k}]: {} vs faer {}",
                                reference[k],
                                faer[k]
                            );
                        }
                    }
                }
            }
            // Damping inside the factorisation is damping the matrix first, to the bit.
            let mut solver = SparseCholesky::new(&structure).unwrap();
            assert!(solver.factorize_damped(&h, 0.25));
            let inside = solver.l_values.clone();
            let mut damped = h.clone();
            for &d in &structure.diagonal {
                damped[d] += 0.25;
            }
            solver.factorize_or_pivot(&damped).expect("positive definite");
            assert!(inside.iter().zip(&solver.l_values).all(|(a, b)| a.to_bits() == b.to_bits()));
            let (x, faer_x) = solve_on(1, &structure, &h);
            let x_scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (a, b) in x.iter().zip(&faer_x) {
                assert!((a - b).abs() <= 1e-10 * x_scale, "solve: {a} vs faer {b}");
            }
            for threads in [2, 3, 4] {
                let (y, _) = solve_on(threads, &structure, &h);
                assert!(
                    y.iter().zip(&x).all(|(a, b)| a.to_bits() == b.to_bits()),
                    "n = {n}: the solve on {threads} threads differs from one thread's"
                );
                let (ours, _) = factor_on(threads, &structure, &h);
                let ours = ours.expect("positive definite");
                assert!(
                    ours.iter().zip(&reference).all(|(a, b)| a.to_bits() == b.to_bits()),
                    "n = {n}: the factor on {threads} threads differs from one thread's"
                );
            }
        }
    }

    #[test]
    fn a_non_positive_pivot_is_named_whatever_the_thread_count() {
        let (g, v) = graph(300, 120, 5);
        let fixed = BTreeSet::from([Key::<Se3>::new(b'x', 0).id()]);
        let (structure, mut h) = hessian_at(&g, &v, &fixed, &OptimizerOptions::default()).unwrap();
        // Break positive definiteness at two columns in different parts of the tree.
        for c in [structure.n / 3, structure.n - 2] {
            h[structure.diagonal[c]] = -1.0;
        }
        let (first, faer) = factor_on(1, &structure, &h);
        let column = first.expect_err("not positive definite");
        assert_eq!(Err(column), faer.map(|_| ()), "faer stops at the same column");
        for threads in [2, 3] {
            let (ours, _) = factor_on(threads, &structure, &h);
            assert_eq!(ours.map(|_| ()), Err(column), "{threads} threads");
        }
    }
}
