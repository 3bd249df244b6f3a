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
//! # The solver ([`solve`]): a Riemannian staircase
//!
//! 1. **Initialisation** of the rotations ([`Initialization`]; default chordal: the
//!    connection-Laplacian least squares with the first rotation fixed, each relaxed matrix
//!    projected to SO(d)).
//! 2. **Local refinement at rank `d`** of `F` over rotations and translations together with
//!    the crate's Levenberg–Marquardt ([`SeSyncFactor`]: the optimiser's `½ Σ rᵀΩr` is `F`)
//!    to a relative decrease of 1e-8. If LM stopped at its iteration limit, or the certificate
//!    fails by little (`−10³ η ≤ λ_min < −η`: a candidate short of stationarity shows negative
//!    curvature of the order of its gradient), the candidate is polished by the Riemannian
//!    trust-region method (module `rtr`: exact Hessian, preconditioned truncated CG, the
//!    translations eliminated through `Q̃`) and certified again. Far more negative curvature is
//!    a saddle or a spurious minimum, escaped at once.
//! 3. **Certificate** ([`Certificate`], module `certificate`): `Λ` and `S = Q̃ − Λ`,
//!    `λ_min(S)` by LOBPCG and the exact positive-definiteness test of `S + ηI` by sparse
//!    Cholesky. At rank `d` a certified candidate is a global minimiser (up to `η`); at rank
//!    `r > d`, `YᵀY` solves the SDP relaxation, whose value bounds `F*` from below.
//! 4. **Saddle escape** (module `staircase`) when the certificate fails and
//!    `r < d + max_rank_increase`: `[Y; α vᵀ]` projected to `St(d, r + 1)`, `v` the eigenvector
//!    of `λ_min`, with backtracking on `α`; then the trust-region method at rank `r + 1` over
//!    `St(d, r + 1)ⁿ` (its Hessian follows the negative curvature LM cannot see) and back to 3.
//! 5. **Rounding** ([`round_solution`]) of a rank-`r > d` end point to SO(d) (top-`d` rows of
//!    its SVD, reflection fixed, blocks projected), refinement at rank `d` from there, and the
//!    certificate of the result.
//!
//! A level whose certificate fails at the largest rank (or whose escape finds no descent) ends
//! the staircase all the same: its point is rounded (if `r > d`) and refined at rank `d`, and
//! the result reports the certificate of that candidate, normally `certified: false` with its
//! `λ_min` and eigenvector (and no [`SeSyncSolution::relaxation_value`]).
//! From the chordal start every benchmark graph of `$SLAM_DATA/g2o` (crate README) is
//! certified at rank `d`, so steps 4–5 never run there and results and times are those of the
//! rank-`d` solver; from a random start the staircase is what reaches the optimum.

mod certificate;
mod data;
mod factor;
mod init;
mod rtr;
mod staircase;

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use slam_core::graph::{FactorGraph, Key, Values};
use slam_core::stages::Termination;
use slam_core::{Se2, Se3, So3};
use thiserror::Error;

pub use certificate::Certificate;
pub use data::{SeSyncEdge, SeSyncProblem};
pub use factor::{ChordalPose, SeSyncFactor};
pub use init::Initialization;
pub use rtr::TrustRegionOptions;
pub use staircase::{escape_point, round_solution};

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
    /// The options are unusable.
    #[error("invalid SE-Sync options: {0}")]
    InvalidOptions(String),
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

/// The trust-region preconditioner's shift: `σ = PRECONDITIONER_SHIFT · ‖L_ρ + Σ‖`.
const PRECONDITIONER_SHIFT: f64 = 1e-6;

/// A failed certificate with `λ_min < −SADDLE_RATIO·η` is taken as a saddle (or a spurious
/// local minimum) to escape, not as a candidate to polish: on the benchmark graphs the
/// rank-`d` candidates certify with `|λ_min| ≤ 1.4·10⁻³ η`, while the critical points reached
/// from random starts (tests, README) fail with `λ_min ≈ −10⁴…−10⁵ η`. (A misjudged case costs
/// only time: the escape descends and the next level refines further.)
const SADDLE_RATIO: f64 = 1e3;

