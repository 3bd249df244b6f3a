//! Certifiably correct pose-graph optimisation: SE-Sync's objective, a solver for it, and its
//! optimality certificate (Rosen, Carlone, Bandeira, Leonard, "SE-Sync: a certifiably correct
//! algorithm for synchronization over the special Euclidean group", IJRR 38(2–3), 2019;
//! theory.md §E.6).
//!
//! # The problem
//!
//! With isotropic weights `κ`, `τ` per edge ([`SeSyncProblem::from_g2o`] reads them from the
//! information matrices exactly as SE-Sync does), minimise
//! `F(R, t) = Σ κ‖R_j − R_i R_ij‖²_F + τ‖t_j − t_i − R_i t_ij‖²` over `R_i ∈ SO(d)`,
//! `t_i ∈ ℝ^d` (no ½: the published optimal values are in this convention).
//!
//! # The solver ([`solve`])
//!
//! 1. **Chordal initialisation** of the rotations: the connection-Laplacian least squares
//!    with the first rotation fixed, each relaxed matrix projected to SO(d).
//! 2. **Local refinement** of `F` over rotations and translations together with the crate's
//!    Levenberg–Marquardt ([`SeSyncFactor`]: the optimiser's `½ Σ rᵀΩr` is `F`), converged
//!    to a relative decrease of 1e-8, then 1e-10, then 1e-12 while the certificate fails (a
//!    candidate short of stationarity shows negative curvature of the order of its gradient).
//! 3. **Certificate** ([`Certificate`], module `certificate`): `Λ` and `S = Q̃ − Λ`,
//!    `λ_min(S)` by LOBPCG and the exact positive-definiteness test of `S + ηI` by sparse
//!    Cholesky. A certified candidate is a global minimiser (up to `η`).
//!
//! A candidate that fails the certificate is returned as it is, `certified: false` with its
//! `λ_min` and eigenvector: SE-Sync's rank staircase (lifting to `St(d, r)ⁿ`, `r > d`, and
//! escaping the saddle along the eigenvector) is not implemented. On every benchmark graph
//! of `$SLAM_DATA/g2o` (crate README) the rank-`d` critical point reached from the chordal
//! start is certified.

mod certificate;
mod data;
mod factor;
mod stiefel;

use faer::Side;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use slam_core::graph::{FactorGraph, Key, Values};
use slam_core::{Se2, Se3, So3};
use thiserror::Error;

pub use certificate::Certificate;
pub use data::{SeSyncEdge, SeSyncProblem};
pub use factor::{ChordalPose, SeSyncFactor};
pub use stiefel::LiftedPose;

use crate::eigen::{EigenError, EigenOptions};
use crate::error::PgoError;
use crate::solver::{Optimizer, OptimizerOptions};
use data::{ReducedQ, row_vector};

