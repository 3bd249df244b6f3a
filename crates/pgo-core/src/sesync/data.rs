//! The SE-Sync problem data: isotropic edge weights, the objective, and the
//! translation-eliminated rotation data matrix `Q̃` as an operator (theory.md §E.6).
//!
//! # The quadratic form
//!
//! The objective `F(R, t) = Σ κ‖R_j − R_i R_ij‖²_F + τ‖t_j − t_i − R_i t_ij‖²` separates over
//! the `d` coordinates: with `x_i` the `k`-th row of `R_i` (as a column) and `s_i` the `k`-th
//! coordinate of `t_i`, each coordinate contributes the same quadratic form
//!
//! ```text
//! [s; x]ᵀ [ L_τ   V     ] [s; x],   L_τ: the τ-weighted graph Laplacian (n × n),
//!         [ Vᵀ   L_ρ + Σ ]          L_ρ: the κ-weighted connection Laplacian (dn × dn),
//! ```
//!
//! where edge `e = (i, j)` adds `κ I` to blocks `(i, i)` and `(j, j)` of `L_ρ`, `−κ R_ij` to
//! block `(i, j)` and `−κ R_ijᵀ` to `(j, i)`; `τ t_ij t_ijᵀ` to block `(i, i)` of `Σ`; and
//! `+τ t_ijᵀ` to `V[i, block i]`, `−τ t_ijᵀ` to `V[j, block i]`. Minimising over the
//! translations (the columns of `V` sum to zero, so fixing one translation loses nothing)
//! leaves `F(R) = tr(Q̃ RᵀR)` with `R = [R_1 ⋯ R_n]` and
//!
//! ```text
//! Q̃ = L_ρ + Σ − V_aᵀ L_a⁻¹ V_a,
//! ```
//!
//! `L_a`, `V_a` being `L_τ` and `V` without the anchor's row (and column). `Q̃` is dense;
//! [`ReducedQ`] applies it with sparse products and one sparse Cholesky factor of `L_a`.

use faer::Side;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::Llt;
use faer::sparse::{SparseColMat, Triplet};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6};

use super::SeSyncError;
use crate::g2o::{Dimension, EdgeKind, G2oGraph};

/// One relative-pose measurement with SE-Sync's isotropic weights.
#[derive(Clone, Debug, PartialEq)]
pub struct SeSyncEdge {
    /// Index of the first pose.
    pub i: usize,
    /// Index of the second pose.
    pub j: usize,
    /// `R_ij` (`d × d`).
    pub rotation: DMatrix<f64>,
    /// `t_ij` (`d`).
    pub translation: DVector<f64>,
    /// Rotation weight `κ`.
    pub kappa: f64,
    /// Translation weight `τ`.
    pub tau: f64,
}

/// A pose graph in SE-Sync's form: `n` poses in dimension `d` (2 or 3) and weighted edges.
#[derive(Clone, Debug, PartialEq)]
pub struct SeSyncProblem {
    d: usize,
    n: usize,
    ids: Vec<u32>,
    edges: Vec<SeSyncEdge>,
}

/// `‖M‖²_F`.
fn frobenius2(m: &DMatrix<f64>) -> f64 {
    m.iter().map(|v| v * v).sum()
}