/// Options of [`solve`].
#[derive(Clone, Debug, PartialEq)]
pub struct SeSyncOptions {
    /// The rank-`d` refinement (defaults: Levenberg–Marquardt to a relative decrease of 1e-8,
    /// at most 300 iterations); a candidate it leaves just short of the certificate is polished
    /// by the trust-region method.
    pub optimizer: OptimizerOptions,
    /// Relative certificate tolerance: `η = tolerance · ‖L_ρ + Σ‖` (default 1e-6).
    pub tolerance: f64,
    /// LOBPCG options for `λ_min(S)` (default: block of 4, residual tolerance 1e-8 relative).
    pub eigen: EigenOptions,
    /// Where the rank-`d` refinement starts (default [`Initialization::Chordal`]).
    pub initialization: Initialization,
    /// The staircase climbs at most to rank `d + max_rank_increase` (default 5, SE-Sync's
    /// `r_max = 10` for 3-D; 0 disables the staircase, so a rank-`d` candidate that fails the
    /// certificate is returned as it is).
    pub max_rank_increase: usize,
    /// The trust-region method that polishes rank-`d` candidates and optimises above rank `d`.
    pub trust_region: TrustRegionOptions,
    /// Smallest saddle-escape step tried, as a fraction of the first (default 1e-6; the step
    /// halves from `α₀ = 1 / max_i ‖v_i‖`, about 20 trials down to it).
    pub escape_min_step: f64,
}

impl Default for SeSyncOptions {
    fn default() -> Self {
        Self {
            optimizer: OptimizerOptions {
                relative_decrease_tolerance: 1e-8,
                absolute_decrease_tolerance: 0.0,
                gradient_tolerance: 1e-10,
                max_iterations: 300,
                ..OptimizerOptions::default()
            },
            tolerance: 1e-6,
            eigen: EigenOptions { tolerance: 1e-8, block_size: 4, ..EigenOptions::default() },
            initialization: Initialization::Chordal,
            max_rank_increase: 5,
            trust_region: TrustRegionOptions::default(),
            escape_min_step: 1e-6,
        }
    }
}

/// One level of the staircase: the rank-`r` critical point reached and its certificate.
#[derive(Clone, Debug, PartialEq)]
pub struct StaircaseLevel {
    /// The rank `r`.
    pub rank: usize,
    /// Local-refinement iterations at this rank: LM iterations (plus trust-region steps if the
    /// candidate was polished) at rank `d`, trust-region steps above.
    pub iterations: usize,
    /// `tr(Q̃ YᵀY)` at the critical point (at rank `d`, `F` with optimal translations).
    pub cost: f64,
    /// Whether the certificate held here.
    pub certified: bool,
    /// LOBPCG's `λ_min(S)` here.
    pub lambda_min: f64,
    /// The saddle-escape step `α` to rank `r + 1`, if the staircase went on.
    pub escape_step: Option<f64>,
    /// `tr(Q̃ Y⁺ᵀY⁺)` at the escape point, if the staircase went on.
    pub escape_cost: Option<f64>,
}

/// The solution of [`solve`].
#[derive(Clone, Debug, PartialEq)]
pub struct SeSyncSolution {
    /// `F` at the solution.
    pub cost: f64,
    /// `F` at the initial rotations (with optimal translations).
    pub initial_cost: f64,
    /// The rotations, one `d × d` matrix per pose (pose 0's frame is the world's).
    pub rotations: Vec<DMatrix<f64>>,
    /// The translations (pose 0 at the origin).
    pub translations: Vec<DVector<f64>>,
    /// The certificate of the final (rank-`d`) candidate.
    pub certificate: Certificate,
    /// Local-refinement iterations in all (as [`StaircaseLevel::iterations`]): every level,
    /// plus the rank-`d` refinement after rounding.
    pub iterations: usize,
    /// The rank of the last staircase level (`d` when the rank-`d` candidate certified).
    pub rank: usize,
    /// The levels climbed, from rank `d`.
    pub staircase: Vec<StaircaseLevel>,
    /// `f(Y) = tr(Q̃ YᵀY)` at the certified level, if one certified: the value of the SDP
    /// relaxation `min tr(Q̃Z), Z ⪰ 0, Z_ii = I` up to the certificate's tolerance — it lies in
    /// `[f(Y) − η d n, f(Y)]` ([`SeSyncSolution::lower_bound`]). Equal to `cost` (up to the
    /// refinement's convergence) when the relaxation is exact.
    pub relaxation_value: Option<f64>,
}