/// Why an SE-Sync problem could not be built or solved.
#[derive(Debug, Error)]
pub enum SeSyncError {
    /// The graph has landmark observations (SE-Sync synchronises poses only).
    #[error("line {line}: SE-Sync handles pose-pose edges only, not landmark observations")]
    Landmarks {
        /// The file line of the first landmark edge.
        line: usize,
    },
    /// An edge is unusable.
    #[error("edge {edge}: {why}")]
    InvalidEdge {
        /// The file line (from a g2o graph) or the edge index.
        edge: usize,
        /// What is wrong.
        why: String,
    },
    /// The problem as a whole is unusable.
    #[error("invalid SE-Sync problem: {0}")]
    InvalidProblem(String),
    /// The measurement graph is not connected (its reduced Laplacian is singular).
    #[error("the measurement graph is not connected: some poses are not related to pose 0")]
    Disconnected,
    /// Sparse linear algebra failed for a non-numerical reason.
    #[error("sparse linear algebra failed: {0}")]
    LinearAlgebra(String),
    /// The eigen-solver refused its input.
    #[error("eigen-solver: {0}")]
    Eigen(EigenError),
    /// The local refinement failed.
    #[error("local refinement: {0}")]
    Refinement(#[from] PgoError),
}

/// The largest rank of a lifted refinement.
const MAX_RANK: usize = 10;

/// The relative-decrease tolerance of the first refinement; [`solve`] tightens it by 100×
/// per round, down to the optimizer's own, while the certificate fails.
const FIRST_REFINEMENT_TOLERANCE: f64 = 1e-8;

/// Options of [`solve`].
#[derive(Clone, Debug, PartialEq)]
pub struct SeSyncOptions {
    /// The local refinement (defaults: Levenberg–Marquardt, at most 300 iterations per round).
    /// Its relative-decrease tolerance (default 1e-12) is the tightest one used: [`solve`]
    /// first refines to 1e-8 and tightens by 100× per round only while the certificate fails.
    pub optimizer: OptimizerOptions,
    /// Relative certificate tolerance: `η = tolerance · ‖L_ρ + Σ‖` (default 1e-6).
    pub tolerance: f64,
    /// LOBPCG options for `λ_min(S)` (default: block of 4, residual tolerance 1e-8 relative).
    pub eigen: EigenOptions,
}

impl Default for SeSyncOptions {
    fn default() -> Self {
        Self {
            optimizer: OptimizerOptions {
                relative_decrease_tolerance: 1e-12,
                absolute_decrease_tolerance: 0.0,
                gradient_tolerance: 1e-10,
                max_iterations: 300,
                ..OptimizerOptions::default()
            },
            tolerance: 1e-6,
            eigen: EigenOptions { tolerance: 1e-8, block_size: 4, ..EigenOptions::default() },
        }
    }
}

/// The solution of [`solve`].
#[derive(Clone, Debug, PartialEq)]
pub struct SeSyncSolution {
    /// `F` at the solution.
    pub cost: f64,
    /// `F` at the chordal initialisation (with optimal translations).
    pub initial_cost: f64,
    /// The rotations, one `d × d` matrix per pose (pose 0's frame is the world's).
    pub rotations: Vec<DMatrix<f64>>,
    /// The translations (pose 0 at the origin).
    pub translations: Vec<DVector<f64>>,
    /// The certificate of the final candidate.
    pub certificate: Certificate,
    /// Local-refinement iterations.
    pub iterations: usize,
}

impl SeSyncSolution {
    /// The solution as planar poses (for a 2-D problem).
    pub fn poses_2d(&self) -> Option<Vec<Se2>> {
        (self.rotations.first()?.nrows() == 2).then(|| {
            self.rotations
                .iter()
                .zip(&self.translations)
                .map(|(r, t)| Se2::new(t[0], t[1], r[(1, 0)].atan2(r[(0, 0)])))
                .collect()
        })
    }
    /// The solution as spatial poses (for a 3-D problem).
    pub fn poses_3d(&self) -> Option<Vec<Se3>> {
        (self.rotations.first()?.nrows() == 3).then(|| {
            self.rotations
                .iter()
                .zip(&self.translations)
                .map(|(r, t)| {
                    let m = Matrix3::from_iterator(r.iter().copied());
                    Se3::new(So3::from_matrix_unchecked(m), Vector3::new(t[0], t[1], t[2]))
                })
                .collect()
        })
    }
}

/// `F` at the optimal translations for `rotations`, `tr(Q̃ RᵀR)`.
pub fn rotation_objective(
    problem: &SeSyncProblem,
    rotations: &[DMatrix<f64>],
) -> Result<f64, SeSyncError> {
    let q = ReducedQ::new(problem)?;
    Ok(rotation_cost(&q, rotations))
}

fn rotation_cost(q: &ReducedQ, rotations: &[DMatrix<f64>]) -> f64 {
    (0..q.d)
        .map(|k| {
            let x = row_vector(rotations, k, q.d);
            let mut y = vec![0.0; x.len()];
            q.apply(&x, &mut y);
            x.iter().zip(&y).map(|(a, b)| a * b).sum::<f64>()
        })
        .sum()
}

/// The dense `dn × dn` matrix `Q̃` (both triangles), for small problems: tests, and SDP
/// solvers that need the data matrix explicitly. Refuses `dn > 4000` (128 MB).
///
/// # Errors
///
/// [`SeSyncError::InvalidProblem`] above that size, and as [`solve`].
pub fn dense_data_matrix(problem: &SeSyncProblem) -> Result<DMatrix<f64>, SeSyncError> {
    let dn = problem.dimension() * problem.num_poses();
    if dn > 4000 {
        return Err(SeSyncError::InvalidProblem(format!(
            "a dense {dn} × {dn} data matrix is too large"
        )));
    }
    let q = ReducedQ::new(problem)?;
    let mut out = DMatrix::zeros(dn, dn);
    let mut e = vec![0.0; dn];
    let mut y = vec![0.0; dn];
    for c in 0..dn {
        e[c] = 1.0;
        q.apply(&e, &mut y);
        e[c] = 0.0;
        out.set_column(c, &DVector::from_column_slice(&y));
    }
    Ok((&out + out.transpose()) * 0.5)
}

/// Certifies candidate rotations of `problem` (see [`Certificate`]).
///
/// # Errors
///
/// As [`solve`].
pub fn certify(
    problem: &SeSyncProblem,
    rotations: &[DMatrix<f64>],
    options: &SeSyncOptions,
) -> Result<Certificate, SeSyncError> {
    check_rotations(problem, rotations)?;
    let q = ReducedQ::new(problem)?;
    certificate::certify(&q, rotations, options.tolerance, &options.eigen)
}

fn check_rotations(problem: &SeSyncProblem, rotations: &[DMatrix<f64>]) -> Result<(), SeSyncError> {
    let d = problem.dimension();
    if rotations.len() != problem.num_poses() || rotations.iter().any(|r| r.shape() != (d, d)) {
        return Err(SeSyncError::InvalidProblem(format!(
            "expected {} rotations of {d} × {d}",
            problem.num_poses()
        )));
    }
    Ok(())
}

/// Solves `problem` and certifies the result (module documentation).
///
/// # Errors
///
/// [`SeSyncError::Disconnected`] for a graph whose poses are not all related to pose 0,
/// [`SeSyncError::InvalidProblem`] for a single pose, [`SeSyncError::Refinement`] if the local
/// optimiser fails, and [`SeSyncError::LinearAlgebra`] / [`SeSyncError::Eigen`] for failures
/// of the numerical kernels.
pub fn solve(
    problem: &SeSyncProblem,
    options: &SeSyncOptions,
) -> Result<SeSyncSolution, SeSyncError> {
    let q = ReducedQ::new(problem)?;
    let mut rotations = chordal_rotations(problem)?;
    let initial_cost = rotation_cost(&q, &rotations);
    // Refine, certify, and polish further only if the certificate fails: a candidate short of
    // exact stationarity shows negative curvature of the order of its gradient.
    let mut iterations = 0;
    let mut optimizer = options.optimizer.clone();
    let tightest = optimizer.relative_decrease_tolerance;
    optimizer.relative_decrease_tolerance = tightest.max(FIRST_REFINEMENT_TOLERANCE);
    let certificate = loop {
        let (refined, its) = refine(problem, &q, &rotations, &optimizer)?;
        rotations = refined;
        iterations += its;
        let c = certificate::certify(&q, &rotations, options.tolerance, &options.eigen)?;
        if c.certified || optimizer.relative_decrease_tolerance <= tightest {
            break c;
        }
        optimizer.relative_decrease_tolerance =
            (optimizer.relative_decrease_tolerance * 1e-2).max(tightest);
    };
    let translations = q.translations(&rotations);
    let cost = problem.objective(&rotations, &translations);
    Ok(SeSyncSolution { cost, initial_cost, rotations, translations, certificate, iterations })
}

/// Chordal initialisation: `min Σ κ‖x_j − R_ijᵀ x_i‖²` per row `k` with `x_0 = e_k`, then
/// projection to SO(d).
fn chordal_rotations(problem: &SeSyncProblem) -> Result<Vec<DMatrix<f64>>, SeSyncError> {
    let (d, n) = (problem.dimension(), problem.num_poses());
    let m = d * (n - 1);
    let var = |p: usize| p.checked_sub(1);
    let mut t: Vec<Triplet<usize, usize, f64>> = Vec::new();
    let mut rhs = faer::Mat::<f64>::zeros(m, d);
    for e in problem.edges() {
        // κ‖x_j − Zᵀ x_i‖²: blocks (i,i) += κI, (j,j) += κI, (j,i) = −κZᵀ, (i,j) = −κZ.
        for a in 0..d {
            for p in [e.i, e.j] {
                if let Some(vp) = var(p) {
                    t.push(Triplet::new(vp * d + a, vp * d + a, e.kappa));
                }
            }
            for b in 0..d {
                let z = e.kappa * e.rotation[(a, b)];
                // Block (i, j) entry (a, b) = −κ Z[a, b]; (j, i) entry (b, a) the same.
                match (var(e.i), var(e.j)) {
                    (Some(vi), Some(vj)) => {
                        t.push(Triplet::new(vi * d + a, vj * d + b, -z));
                        t.push(Triplet::new(vj * d + b, vi * d + a, -z));
                    }
                    // x_0 = e_k is known: move −κZ x_0 to the right-hand side.
                    (Some(vi), None) => {
                        // Row (i, a), column (j = 0, b): rhs[(i a), k] += κ Z[a, b] δ_bk.
                        rhs[(vi * d + a, b)] += z;
                    }
                    (None, Some(vj)) => {
                        rhs[(vj * d + b, a)] += z;
                    }
                    (None, None) => {}
                }
            }
        }
    }
    t.retain(|x| x.row >= x.col);
    let h = SparseColMat::<usize, f64>::try_new_from_triplets(m, m, &t)
        .map_err(|e| SeSyncError::LinearAlgebra(format!("{e:?}")))?;
    let symbolic = SymbolicLlt::try_new(h.symbolic(), Side::Lower)
        .map_err(|e| SeSyncError::LinearAlgebra(format!("{e:?}")))?;
    let llt = Llt::try_new_with_symbolic(symbolic, h.as_ref(), Side::Lower)
        .map_err(|_| SeSyncError::Disconnected)?;
    llt.solve_in_place(rhs.as_mut());
    let mut rotations = vec![DMatrix::identity(d, d)];
    for p in 1..n {
        let mut mp = DMatrix::zeros(d, d);
        for k in 0..d {
            for a in 0..d {
                mp[(k, a)] = rhs[((p - 1) * d + a, k)];
            }
        }
        rotations.push(certificate::project_to_rotation(&mp).ok_or_else(|| {
            SeSyncError::InvalidProblem(format!("the relaxed rotation of pose {p} is degenerate"))
        })?);
    }
    Ok(rotations)
}

/// Local refinement of `F` from `blocks` (`r × d`; translations optimal for them) with pose 0
/// fixed: over SE(d) at `r = d`, over `St(d, r) × ℝʳ` per pose above.
fn refine(
    problem: &SeSyncProblem,
    q: &ReducedQ,
    blocks: &[DMatrix<f64>],
    options: &OptimizerOptions,
) -> Result<(Vec<DMatrix<f64>>, usize), SeSyncError> {
    let (d, r) = (problem.dimension(), blocks.first().map_or(0, |b| b.nrows()));
    macro_rules! lifted {
        ($d:literal: $($r:literal)*) => {
            match r {
                $($r => refine_as::<LiftedPose<$d, $r>>(problem, q, blocks, options),)*
                _ => Err(SeSyncError::InvalidProblem(format!(
                    "rank {r} is not between {} and {MAX_RANK}", $d
                ))),
            }
        };
    }
    match (d, r) {
        (2, 2) => refine_as::<Se2>(problem, q, blocks, options),
        (3, 3) => refine_as::<Se3>(problem, q, blocks, options),
        (2, _) => lifted!(2: 3 4 5 6 7 8 9 10),
        (3, _) => lifted!(3: 4 5 6 7 8 9 10),
        _ => Err(SeSyncError::InvalidProblem(format!("dimension {d} is not 2 or 3"))),
    }
}

/// [`refine`] with poses of type `G`.
fn refine_as<G: ChordalPose>(
    problem: &SeSyncProblem,
    q: &ReducedQ,
    blocks: &[DMatrix<f64>],
    options: &OptimizerOptions,
) -> Result<(Vec<DMatrix<f64>>, usize), SeSyncError> {
    let key = |p: usize| Key::<G>::new(b'x', p as u32);
    let invalid = |e: &dyn std::fmt::Display| SeSyncError::InvalidProblem(e.to_string());
    let translations = q.translations(blocks);
    let mut values = Values::new();
    for (p, (y, t)) in blocks.iter().zip(&translations).enumerate() {
        values.insert(key(p), G::from_blocks(y, t)?).map_err(|e| invalid(&e))?;
    }
    let mut graph = FactorGraph::new();
    for (k, e) in problem.edges().iter().enumerate() {
        let factor = SeSyncFactor::new(key(e.i), key(e.j), e.clone()).map_err(|e| match e {
            SeSyncError::InvalidEdge { why, .. } => SeSyncError::InvalidEdge { edge: k, why },
            other => other,
        })?;
        graph.add(factor);
    }
    let report =
        Optimizer::new(options.clone()).with_fixed([key(0).id()]).run(&graph, &mut values)?;
    let out = (0..blocks.len())
        .map(|p| values.get(key(p)).map(|x| x.rotation_block()).map_err(|e| invalid(&e)))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((out, report.iterations))
}