impl SeSyncProblem {
    /// A problem from its parts. Poses are `0..n`; `d` must be 2 or 3 and every edge must
    /// join two distinct poses with `d × d` rotation, `d` translation and positive finite
    /// weights.
    ///
    /// # Errors
    ///
    /// [`SeSyncError::InvalidEdge`] naming the edge index and what is wrong with it.
    pub fn new(d: usize, n: usize, edges: Vec<SeSyncEdge>) -> Result<Self, SeSyncError> {
        if d != 2 && d != 3 {
            return Err(SeSyncError::InvalidProblem(format!("dimension {d} is not 2 or 3")));
        }
        if n == 0 {
            return Err(SeSyncError::InvalidProblem("no poses".into()));
        }
        for (k, e) in edges.iter().enumerate() {
            let bad = |why: String| SeSyncError::InvalidEdge { edge: k, why };
            if e.i >= n || e.j >= n {
                return Err(bad(format!("pose index {} or {} is not below {n}", e.i, e.j)));
            }
            if e.i == e.j {
                return Err(bad(format!("joins pose {} to itself", e.i)));
            }
            if e.rotation.shape() != (d, d) || e.translation.len() != d {
                return Err(bad(format!("measurement is not {d}-dimensional")));
            }
            if !(e.kappa.is_finite() && e.kappa > 0.0 && e.tau.is_finite() && e.tau > 0.0) {
                return Err(bad(format!(
                    "weights κ = {}, τ = {} are not positive",
                    e.kappa, e.tau
                )));
            }
            if e.rotation.iter().chain(e.translation.iter()).any(|v| !v.is_finite()) {
                return Err(bad("measurement is not finite".into()));
            }
        }
        Ok(Self { d, n, ids: (0..n as u32).collect(), edges })
    }

    /// The pose-pose edges of a g2o graph with SE-Sync's weights (theory.md §E.2, as SE-Sync
    /// reads g2o files): 2-D `τ = 2 / tr(Ω_t⁻¹)`, `κ = Ω_θθ`; 3-D `τ = 3 / tr(Ω_t⁻¹)`,
    /// `κ = 3 / (2 tr(Ω_q⁻¹))` with `Ω_q` the file's quaternion block (recovered from the stored
    /// information through the graph's [`QuaternionSemantics`](crate::g2o::QuaternionSemantics)).
    /// Poses are indexed in ascending id order ([`SeSyncProblem::pose_ids`]).
    ///
    /// # Errors
    ///
    /// [`SeSyncError::Landmarks`] if the graph has landmark edges (SE-Sync is for pose graphs),
    /// [`SeSyncError::InvalidEdge`] (naming the file line) for an information block that is
    /// not positive definite.
    pub fn from_g2o(g: &G2oGraph) -> Result<Self, SeSyncError> {
        let ids: Vec<u32> = g.pose_ids().into_iter().collect();
        let index = |id: u32| ids.binary_search(&id).ok();
        let d = match g.dimension {
            Dimension::Two => 2,
            Dimension::Three => 3,
        };
        let mut edges = Vec::with_capacity(g.edges.len());
        for e in &g.edges {
            let bad = |why: &str| SeSyncError::InvalidEdge { edge: e.line, why: why.to_owned() };
            let (i, j, rotation, translation, kappa, tau) = match e.kind {
                EdgeKind::Se2 { from, to, measurement, information } => {
                    let omega_t = information.fixed_view::<2, 2>(0, 0).into_owned();
                    let cov_t = omega_t
                        .try_inverse()
                        .ok_or_else(|| bad("translation information is singular"))?;
                    let r = measurement.rotation().matrix();
                    let t = measurement.translation();
                    (
                        from,
                        to,
                        DMatrix::from_iterator(2, 2, r.iter().copied()),
                        DVector::from_iterator(2, t.iter().copied()),
                        information[(2, 2)],
                        2.0 / cov_t.trace(),
                    )
                }
                EdgeKind::Se3 { from, to, measurement, information } => {
                    let file: Matrix6<f64> =
                        g.quaternion_semantics.se3_information_to_file(&information);
                    let omega_t: Matrix3<f64> = file.fixed_view::<3, 3>(0, 0).into_owned();
                    let omega_q: Matrix3<f64> = file.fixed_view::<3, 3>(3, 3).into_owned();
                    let cov_t = omega_t
                        .try_inverse()
                        .ok_or_else(|| bad("translation information is singular"))?;
                    let cov_q = omega_q
                        .try_inverse()
                        .ok_or_else(|| bad("rotation information is singular"))?;
                    let r = measurement.rotation().matrix();
                    let t = measurement.translation();
                    (
                        from,
                        to,
                        DMatrix::from_iterator(3, 3, r.iter().copied()),
                        DVector::from_iterator(3, t.iter().copied()),
                        3.0 / (2.0 * cov_q.trace()),
                        3.0 / cov_t.trace(),
                    )
                }
                EdgeKind::Se2Xy { .. } => return Err(SeSyncError::Landmarks { line: e.line }),
            };
            if !(kappa.is_finite() && kappa > 0.0 && tau.is_finite() && tau > 0.0) {
                return Err(bad("information is not positive definite"));
            }
            let (Some(i), Some(j)) = (index(i), index(j)) else {
                return Err(bad("names a vertex that is not a pose"));
            };
            edges.push(SeSyncEdge { i, j, rotation, translation, kappa, tau });
        }
        let mut p = Self::new(d, ids.len(), edges).map_err(|e| match e {
            SeSyncError::InvalidEdge { edge, why } => {
                SeSyncError::InvalidEdge { edge: g.edges[edge].line, why }
            }
            other => other,
        })?;
        p.ids = ids;
        Ok(p)
    }