impl SeSyncSolution {
    /// A rigorous lower bound on the optimum `F*` when a level certified: `f(Y) − η d n`.
    /// (`S + ηI ⪰ 0` gives `tr(Q̃Z) = tr(SZ) + tr(Λ) ≥ −η tr(Z) + f(Y)` for every feasible `Z`,
    /// and `tr Z = d n`.) `cost` minus this bounds the suboptimality of the result.
    pub fn lower_bound(&self) -> Option<f64> {
        let d = self.rotations.first()?.nrows();
        let slack = self.certificate.tolerance * (d * self.rotations.len()) as f64;
        self.relaxation_value.map(|v| v - slack)
    }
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

/// `F` at the optimal translations for `rotations`, `tr(Q̃ RᵀR)`; for lifted `r × d` blocks
/// `Y_i ∈ St(d, r)`, the rank-`r` objective `tr(Q̃ YᵀY)`.
///
/// # Errors
///
/// [`SeSyncError::InvalidProblem`] unless there are `n` blocks of one shape `r × d`, `r ≥ d`,
/// all finite; otherwise as [`solve`].
pub fn rotation_objective(
    problem: &SeSyncProblem,
    rotations: &[DMatrix<f64>],
) -> Result<f64, SeSyncError> {
    check_blocks(problem, rotations)?;
    let q = ReducedQ::new(problem)?;
    Ok(rotation_cost(&q, rotations))
}

/// `tr(Q̃ YᵀY)` for blocks `r × d` (rotations: `r = d`).
fn rotation_cost(q: &ReducedQ, rotations: &[DMatrix<f64>]) -> f64 {
    let r = rotations.first().map_or(q.d, |b| b.nrows());
    (0..r)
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

/// The Riemannian gradient of the rank-`r` objective `f(Y) = tr(Q̃ YᵀY)` on `St(d, r)ⁿ` (the
/// metric inherited from `ℝ^{r × dn}`) at blocks `Y_i` (`r × d`, orthonormal columns; rotations
/// for `r = d`): `grad f(Y)_i = 2 ((Y Q̃)_i − Y_i Λ_i)`, `Λ_i = sym((Q̃ YᵀY)_ii)`. It vanishes
/// exactly at the critical points (`S Yᵀ = 0`), which is what the certificate assumes.
///
/// # Errors
///
/// As [`rotation_objective`].
pub fn riemannian_gradient(
    problem: &SeSyncProblem,
    blocks: &[DMatrix<f64>],
) -> Result<Vec<DMatrix<f64>>, SeSyncError> {
    check_blocks(problem, blocks)?;
    let q = ReducedQ::new(problem)?;
    let g = rtr::Geometry::new(&q, None);
    let p = g.point(rtr::stack_transposed(blocks));
    Ok(rtr::unstack(&g.gradient(&p), q.d))
}

/// The Riemannian Hessian of `f(Y) = tr(Q̃ YᵀY)` on `St(d, r)ⁿ` at blocks `Y_i` applied to
/// `direction` (blocks `Ẏ_i`, first projected to the tangent space):
/// `Hess f(Y)[Ẏ] = Proj_Y(2 Ẏ Q̃ − 2 Ẏ Λ)`, `Proj_Y(Ẏ)_i = Ẏ_i − Y_i sym(Y_iᵀ Ẏ_i)`. At a
/// critical point `⟨Ẏ, Hess f[Ẏ]⟩ = 2 ⟨Ẏ, Ẏ S⟩`, the curvature the saddle escape uses.
///
/// # Errors
///
/// As [`rotation_objective`], and [`SeSyncError::InvalidProblem`] if `direction` does not
/// have the shape of `blocks`.
pub fn riemannian_hessian(
    problem: &SeSyncProblem,
    blocks: &[DMatrix<f64>],
    direction: &[DMatrix<f64>],
) -> Result<Vec<DMatrix<f64>>, SeSyncError> {
    check_blocks(problem, blocks)?;
    if direction.len() != blocks.len()
        || direction
            .iter()
            .any(|v| v.shape() != blocks[0].shape() || v.iter().any(|x| !x.is_finite()))
    {
        return Err(SeSyncError::InvalidProblem(
            "the direction must have the blocks' shape and be finite".into(),
        ));
    }
    let q = ReducedQ::new(problem)?;
    let g = rtr::Geometry::new(&q, None);
    let p = g.point(rtr::stack_transposed(blocks));
    let v = g.project(&p, rtr::stack_transposed(direction));
    Ok(rtr::unstack(&g.hessian(&p, &v), q.d))
}

/// Certifies candidate rotations of `problem` (see [`Certificate`]), or lifted `r × d` blocks
/// of a rank-`r` point (the SDP relaxation's certificate at `Z = YᵀY`).
///
/// # Errors
///
/// [`SeSyncError::InvalidProblem`] unless there are `n` blocks of one shape `r × d`, `r ≥ d`,
/// all finite; otherwise as [`solve`].
pub fn certify(
    problem: &SeSyncProblem,
    rotations: &[DMatrix<f64>],
    options: &SeSyncOptions,
) -> Result<Certificate, SeSyncError> {
    check_blocks(problem, rotations)?;
    let q = ReducedQ::new(problem)?;
    certificate::certify(&q, rotations, options.tolerance, &options.eigen)
}

/// `n` blocks of one shape `r × d` (`r ≥ d`, the problem's `d`), all finite.
fn check_blocks(problem: &SeSyncProblem, blocks: &[DMatrix<f64>]) -> Result<(), SeSyncError> {
    let d = problem.dimension();
    if blocks.len() != problem.num_poses() {
        return Err(SeSyncError::InvalidProblem(format!(
            "expected {} rotations, got {}",
            problem.num_poses(),
            blocks.len()
        )));
    }
    let (_, cols) = staircase::block_shape(blocks)?;
    if cols != d {
        return Err(SeSyncError::InvalidProblem(format!("expected blocks of {d} columns")));
    }
    Ok(())
}

/// Solves `problem` and certifies the result (module documentation).
///
/// # Errors
///
/// [`SeSyncError::Disconnected`] for a graph whose poses are not all related to pose 0,
/// [`SeSyncError::InvalidProblem`] for a single pose or unusable initial rotations,
/// [`SeSyncError::InvalidOptions`] for an escape step outside `(0, 1]` or trust-region
/// options without iterations or with a negative tolerance, [`SeSyncError::Refinement`] if
/// the local optimiser fails, and [`SeSyncError::LinearAlgebra`] / [`SeSyncError::Eigen`] for
/// failures of the numerical kernels.
pub fn solve(
    problem: &SeSyncProblem,
    options: &SeSyncOptions,
) -> Result<SeSyncSolution, SeSyncError> {
    let d = problem.dimension();
    let max_rank = d.saturating_add(options.max_rank_increase);
    let tr = &options.trust_region;
    if tr.max_iterations == 0
        || tr.max_inner_iterations == 0
        || tr.gradient_tolerance.is_nan()
        || tr.gradient_tolerance < 0.0
    {
        return Err(SeSyncError::InvalidOptions(format!("trust region: {tr:?}")));
    }
    if !(options.escape_min_step > 0.0 && options.escape_min_step <= 1.0) {
        return Err(SeSyncError::InvalidOptions(format!(
            "escape_min_step {} is not in (0, 1]",
            options.escape_min_step
        )));
    }
    let q = ReducedQ::new(problem)?;
    let preconditioner = Preconditioner::new(&q);
    let mut blocks = init::initial_rotations(problem, &options.initialization)?;
    let initial_cost = rotation_cost(&q, &blocks);
    let mut iterations = 0;
    let mut staircase = Vec::new();
    let last = loop {
        let (refined, its, c) = refine_and_certify(problem, &q, &blocks, options, &preconditioner)?;
        blocks = refined;
        iterations += its;
        let cost = rotation_cost(&q, &blocks);
        staircase.push(StaircaseLevel {
            rank: blocks[0].nrows(),
            iterations: its,
            cost,
            certified: c.certified,
            lambda_min: c.lambda_min,
            escape_step: None,
            escape_cost: None,
        });
        if c.certified || blocks[0].nrows() >= max_rank {
            break c;
        }
        let Some(e) = staircase::escape(&q, &blocks, &c, cost, options.escape_min_step)? else {
            break c;
        };
        if let Some(level) = staircase.last_mut() {
            level.escape_step = Some(e.step);
            level.escape_cost = Some(e.cost);
        }
        blocks = e.blocks;
    };
    let rank = blocks[0].nrows();
    let relaxation_value = if last.certified { staircase.last().map(|l| l.cost) } else { None };
    let (rotations, certificate) = if rank == d {
        (blocks, last)
    } else {
        let rounded = round_solution(&blocks)?;
        let (refined, its, c) =
            refine_and_certify(problem, &q, &rounded, options, &preconditioner)?;
        iterations += its;
        (refined, c)
    };
    let translations = q.translations(&rotations);
    let cost = problem.objective(&rotations, &translations);
    Ok(SeSyncSolution {
        cost,
        initial_cost,
        rotations,
        translations,
        certificate,
        iterations,
        rank,
        staircase,
        relaxation_value,
    })
}

/// Refines `blocks` at their rank and certifies the result. At rank `d`: the crate's LM over
/// SE(d), and if the certificate then fails by little (`−SADDLE_RATIO·η ≤ λ_min < −η`: a
/// candidate short of exact stationarity shows negative curvature of the order of its
/// gradient) a polish by the trust-region method, whose exact Hessian converges where LM
/// crawls; curvature far below `−η` is a saddle or a spurious minimum, left to the staircase.
/// Above rank `d`: the trust-region method. Returns the refined blocks, the iterations (LM
/// iterations plus trust-region steps) and the certificate.
fn refine_and_certify(
    problem: &SeSyncProblem,
    q: &ReducedQ,
    blocks: &[DMatrix<f64>],
    options: &SeSyncOptions,
    preconditioner: &Preconditioner<'_>,
) -> Result<(Vec<DMatrix<f64>>, usize, Certificate), SeSyncError> {
    let certify =
        |b: &[DMatrix<f64>]| certificate::certify(q, b, options.tolerance, &options.eigen);
    let mut iterations = 0;
    let mut current = blocks.to_vec();
    if blocks[0].nrows() == problem.dimension() {
        let (refined, its, converged) = refine(problem, q, &current, &options.optimizer)?;
        current = refined;
        iterations += its;
        let c = certify(&current)?;
        if converged && (c.certified || c.lambda_min < -SADDLE_RATIO * c.tolerance) {
            return Ok((current, iterations, c));
        }
    }
    let polished = rtr::minimize(q, preconditioner.get()?, &current, &options.trust_region)?;
    let c = certify(&polished.blocks)?;
    Ok((polished.blocks, iterations + polished.iterations, c))
}

/// The trust-region preconditioner `(Q̃ + σI)⁻¹`, factorised on first use.
struct Preconditioner<'a> {
    q: &'a ReducedQ,
    factor: std::cell::OnceCell<Option<certificate::ShiftInvert>>,
}

impl<'a> Preconditioner<'a> {
    fn new(q: &'a ReducedQ) -> Self {
        Self { q, factor: std::cell::OnceCell::new() }
    }
    fn get(&self) -> Result<Option<&certificate::ShiftInvert>, SeSyncError> {
        if self.factor.get().is_none() {
            let zero = vec![DMatrix::zeros(self.q.d, self.q.d); self.q.n];
            let sigma = PRECONDITIONER_SHIFT * self.q.norm_bound();
            let _ = self.factor.set(certificate::ShiftInvert::new(self.q, &zero, sigma)?);
        }
        Ok(self.factor.get().and_then(Option::as_ref))
    }
}

/// Local refinement of `F` from `rotations` (translations optimal for them) with pose 0
/// fixed, by the crate's LM over SE(d). Returns the rotations, the iterations and whether LM
/// converged (rather than stopping at its iteration limit).
fn refine(
    problem: &SeSyncProblem,
    q: &ReducedQ,
    rotations: &[DMatrix<f64>],
    options: &OptimizerOptions,
) -> Result<(Vec<DMatrix<f64>>, usize, bool), SeSyncError> {
    match problem.dimension() {
        2 => refine_as::<Se2>(problem, q, rotations, options),
        3 => refine_as::<Se3>(problem, q, rotations, options),
        d => Err(SeSyncError::InvalidProblem(format!("dimension {d} is not 2 or 3"))),
    }
}

/// [`refine`] with poses of type `G`.
fn refine_as<G: ChordalPose>(
    problem: &SeSyncProblem,
    q: &ReducedQ,
    blocks: &[DMatrix<f64>],
    options: &OptimizerOptions,
) -> Result<(Vec<DMatrix<f64>>, usize, bool), SeSyncError> {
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
    Ok((out, report.iterations, report.termination != Termination::MaxIterations))
}