    /// Dimension `d` (2 or 3).
    pub fn dimension(&self) -> usize {
        self.d
    }
    /// Number of poses `n`.
    pub fn num_poses(&self) -> usize {
        self.n
    }
    /// The edges.
    pub fn edges(&self) -> &[SeSyncEdge] {
        &self.edges
    }
    /// The g2o vertex id of each pose index (`0..n` for a problem built with
    /// [`SeSyncProblem::new`]).
    pub fn pose_ids(&self) -> &[u32] {
        &self.ids
    }

    /// `F(R, t) = Σ κ‖R_j − R_i R_ij‖²_F + τ‖t_j − t_i − R_i t_ij‖²` (SE-Sync's objective; no ½).
    ///
    /// # Panics
    ///
    /// If `rotations` or `translations` do not hold `n` matrices `d × d` and vectors of `d`.
    pub fn objective(&self, rotations: &[DMatrix<f64>], translations: &[DVector<f64>]) -> f64 {
        assert!(rotations.len() == self.n && translations.len() == self.n, "one pose per index");
        self.edges
            .iter()
            .map(|e| {
                let (ri, rj) = (&rotations[e.i], &rotations[e.j]);
                let rot = frobenius2(&(rj - ri * &e.rotation));
                let tr =
                    (&translations[e.j] - &translations[e.i] - ri * &e.translation).norm_squared();
                e.kappa * rot + e.tau * tr
            })
            .sum()
    }
}

/// A sparse matrix in compressed columns with both triangles stored, for mat-vecs.
#[derive(Clone, Debug)]
pub(crate) struct Csc {
    pub(crate) nrows: usize,
    pub(crate) ncols: usize,
    pub(crate) col_ptr: Vec<usize>,
    pub(crate) row_idx: Vec<usize>,
    pub(crate) val: Vec<f64>,
}

impl Csc {
    /// From triplets (duplicates summed).
    pub(crate) fn from_triplets(
        nrows: usize,
        ncols: usize,
        triplets: &[Triplet<usize, usize, f64>],
    ) -> Result<Self, SeSyncError> {
        let m = SparseColMat::<usize, f64>::try_new_from_triplets(nrows, ncols, triplets)
            .map_err(|e| SeSyncError::LinearAlgebra(format!("{e:?}")))?;
        let s = m.symbolic();
        Ok(Self {
            nrows,
            ncols,
            col_ptr: s.col_ptr().to_vec(),
            row_idx: s.row_idx().to_vec(),
            val: m.val().to_vec(),
        })
    }
    /// `y = A x`.
    pub(crate) fn mul(&self, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..self.ncols {
            let xc = x[c];
            if xc != 0.0 {
                for k in self.col_ptr[c]..self.col_ptr[c + 1] {
                    y[self.row_idx[k]] += self.val[k] * xc;
                }
            }
        }
    }
    /// `y = Aᵀ x`.
    pub(crate) fn mul_transpose(&self, x: &[f64], y: &mut [f64]) {
        for (c, yc) in y.iter_mut().enumerate().take(self.ncols) {
            *yc = (self.col_ptr[c]..self.col_ptr[c + 1])
                .map(|k| self.val[k] * x[self.row_idx[k]])
                .sum();
        }
    }
}

/// `Q̃` as an operator, with the pieces needed to recover translations and to form the
/// certificate matrix (module documentation).
pub(crate) struct ReducedQ {
    pub(crate) d: usize,
    pub(crate) n: usize,
    /// The translation anchor (pose 0).
    pub(crate) anchor: usize,
    /// `L_ρ + Σ` (`dn × dn`, both triangles), as triplets and compressed.
    pub(crate) rot_triplets: Vec<Triplet<usize, usize, f64>>,
    pub(crate) rot: Csc,
    /// `V_a` (`(n−1) × dn`), as triplets and compressed.
    pub(crate) v_triplets: Vec<Triplet<usize, usize, f64>>,
    pub(crate) v: Csc,
    /// `L_a` (lower triangle) as triplets, and its Cholesky factor.
    pub(crate) lap_triplets: Vec<Triplet<usize, usize, f64>>,
    llt: Llt<usize, f64>,
}

impl ReducedQ {
    /// Assembles the matrices of `problem` with the translation of pose 0 fixed.
    pub(crate) fn new(problem: &SeSyncProblem) -> Result<Self, SeSyncError> {
        let (d, n) = (problem.d, problem.n);
        let anchor = 0;
        // Reduced translation index of pose p (None for the anchor).
        let tr = |p: usize| if p == anchor { None } else { Some(p - 1) };
        let mut rot_triplets = Vec::with_capacity(problem.edges.len() * 4 * d * d);
        let mut v_triplets = Vec::with_capacity(problem.edges.len() * 2 * d);
        let mut lap_triplets = Vec::with_capacity(problem.edges.len() * 3);
        for e in &problem.edges {
            let (i, j) = (e.i, e.j);
            for a in 0..d {
                rot_triplets.push(Triplet::new(i * d + a, i * d + a, e.kappa));
                rot_triplets.push(Triplet::new(j * d + a, j * d + a, e.kappa));
                for b in 0..d {
                    let r = e.kappa * e.rotation[(a, b)];
                    rot_triplets.push(Triplet::new(i * d + a, j * d + b, -r));
                    rot_triplets.push(Triplet::new(j * d + b, i * d + a, -r));
                    let tt = e.tau * e.translation[a] * e.translation[b];
                    rot_triplets.push(Triplet::new(i * d + a, i * d + b, tt));
                }
            }
            for a in 0..d {
                let v = e.tau * e.translation[a];
                if let Some(ti) = tr(i) {
                    v_triplets.push(Triplet::new(ti, i * d + a, v));
                }
                if let Some(tj) = tr(j) {
                    v_triplets.push(Triplet::new(tj, i * d + a, -v));
                }
            }
            match (tr(i), tr(j)) {
                (Some(ti), Some(tj)) => {
                    lap_triplets.push(Triplet::new(ti, ti, e.tau));
                    lap_triplets.push(Triplet::new(tj, tj, e.tau));
                    lap_triplets.push(Triplet::new(ti.max(tj), ti.min(tj), -e.tau));
                }
                (Some(t), None) | (None, Some(t)) => {
                    lap_triplets.push(Triplet::new(t, t, e.tau));
                }
                (None, None) => {}
            }
        }
        let rot = Csc::from_triplets(d * n, d * n, &rot_triplets)?;
        let v = Csc::from_triplets(n - 1, d * n, &v_triplets)?;
        let lap = SparseColMat::<usize, f64>::try_new_from_triplets(n - 1, n - 1, &lap_triplets)
            .map_err(|e| SeSyncError::LinearAlgebra(format!("{e:?}")))?;
        let llt = if n > 1 {
            Llt::try_new_with_symbolic(
                faer::sparse::linalg::solvers::SymbolicLlt::try_new(lap.symbolic(), Side::Lower)
                    .map_err(|e| SeSyncError::LinearAlgebra(format!("{e:?}")))?,
                lap.as_ref(),
                Side::Lower,
            )
            .map_err(|_| SeSyncError::Disconnected)?
        } else {
            return Err(SeSyncError::InvalidProblem("a single pose has nothing to solve".into()));
        };
        Ok(Self { d, n, anchor, rot_triplets, rot, v_triplets, v, lap_triplets, llt })
    }

    /// The Gershgorin bound of `L_ρ + Σ` (its largest absolute row sum), an upper bound on
    /// `‖Q̃‖₂` since `0 ⪯ Q̃ ⪯ L_ρ + Σ`.
    pub(crate) fn norm_bound(&self) -> f64 {
        let mut rows = vec![0.0f64; self.rot.nrows];
        for (k, &r) in self.rot.row_idx.iter().enumerate() {
            rows[r] += self.rot.val[k].abs();
        }
        rows.into_iter().fold(0.0, f64::max)
    }

    /// `L_a⁻¹ b` for `b` of length `n − 1`, in place.
    pub(crate) fn solve_translations(&self, b: &mut [f64]) {
        let m = b.len();
        let mat = faer::MatMut::from_column_major_slice_mut(b, m, 1);
        self.llt.solve_in_place(mat);
    }

    /// `y = Q̃ x` for `x` of length `dn`.
    pub(crate) fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.rot.mul(x, y);
        let mut w = vec![0.0; self.n - 1];
        self.v.mul(x, &mut w);
        self.solve_translations(&mut w);
        let mut z = vec![0.0; self.d * self.n];
        self.v.mul_transpose(&w, &mut z);
        y.iter_mut().zip(&z).for_each(|(a, b)| *a -= b);
    }

    /// `Q̃ X` for the columns of `x` (`dn × r`), with one batched solve of `L_a`.
    pub(crate) fn apply_columns(&self, x: &DMatrix<f64>) -> DMatrix<f64> {
        let (dn, r) = x.shape();
        let m = self.n - 1;
        let mut out = DMatrix::zeros(dn, r);
        let mut w = faer::Mat::<f64>::zeros(m, r);
        let mut col = vec![0.0; m];
        for k in 0..r {
            let xk = x.column(k);
            let xk = xk.as_slice();
            self.rot.mul(xk, out.column_mut(k).as_mut_slice());
            self.v.mul(xk, &mut col);
            for (i, v) in col.iter().enumerate() {
                w[(i, k)] = *v;
            }
        }
        self.llt.solve_in_place(w.as_mut());
        let mut z = vec![0.0; dn];
        for k in 0..r {
            for (i, v) in col.iter_mut().enumerate() {
                *v = w[(i, k)];
            }
            self.v.mul_transpose(&col, &mut z);
            out.column_mut(k).iter_mut().zip(&z).for_each(|(a, b)| *a -= b);
        }
        out
    }

    /// The optimal translations for `rotations` (pose 0 at the origin): `t_a = −L_a⁻¹ V_a x_k`
    /// per coordinate `k`, `x_k` the `k`-th rows of the rotations. For lifted `r × d` blocks
    /// the translations have `r` coordinates.
    pub(crate) fn translations(&self, rotations: &[DMatrix<f64>]) -> Vec<DVector<f64>> {
        let (d, n) = (self.d, self.n);
        let r = rotations.first().map_or(d, |b| b.nrows());
        let mut t = vec![DVector::zeros(r); n];
        for k in 0..r {
            let x = row_vector(rotations, k, d);
            let mut w = vec![0.0; n - 1];
            self.v.mul(&x, &mut w);
            self.solve_translations(&mut w);
            for p in 0..n {
                if p != self.anchor {
                    t[p][k] = -w[p - 1];
                }
            }
        }
        t
    }
}

/// `x_k`: the `k`-th rows of the rotations (or of lifted `r × d` blocks) stacked (pose `p` at
/// `p·d..p·d + d`), i.e. the `k`-th column of `Rᵀ` (`Yᵀ`).
pub(crate) fn row_vector(rotations: &[DMatrix<f64>], k: usize, d: usize) -> Vec<f64> {
    let mut x = vec![0.0; d * rotations.len()];
    for (p, r) in rotations.iter().enumerate() {
        for a in 0..d {
            x[p * d + a] = r[(k, a)];
        }
    }
    x
}
