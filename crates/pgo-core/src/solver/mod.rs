//! Sparse nonlinear least squares over slam-core factors: Levenberg–Marquardt (Nielsen's damping
//! update, as g2o), Gauss–Newton and Powell's dogleg.
//!
//! Each iteration linearises every factor (in parallel; each factor writes only its own
//! buffers), assembles `H = Σ w JᵀΩJ` and `g = Σ w JᵀΩr` in parallel by block column, every
//! entry summed in factor order (so the result does not depend on the thread count), and solves
//! with a sparse Cholesky whose ordering and symbolic factorisation were computed once and whose
//! numeric factorisation and solves run over independent subtrees in parallel, again the same
//! bits on any number of threads (module `linear`). Robust kernels enter as g2o applies
//! them (theory.md §E.4): the weight `w = ρ'(s)`, `s = rᵀΩr`, multiplies `Ω`; the cost is
//! `½ Σ ρ(s)`.

mod incremental;
mod linear;
mod marginals;
pub use incremental::{IncrementalOptimizer, IncrementalOptions, UpdateReport};
mod structure;
pub use marginals::{Marginals, MarginalsTiming, factorization_seconds, marginal_covariances};

use std::collections::BTreeSet;

use nalgebra::{DMatrix, DMatrixViewMut, DVector, DVectorViewMut};
use rayon::prelude::*;
use slam_core::FactorError;
use slam_core::graph::{FactorGraph, KeyId, Values};
use slam_core::stages::{GraphOptimizer, OptimizationSummary, Termination};

use crate::error::PgoError;
use linear::SparseCholesky;
use structure::Structure;

/// The nonlinear solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Method {
    /// Levenberg–Marquardt with `H + λI` and Nielsen's update of λ (g2o's
    /// `OptimizationAlgorithmLevenberg`).
    #[default]
    LevenbergMarquardt,
    /// Gauss–Newton: every step is accepted.
    GaussNewton,
    /// Powell's dogleg with a trust region.
    Dogleg,
}

/// How Levenberg–Marquardt's damping λ (the system is `H + λI`) starts and changes.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum LambdaSchedule {
    /// Nielsen's rule (g2o, Madsen–Nielsen–Tingleff): λ₀ = `lm_tau` · max Hᵢᵢ; after an
    /// accepted step with gain ratio ρ, λ ← λ · max(1/3, 1 − (2ρ − 1)³) (at most 2/3 here);
    /// after a rejected one λ ← λ·ν, ν ← 2ν (ν = 2 after each acceptance).
    #[default]
    Nielsen,
    /// GTSAM's `LevenbergMarquardtParams` defaults (`lambdaInitial` 1e-5, `lambdaFactor` 10,
    /// `useFixedLambdaFactor`): λ₀ = `initial` (absolute), λ ← λ / `factor` after an accepted
    /// step and λ ← λ · `factor` after a rejected one. With GTSAM's stopping rule this is
    /// GTSAM's LM step for step, so a side-by-side timing compares implementations, not
    /// algorithms.
    Fixed {
        /// λ₀.
        initial: f64,
        /// The factor λ is divided by after an accepted step and multiplied by after a
        /// rejected one (> 1).
        factor: f64,
    },
}

impl LambdaSchedule {
    /// GTSAM 4.3's default schedule: `Fixed { initial: 1e-5, factor: 10 }`.
    pub const GTSAM: LambdaSchedule = LambdaSchedule::Fixed { initial: 1e-5, factor: 10.0 };
}

/// Options of [`Optimizer`]. The defaults converge more tightly than GTSAM's (relative
/// decrease 1e-7 against 1e-5) within 100 iterations.
#[derive(Clone, Debug, PartialEq)]
pub struct OptimizerOptions {
    /// The nonlinear solver.
    pub method: Method,
    /// Iteration limit (an iteration is one linearisation; LM's rejected trials do not count).
    pub max_iterations: usize,
    /// Stop when an accepted step decreases the cost by less than this fraction of it, or (LM)
    /// when the decrease predicted for the next step is (GTSAM's default is 1e-5, Ceres' 1e-6).
    pub relative_decrease_tolerance: f64,
    /// Stop when an accepted step decreases the cost by less than this.
    pub absolute_decrease_tolerance: f64,
    /// Stop when `‖g‖∞` at a linearisation point is below this.
    pub gradient_tolerance: f64,
    /// LM: initial `λ = τ · max Hᵢᵢ`. g2o uses τ = 1e-5; the default here is 1e-12, which makes
    /// the first step a Gauss–Newton step: pose graphs started from odometry are usually
    /// within its basin, and Nielsen's rule raises λ by 2, 4, 8, … after each rejected trial
    /// when they are not. On the g2o benchmarks this takes 4–9 iterations where τ = 1e-5 takes
    /// 9–65 to the same cost (crate README).
    pub lm_tau: f64,
    /// LM: how λ starts and changes ([`LambdaSchedule`]); `lm_tau` is the start of the
    /// default, Nielsen's.
    pub lm_schedule: LambdaSchedule,
    /// LM: rejected trials per iteration before giving up (g2o: 10).
    pub lm_max_rejections: usize,
    /// LM: after a step that decreased the cost by more than 1.5 times the decrease the
    /// quadratic model predicted, search further along the same ray `x ⊕ αδ` (α > 1, a few
    /// cost evaluations and no factorisation, accepted only while the cost falls). Where the
    /// Gauss–Newton model overestimates the curvature along `δ` (torus3D: gain ratio → 2),
    /// plain LM converges linearly, one factorisation per 3.5 %; with the extension it takes a
    /// fraction of the iterations. `false` gives g2o's LM step for step.
    pub lm_step_extension: bool,
    /// Dogleg: initial trust-region radius (GTSAM's default 1).
    pub dogleg_initial_radius: f64,
    /// Linearise factors, factorise and solve in parallel on the current rayon pool (results
    /// are the same bits either way; `false` runs everything on the calling thread).
    pub parallel: bool,
}

impl Default for OptimizerOptions {
    fn default() -> Self {
        Self {
            method: Method::LevenbergMarquardt,
            max_iterations: 100,
            relative_decrease_tolerance: 1e-7,
            absolute_decrease_tolerance: 1e-12,
            gradient_tolerance: 1e-10,
            lm_tau: 1e-12,
            lm_schedule: LambdaSchedule::Nielsen,
            lm_max_rejections: 10,
            lm_step_extension: true,
            dogleg_initial_radius: 1.0,
            parallel: true,
        }
    }
}

impl OptimizerOptions {
    /// GTSAM 4.3's `LevenbergMarquardtParams` defaults: relative and absolute decrease 1e-5,
    /// 100 iterations, λ₀ = 1e-5 divided or multiplied by 10 ([`LambdaSchedule::GTSAM`]), no
    /// step extension. From the same initial guess this follows GTSAM's LM iterate for iterate
    /// (sphere2500: 5 iterations to 675.70096488, GTSAM's value to 10 digits), so timing the two
    /// side by side compares implementations, not algorithms.
    pub fn gtsam() -> Self {
        Self {
            relative_decrease_tolerance: 1e-5,
            absolute_decrease_tolerance: 1e-5,
            max_iterations: 100,
            lm_schedule: LambdaSchedule::GTSAM,
            lm_step_extension: false,
            ..Self::default()
        }
    }
}

/// One iteration of the optimiser.
#[derive(Clone, Debug, PartialEq)]
pub struct IterationInfo {
    /// Cost after the iteration.
    pub cost: f64,
    /// `‖g‖∞` at the linearisation point.
    pub gradient_norm: f64,
    /// `‖αδ‖₂` of the accepted step (0 if none).
    pub step_norm: f64,
    /// `α`: the accepted step as a multiple of the solved one (1 unless LM extended the step
    /// along its ray, see [`OptimizerOptions::lm_step_extension`]; 0 if no step).
    pub step_length: f64,
    /// LM: λ used for the accepted step; dogleg: the trust-region radius; GN: 0.
    pub damping: f64,
    /// Trials rejected in this iteration (LM, dogleg).
    pub rejected: usize,
}

impl IterationInfo {
    /// An iteration that ended without a step (converged, or no trial decreased the cost).
    fn no_step(cost: f64, gradient_norm: f64, damping: f64, rejected: usize) -> Self {
        Self { cost, gradient_norm, step_norm: 0.0, step_length: 0.0, damping, rejected }
    }
}

/// What an optimisation did.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// Cost `½ Σ ρ(rᵀΩr)` at the start.
    pub initial_cost: f64,
    /// Cost at the end.
    pub final_cost: f64,
    /// Iterations (linearisations) run.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// Per-iteration log.
    pub log: Vec<IterationInfo>,
    /// Free variables and their total dimension.
    pub free_variables: usize,
    /// Total tangent dimension of the free variables.
    pub dimension: usize,
    /// Stored entries of the lower triangle of `H`.
    pub hessian_nnz: usize,
    /// Stored entries of the Cholesky factor (fill-in after AMD ordering).
    pub factor_nnz: usize,
    /// Seconds spent on the structure analysis (block pattern, AMD ordering, symbolic
    /// factorisation), which a re-run on the same graph structure could reuse; included in
    /// the total time of [`Optimizer::run`].
    pub analysis_s: f64,
}

impl Report {
    /// Whether the termination reason is a convergence test.
    pub fn converged(&self) -> bool {
        !matches!(self.termination, Termination::MaxIterations | Termination::NoDecrease)
    }
    /// `χ² = 2 · final_cost` (g2o's convention).
    pub fn final_chi2(&self) -> f64 {
        2.0 * self.final_cost
    }
}

/// A sparse nonlinear least-squares optimiser for a [`FactorGraph`].
#[derive(Clone, Debug, Default)]
pub struct Optimizer {
    /// Options.
    pub options: OptimizerOptions,
    /// Variables held constant (the gauge, e.g. g2o's `FIX`).
    pub fixed: BTreeSet<KeyId>,
}

/// Where one factor's linearisation (whitened and robust-weighted) lives in
/// [`Engine::data`]: the residual (`m` entries), then the Jacobian blocks of all key slots
/// side by side (`m × Σ dims`, column-major). All factors' ranges follow one another in factor
/// order, allocated once.
struct FactorLayout {
    /// Start of the factor's range.
    offset: usize,
    /// Residual dimension.
    m: usize,
    /// Length of the factor's range.
    len: usize,
    /// The factor's key slots in [`Structure::slot_dims`].
    slots: std::ops::Range<usize>,
}

/// One product `J_aᵀ J_b` of a factor's whitened blocks, resolved to positions in
/// [`Engine::data`] (from a [`structure::BlockTarget`]), so that the assembly reads one flat
/// list per block column.
#[derive(Clone, Copy, Debug)]
struct ProductPlan {
    /// Position of `J_a` (the block's rows), `m × da`.
    a: usize,
    /// Position of `J_b` (the block's columns), `m × db`.
    b: usize,
    /// Residual dimension.
    m: usize,
    /// Columns of `J_a`.
    da: usize,
    /// Columns of `J_b`.
    db: usize,
    /// A diagonal block: only its lower triangle is stored.
    diagonal: bool,
    /// Offset into [`Structure::col_starts`] ([`structure::BlockTarget::start`]).
    start: usize,
}

/// One gradient term `J_bᵀ r` resolved to positions in [`Engine::data`].
#[derive(Clone, Copy, Debug)]
struct GradientPlan {
    /// Position of the residual (`m` entries).
    r: usize,
    /// Position of `J_b`, `m × d`.
    b: usize,
    /// Residual dimension.
    m: usize,
    /// Columns of `J_b`.
    d: usize,
}

impl Optimizer {
    /// An optimiser with `options` and no fixed variables.
    pub fn new(options: OptimizerOptions) -> Self {
        Self { options, fixed: BTreeSet::new() }
    }
    /// Holds `keys` constant.
    pub fn with_fixed(mut self, keys: impl IntoIterator<Item = KeyId>) -> Self {
        self.fixed.extend(keys);
        self
    }

    /// Minimises the cost of `graph` over the free variables of `values`, in place.
    pub fn run(&self, graph: &FactorGraph, values: &mut Values) -> Result<Report, PgoError> {
        self.run_inner(graph, values, None).map(|(report, _)| report)
    }

    /// As [`Self::run`], then the marginal covariances of `keys` (`None`: every free variable)
    /// at the solution, as [`marginal_covariances`] computes them but reusing the optimiser's
    /// structure analysis, symbolic factorisation and buffers, and its last linearisation when
    /// it was taken at the solution (LM's and dogleg's gradient and predicted-decrease stops,
    /// a final rejected step); otherwise `H` is linearised once more. The extra work is then
    /// one numeric factorisation of `H`, the selected inversion and the extraction
    /// ([`Marginals::timing`]; its `symbolic_s` is only the reading of the factor's layout).
    ///
    /// Errors: those of [`Self::run`]; a requested key that is not in `values`, checked before
    /// optimising; and those of [`marginal_covariances`].
    pub fn run_with_marginals(
        &self,
        graph: &FactorGraph,
        values: &mut Values,
        keys: Option<&[KeyId]>,
    ) -> Result<(Report, Marginals), PgoError> {
        marginals::check_requested(values, keys)?;
        let (report, marginals) = self.run_inner(graph, values, Some(keys))?;
        let marginals = marginals.ok_or_else(|| {
            PgoError::LinearSolver("the marginal covariances were not computed".into())
        })?;
        Ok((report, marginals))
    }

    fn run_inner(
        &self,
        graph: &FactorGraph,
        values: &mut Values,
        marginals: Option<Option<&[KeyId]>>,
    ) -> Result<(Report, Option<Marginals>), PgoError> {
        let start = std::time::Instant::now();
        let structure = Structure::new(graph, values, &self.fixed)?;
        if structure.n == 0 {
            return Err(PgoError::NothingToOptimize);
        }
        let threads = if self.options.parallel { rayon::current_num_threads() } else { 1 };
        let mut solver = SparseCholesky::with_threads(&structure, threads)?;
        let analysis_s = start.elapsed().as_secs_f64();
        let mut engine = Engine::new(graph, &structure, &self.options);
        let initial_cost = engine.cost(values)?;
        if !initial_cost.is_finite() {
            return Err(PgoError::NonFiniteInitialCost(initial_cost));
        }
        let outcome = match self.options.method {
            Method::LevenbergMarquardt => {
                engine.levenberg_marquardt(values, &mut solver, initial_cost)?
            }
            Method::GaussNewton => engine.gauss_newton(values, &mut solver, initial_cost)?,
            Method::Dogleg => engine.dogleg(values, &mut solver, initial_cost)?,
        };
        let report = Report {
            initial_cost,
            final_cost: outcome.cost,
            iterations: outcome.log.len(),
            termination: outcome.termination,
            log: outcome.log,
            free_variables: structure.keys.len(),
            dimension: structure.n,
            hessian_nnz: structure.nnz(),
            factor_nnz: solver.factor_nnz(),
            analysis_s,
        };
        let Some(keys) = marginals else {
            return Ok((report, None));
        };
        let mut timing = MarginalsTiming::default();
        if !engine.fresh {
            let clock = std::time::Instant::now();
            engine.linearize(values)?;
            timing.linearization_s = clock.elapsed().as_secs_f64();
        }
        let hessian = std::mem::take(&mut engine.hessian);
        drop(engine);
        let marginals = marginals::from_hessian(
            structure,
            &hessian,
            solver,
            values,
            &self.fixed,
            keys,
            timing,
        )?;
        Ok((report, Some(marginals)))
    }
}

/// The Gauss–Newton Hessian `H = Σ w JᵀΩJ` of `graph` at `values` with the variables in
/// `fixed` held constant: the structure (variable layout in elimination order, lower-triangle
/// CSC pattern) and `H`'s values on that pattern. For the marginal covariances (module
/// `marginals`), which are blocks of `H⁻¹`.
pub(crate) fn hessian_at(
    graph: &FactorGraph,
    values: &Values,
    fixed: &BTreeSet<KeyId>,
    options: &OptimizerOptions,
) -> Result<(Structure, Vec<f64>), PgoError> {
    let structure = Structure::new(graph, values, fixed)?;
    if structure.n == 0 {
        return Err(PgoError::NothingToOptimize);
    }
    let hessian = {
        let mut engine = Engine::new(graph, &structure, options);
        engine.linearize(values)?;
        std::mem::take(&mut engine.hessian)
    };
    Ok((structure, hessian))
}

impl GraphOptimizer for Optimizer {
    type Error = PgoError;
    fn optimize(
        &mut self,
        graph: &FactorGraph,
        values: &mut Values,
    ) -> Result<OptimizationSummary, PgoError> {
        let r = self.run(graph, values)?;
        Ok(OptimizationSummary {
            initial_cost: r.initial_cost,
            final_cost: r.final_cost,
            iterations: r.iterations,
            termination: r.termination,
        })
    }
}

struct Outcome {
    cost: f64,
    termination: Termination,
    log: Vec<IterationInfo>,
}

/// The state shared by the three methods: the graph, its structure and the buffers.
struct Engine<'a> {
    graph: &'a FactorGraph,
    structure: &'a Structure,
    options: &'a OptimizerOptions,
    /// Every factor's whitened residual and Jacobian blocks ([`FactorLayout`]).
    data: Vec<f64>,
    /// Per factor: its range of `data`.
    layouts: Vec<FactorLayout>,
    /// Per factor: `½ ρ(s)` at the last linearisation point.
    linearized_costs: Vec<f64>,
    /// [`Structure::targets`] resolved to positions in `data` (same order).
    products: Vec<ProductPlan>,
    /// [`Structure::gradients`] resolved to positions in `data` (same order).
    gradients: Vec<GradientPlan>,
    /// Lower triangle of `H` (undamped).
    hessian: Vec<f64>,
    /// `g = Σ w JᵀΩr`.
    gradient: Vec<f64>,
    /// Per-factor cost terms of the last cost evaluation.
    costs: Vec<f64>,
    /// Whether `hessian` and `gradient` are the linearisation at the current values (cleared
    /// when a step is accepted).
    fresh: bool,
}

impl<'a> Engine<'a> {
    fn new(
        graph: &'a FactorGraph,
        structure: &'a Structure,
        options: &'a OptimizerOptions,
    ) -> Self {
        // The dimensions come from the structure analysis, which looked every key up once.
        let mut layouts = Vec::with_capacity(graph.len());
        let mut block_starts = Vec::with_capacity(structure.slot_dims.len());
        let mut offset = 0;
        for (fi, f) in graph.factors().iter().enumerate() {
            let m = f.residual_dim();
            let slots = structure.slot_ptr[fi]..structure.slot_ptr[fi + 1];
            let start = offset;
            offset += m;
            for &d in &structure.slot_dims[slots.clone()] {
                block_starts.push(offset);
                offset += m * d;
            }
            layouts.push(FactorLayout { offset: start, m, len: offset - start, slots });
        }
        let slot_dims = &structure.slot_dims;
        let products = structure
            .targets
            .iter()
            .map(|t| {
                let l = &layouts[t.factor];
                let (p, q) = (l.slots.start + t.row_slot, l.slots.start + t.col_slot);
                ProductPlan {
                    a: block_starts[p],
                    b: block_starts[q],
                    m: l.m,
                    da: slot_dims[p],
                    db: slot_dims[q],
                    diagonal: t.diagonal,
                    start: t.start,
                }
            })
            .collect();
        let gradients = structure
            .gradients
            .iter()
            .map(|&(fi, slot)| {
                let l = &layouts[fi];
                let k = l.slots.start + slot;
                GradientPlan { r: l.offset, b: block_starts[k], m: l.m, d: slot_dims[k] }
            })
            .collect();
        Self {
            graph,
            structure,
            options,
            data: vec![0.0; offset],
            layouts,
            linearized_costs: vec![0.0; graph.len()],
            products,
            gradients,
            hessian: vec![0.0; structure.nnz()],
            gradient: vec![0.0; structure.n],
            costs: vec![0.0; graph.len()],
            fresh: false,
        }
    }

    /// `½ Σ ρ(rᵀΩr)` at `values`; per-factor terms are computed in parallel and summed in
    /// factor order.
    fn cost(&mut self, values: &Values) -> Result<f64, PgoError> {
        let factors = self.graph.factors();
        let terms = &mut self.costs;
        let store = |r: &mut DVector<f64>, f: &dyn slam_core::Factor, c: &mut f64| {
            factor_cost(f, values, r).map(|v| *c = v)
        };
        // The first failing factor in factor order, whatever the thread count.
        let failure = if self.options.parallel {
            factors
                .par_iter()
                .zip(terms.par_iter_mut())
                .map_init(|| DVector::zeros(MAX_RESIDUAL), |r, (f, c)| store(r, f.as_ref(), c))
                .find_first(Result::is_err)
        } else {
            let mut r = DVector::zeros(MAX_RESIDUAL);
            factors
                .iter()
                .zip(terms.iter_mut())
                .map(|(f, c)| store(&mut r, f.as_ref(), c))
                .find(Result::is_err)
        };
        if let Some(Err(e)) = failure {
            return Err(e.into());
        }
        Ok(terms.iter().sum())
    }

    /// Linearises every factor at `values` and assembles `H` and `g`; returns the cost there.
    fn linearize(&mut self, values: &Values) -> Result<f64, PgoError> {
        let factors = self.graph.factors();
        let s = self.structure;
        // Phase 1, per factor: whitened residual and Jacobians, each into its own range.
        let mut parts: Vec<&mut [f64]> = Vec::with_capacity(factors.len());
        let mut rest = &mut self.data[..];
        for l in &self.layouts {
            let (part, r) = rest.split_at_mut(l.len);
            parts.push(part);
            rest = r;
        }
        let layouts = &self.layouts;
        let one =
            |f: &dyn slam_core::Factor, l: &FactorLayout, part: &mut [f64], cost: &mut f64| {
                linearize_one(f, values, l.m, &s.slot_dims[l.slots.clone()], part, cost)
            };
        let failure = if self.options.parallel {
            factors
                .par_iter()
                .zip(layouts.par_iter())
                .zip(parts.par_iter_mut().zip(self.linearized_costs.par_iter_mut()))
                .map(|((f, l), (part, cost))| one(f.as_ref(), l, part, cost))
                .find_first(Result::is_err)
        } else {
            factors
                .iter()
                .zip(layouts.iter())
                .zip(parts.iter_mut().zip(self.linearized_costs.iter_mut()))
                .map(|((f, l), (part, cost))| one(f.as_ref(), l, part, cost))
                .find(Result::is_err)
        };
        if let Some(Err(e)) = failure {
            return Err(e.into());
        }
        // Phase 2, per block column of H: the products J_aᵀ J_b and gradients J_bᵀ r that land
        // there, added in factor order.
        let mut h_rest = &mut self.hessian[..];
        let mut g_rest = &mut self.gradient[..];
        let mut work: Vec<(&mut [f64], &mut [f64], &structure::Column)> =
            Vec::with_capacity(s.columns.len());
        for col in &s.columns {
            let (h, hr) = h_rest.split_at_mut(col.values.len());
            let (g, gr) = g_rest.split_at_mut(s.dims[col.var]);
            work.push((h, g, col));
            h_rest = hr;
            g_rest = gr;
        }
        let (data, products, gradients) = (&self.data, &self.products, &self.gradients);
        let assemble = |(h, g, col): &mut (&mut [f64], &mut [f64], &structure::Column)| {
            let origin = col.values.start;
            let (p, q) = (&products[col.targets.clone()], &gradients[col.gradient.clone()]);
            assemble_column(data, &s.col_starts, origin, p, q, h, g)
        };
        if self.options.parallel {
            work.par_iter_mut().for_each(assemble);
        } else {
            work.iter_mut().for_each(assemble);
        }
        self.fresh = true;
        Ok(self.linearized_costs.iter().sum())
    }

    fn gradient_norm(&self) -> f64 {
        self.gradient.iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    /// Solves `(H + λI) δ = −g`; `None` if the damped matrix is not positive definite.
    fn solve(
        &mut self,
        solver: &mut SparseCholesky,
        lambda: f64,
    ) -> Result<Option<Vec<f64>>, PgoError> {
        if !solver.factorize_damped(&self.hessian, lambda) {
            return Ok(None);
        }
        let mut delta: Vec<f64> = self.gradient.iter().map(|g| -g).collect();
        solver.solve_in_place(&mut delta)?;
        if delta.iter().any(|v| !v.is_finite()) {
            return Ok(None);
        }
        Ok(Some(delta))
    }

    /// `out = values ⊕ αδ` for the free variables (the fixed ones copied); `out` is reused,
    /// so a trial step allocates nothing.
    fn retract_into(
        &self,
        values: &Values,
        delta: &[f64],
        alpha: f64,
        out: &mut Values,
    ) -> Result<(), PgoError> {
        out.assign(values);
        let s = self.structure;
        let mut scaled = [0.0; MAX_STACK_DIM];
        for (v, key) in s.keys.iter().enumerate() {
            let d = &delta[s.offsets[v]..s.offsets[v] + s.dims[v]];
            if alpha == 1.0 {
                out.retract(*key, d)?;
            } else if d.len() <= MAX_STACK_DIM {
                let sd = &mut scaled[..d.len()];
                sd.iter_mut().zip(d).for_each(|(o, x)| *o = alpha * x);
                out.retract(*key, sd)?;
            } else {
                let sd: Vec<f64> = d.iter().map(|x| alpha * x).collect();
                out.retract(*key, &sd)?;
            }
        }
        Ok(())
    }

    /// Extends an accepted LM step `δ` (cost `f(1)`) along its ray `α ↦ cost(x ⊕ αδ)` while
    /// the cost keeps falling: each trial length minimises the parabola through `f(0)`, the
    /// exact slope `f'(0) = gᵀδ` and the best `f(α)` so far (or grows α by
    /// [`MAX_EXTENSION_GROWTH`] where that parabola is concave). Taken only when the step
    /// decreased the cost much more than the quadratic model predicted (gain ratio
    /// [`EXTENSION_GAIN_RATIO`]): the Gauss–Newton model then overestimates the curvature
    /// along `δ`, as on torus3D, where the gain ratio approaches 2 and plain steps converge
    /// linearly (3.5 % per iteration). Returns the accepted `α` and its cost; `best` then holds
    /// `x ⊕ αδ`.
    fn extend_step(
        &mut self,
        values: &Values,
        delta: &[f64],
        f0: f64,
        f1: f64,
        best: &mut Values,
        candidate: &mut Values,
    ) -> Result<(f64, f64), PgoError> {
        let slope = dot(&self.gradient, delta);
        let (mut alpha, mut f_alpha) = (1.0, f1);
        if slope.is_nan() || slope >= 0.0 {
            return Ok((alpha, f_alpha));
        }
        for _ in 0..MAX_EXTENSIONS {
            let curvature = 2.0 * (f_alpha - f0 - slope * alpha) / (alpha * alpha);
            let next = if curvature > 0.0 {
                (-slope / curvature).min(alpha * MAX_EXTENSION_GROWTH)
            } else {
                alpha * MAX_EXTENSION_GROWTH
            };
            if next.is_nan() || next < MIN_EXTENSION_GROWTH * alpha {
                break;
            }
            self.retract_into(values, delta, next, candidate)?;
            let f = self.cost(candidate)?;
            if f.is_nan() || f >= f_alpha {
                break;
            }
            std::mem::swap(best, candidate);
            alpha = next;
            f_alpha = f;
        }
        Ok((alpha, f_alpha))
    }

    /// `δᵀ H δ` with the stored lower triangle.
    fn quadratic(&self, delta: &[f64]) -> f64 {
        let s = self.structure;
        let mut total = 0.0;
        for c in 0..s.n {
            for k in s.col_ptr[c]..s.col_ptr[c + 1] {
                let r = s.row_idx[k];
                let h = self.hessian[k] * delta[r] * delta[c];
                total += if r == c { h } else { 2.0 * h };
            }
        }
        total
    }

    fn converged(&self, old: f64, new: f64) -> Option<Termination> {
        let decrease = old - new;
        if new == 0.0 || decrease < self.options.absolute_decrease_tolerance {
            Some(Termination::AbsoluteDecrease)
        } else if decrease < self.options.relative_decrease_tolerance * old {
            Some(Termination::RelativeDecrease)
        } else {
            None
        }
    }

    fn levenberg_marquardt(
        &mut self,
        values: &mut Values,
        solver: &mut SparseCholesky,
        initial_cost: f64,
    ) -> Result<Outcome, PgoError> {
        let mut cost = initial_cost;
        let mut log = Vec::new();
        let mut lambda = f64::NAN;
        let mut nu = 2.0;
        // λ of the factorisation still held by `solver`, when it produced the last accepted step.
        let mut held: Option<f64> = None;
        let mut last_relative_decrease = f64::INFINITY;
        let mut trial = values.clone();
        let mut candidate: Option<Values> = None;
        for _ in 0..self.options.max_iterations {
            cost = self.linearize(values)?;
            let gnorm = self.gradient_norm();
            let stop = |termination, lambda, mut log: Vec<IterationInfo>| {
                log.push(IterationInfo::no_step(cost, gnorm, lambda, 0));
                Outcome { cost, termination, log }
            };
            if gnorm < self.options.gradient_tolerance {
                return Ok(stop(Termination::Gradient, lambda, log));
            }
            let max_diag =
                self.structure.diagonal.iter().fold(0.0f64, |m, &d| m.max(self.hessian[d]));
            if lambda.is_nan() {
                lambda = match self.options.lm_schedule {
                    LambdaSchedule::Nielsen => self.options.lm_tau * max_diag.max(1e-300),
                    LambdaSchedule::Fixed { initial, .. } => initial,
                };
            }
            // Convergence without another factorisation: the decrease a Gauss–Newton step would
            // bring, ½ gᵀ (H + λI)⁻¹ g, estimated with the previous (nearly equal) factorisation.
            // Only trusted when that factorisation was barely damped, and only tried once the
            // last step's decrease was small (otherwise the next one cannot be negligible and the
            // solve would be wasted).
            if let Some(held_lambda) = held
                && held_lambda <= 1e-6 * max_diag
                && last_relative_decrease < NEAR_CONVERGENCE
            {
                let mut delta: Vec<f64> = self.gradient.iter().map(|g| -g).collect();
                solver.solve_in_place(&mut delta)?;
                let predicted =
                    -0.5 * delta.iter().zip(&self.gradient).map(|(d, g)| d * g).sum::<f64>();
                if predicted.is_finite() && predicted >= 0.0 {
                    let termination = if predicted < self.options.absolute_decrease_tolerance {
                        Some(Termination::AbsoluteDecrease)
                    } else if predicted < self.options.relative_decrease_tolerance * cost {
                        Some(Termination::RelativeDecrease)
                    } else {
                        None
                    };
                    if let Some(t) = termination {
                        return Ok(stop(t, lambda, log));
                    }
                }
            }
            held = None;
            let mut rejected = 0;
            let accepted = loop {
                if let Some(delta) = self.solve(solver, lambda)? {
                    self.retract_into(values, &delta, 1.0, &mut trial)?;
                    let new_cost = self.cost(&trial)?;
                    // g2o's gain ratio in χ² = 2·cost units: predicted decrease δᵀ(λδ − g).
                    let predicted: f64 =
                        delta.iter().zip(&self.gradient).map(|(d, g)| d * (lambda * d - g)).sum();
                    let rho = 2.0 * (cost - new_cost) / (predicted + 1e-3);
                    if new_cost.is_finite() && new_cost < cost && rho > 0.0 {
                        let (length, new_cost) = if self.options.lm_step_extension
                            && rho > EXTENSION_GAIN_RATIO
                        {
                            let candidate = candidate.get_or_insert_with(|| values.clone());
                            self.extend_step(values, &delta, cost, new_cost, &mut trial, candidate)?
                        } else {
                            (1.0, new_cost)
                        };
                        let step_norm = length * norm(&delta);
                        let used = lambda;
                        held = Some(lambda);
                        match self.options.lm_schedule {
                            LambdaSchedule::Nielsen => {
                                let alpha =
                                    (1.0 - (2.0 * rho - 1.0).powi(3)).clamp(1.0 / 3.0, 2.0 / 3.0);
                                lambda *= alpha;
                            }
                            LambdaSchedule::Fixed { factor, .. } => lambda /= factor,
                        }
                        nu = 2.0;
                        break Some((new_cost, step_norm, length, used));
                    }
                }
                rejected += 1;
                match self.options.lm_schedule {
                    LambdaSchedule::Nielsen => {
                        lambda *= nu;
                        nu *= 2.0;
                    }
                    LambdaSchedule::Fixed { factor, .. } => lambda *= factor,
                }
                if rejected >= self.options.lm_max_rejections || !lambda.is_finite() {
                    break None;
                }
            };
            match accepted {
                None => {
                    log.push(IterationInfo::no_step(cost, gnorm, lambda, rejected));
                    return Ok(Outcome { cost, termination: Termination::NoDecrease, log });
                }
                Some((new_cost, step_norm, step_length, used)) => {
                    std::mem::swap(values, &mut trial);
                    self.fresh = false;
                    log.push(IterationInfo {
                        cost: new_cost,
                        gradient_norm: gnorm,
                        step_norm,
                        step_length,
                        damping: used,
                        rejected,
                    });
                    let old = cost;
                    cost = new_cost;
                    last_relative_decrease = (old - new_cost) / old;
                    if let Some(t) = self.converged(old, new_cost) {
                        return Ok(Outcome { cost, termination: t, log });
                    }
                }
            }
        }
        Ok(Outcome { cost, termination: Termination::MaxIterations, log })
    }

    fn gauss_newton(
        &mut self,
        values: &mut Values,
        solver: &mut SparseCholesky,
        initial_cost: f64,
    ) -> Result<Outcome, PgoError> {
        let mut cost = initial_cost;
        let mut log = Vec::new();
        let mut trial = values.clone();
        for iteration in 0..self.options.max_iterations {
            cost = self.linearize(values)?;
            let gnorm = self.gradient_norm();
            if gnorm < self.options.gradient_tolerance {
                log.push(IterationInfo::no_step(cost, gnorm, 0.0, 0));
                return Ok(Outcome { cost, termination: Termination::Gradient, log });
            }
            let delta =
                self.solve(solver, 0.0)?.ok_or(PgoError::NotPositiveDefinite { iteration })?;
            self.retract_into(values, &delta, 1.0, &mut trial)?;
            let new_cost = self.cost(&trial)?;
            let step_norm = norm(&delta);
            std::mem::swap(values, &mut trial);
            self.fresh = false;
            log.push(IterationInfo {
                cost: new_cost,
                gradient_norm: gnorm,
                step_norm,
                step_length: 1.0,
                damping: 0.0,
                rejected: 0,
            });
            let old = cost;
            cost = new_cost;
            if new_cost <= old
                && let Some(t) = self.converged(old, new_cost)
            {
                return Ok(Outcome { cost, termination: t, log });
            }
        }
        Ok(Outcome { cost, termination: Termination::MaxIterations, log })
    }

    fn dogleg(
        &mut self,
        values: &mut Values,
        solver: &mut SparseCholesky,
        initial_cost: f64,
    ) -> Result<Outcome, PgoError> {
        let mut cost = initial_cost;
        let mut log = Vec::new();
        let mut radius = self.options.dogleg_initial_radius;
        let mut trial = values.clone();
        for iteration in 0..self.options.max_iterations {
            cost = self.linearize(values)?;
            let gnorm = self.gradient_norm();
            if gnorm < self.options.gradient_tolerance {
                log.push(IterationInfo::no_step(cost, gnorm, radius, 0));
                return Ok(Outcome { cost, termination: Termination::Gradient, log });
            }
            let gn = self.solve(solver, 0.0)?.ok_or(PgoError::NotPositiveDefinite { iteration })?;
            let g = self.gradient.clone();
            let g2: f64 = g.iter().map(|v| v * v).sum();
            let ghg = self.quadratic(&g);
            let sd: Vec<f64> = g.iter().map(|v| -v * g2 / ghg.max(1e-300)).collect();
            let (gn_norm, sd_norm) = (norm(&gn), norm(&sd));
            let mut rejected = 0;
            let accepted = loop {
                let delta: Vec<f64> = if gn_norm <= radius {
                    gn.clone()
                } else if sd_norm >= radius {
                    sd.iter().map(|v| v * radius / sd_norm).collect()
                } else {
                    // δ = sd + β (gn − sd) with ‖δ‖ = radius.
                    let d: Vec<f64> = gn.iter().zip(&sd).map(|(a, b)| a - b).collect();
                    let a: f64 = d.iter().map(|x| x * x).sum();
                    let b: f64 = 2.0 * d.iter().zip(&sd).map(|(x, y)| x * y).sum::<f64>();
                    let c = sd_norm * sd_norm - radius * radius;
                    let beta = (-b + (b * b - 4.0 * a * c).max(0.0).sqrt()) / (2.0 * a);
                    sd.iter().zip(&d).map(|(s, x)| s + beta * x).collect()
                };
                let predicted = -delta.iter().zip(&g).map(|(d, g)| d * g).sum::<f64>()
                    - 0.5 * self.quadratic(&delta);
                self.retract_into(values, &delta, 1.0, &mut trial)?;
                let new_cost = self.cost(&trial)?;
                let rho = (cost - new_cost) / predicted.max(1e-300);
                let step_norm = norm(&delta);
                if rho > 0.75 {
                    radius = radius.max(3.0 * step_norm);
                } else if rho < 0.25 {
                    radius = 0.5 * step_norm.min(radius);
                }
                if new_cost.is_finite() && new_cost < cost {
                    break Some((new_cost, step_norm));
                }
                rejected += 1;
                if rejected >= self.options.lm_max_rejections || radius < 1e-12 {
                    break None;
                }
            };
            match accepted {
                None => {
                    log.push(IterationInfo::no_step(cost, gnorm, radius, rejected));
                    return Ok(Outcome { cost, termination: Termination::NoDecrease, log });
                }
                Some((new_cost, step_norm)) => {
                    std::mem::swap(values, &mut trial);
                    self.fresh = false;
                    log.push(IterationInfo {
                        cost: new_cost,
                        gradient_norm: gnorm,
                        step_norm,
                        step_length: 1.0,
                        damping: radius,
                        rejected,
                    });
                    let old = cost;
                    cost = new_cost;
                    if let Some(t) = self.converged(old, new_cost) {
                        return Ok(Outcome { cost, termination: t, log });
                    }
                }
            }
        }
        Ok(Outcome { cost, termination: Termination::MaxIterations, log })
    }
}

/// LM tries the predicted-decrease stopping test only after a step that decreased the cost by
/// less than this fraction.
const NEAR_CONVERGENCE: f64 = 1e-4;

/// LM extends an accepted step along its ray when its gain ratio (actual over predicted
/// decrease) exceeds this: the model then underestimates the decrease by a wide margin.
const EXTENSION_GAIN_RATIO: f64 = 1.5;

/// Trial lengths of one step extension.
const MAX_EXTENSIONS: usize = 4;

/// A step extension multiplies α by at most this per trial.
const MAX_EXTENSION_GROWTH: f64 = 32.0;

/// A step extension stops when the next α would be less than this multiple of the current one
/// (the gain would not pay for the cost evaluation).
const MIN_EXTENSION_GROWTH: f64 = 1.5;

/// Variable dimension up to which a scaled step is formed on the stack.
const MAX_STACK_DIM: usize = 16;

/// Residual dimension that the per-thread scratch of the cost evaluation starts with (grown on
/// demand).
const MAX_RESIDUAL: usize = 16;

/// `‖W r‖²` for the upper-triangular `W` of a noise model, without allocating. Residuals of
/// dimension 3 and 6 (the poses' and points' factors) take a fixed-size copy of the same loop,
/// which the compiler unrolls: the same sums in the same order, so the same bits.
fn whitened_squared_norm(w: &DMatrix<f64>, r: &[f64]) -> f64 {
    let ws = w.as_slice();
    match r.len() {
        3 => whitened_squared_norm_fixed::<3>(ws.as_chunks().0, &r.as_chunks().0[0]),
        6 => whitened_squared_norm_fixed::<6>(ws.as_chunks().0, &r.as_chunks().0[0]),
        _ => whitened_squared_norm_general(ws, r),
    }
}

/// [`whitened_squared_norm`] for any dimension (`w`: `W` column-major, `m × m`).
fn whitened_squared_norm_general(w: &[f64], r: &[f64]) -> f64 {
    let m = r.len();
    let mut total = 0.0;
    for i in 0..m {
        let mut acc = 0.0;
        for k in i..m {
            acc += w[k * m + i] * r[k];
        }
        total += acc * acc;
    }
    total
}

/// [`whitened_squared_norm`] for dimension `M` (`w`: the columns of `W`).
fn whitened_squared_norm_fixed<const M: usize>(w: &[[f64; M]], r: &[f64; M]) -> f64 {
    let w: &[[f64; M]; M] = w.try_into().expect("W is M × M");
    let mut total = 0.0;
    for i in 0..M {
        let mut acc = 0.0;
        for k in i..M {
            acc += w[k][i] * r[k];
        }
        total += acc * acc;
    }
    total
}

/// `½ ρ(rᵀΩr)` of one factor, using `buf` as residual scratch.
fn factor_cost(
    f: &dyn slam_core::Factor,
    values: &Values,
    buf: &mut DVector<f64>,
) -> Result<f64, FactorError> {
    let m = f.residual_dim();
    if buf.len() < m {
        *buf = DVector::zeros(m);
    }
    let mut r = buf.rows_mut(0, m);
    f.evaluate(values, r.as_view_mut(), None)?;
    let s = whitened_squared_norm(f.noise_model().sqrt_information(), r.as_slice());
    if !s.is_finite() {
        return Err(FactorError::NonFinite { keys: f.keys().to_vec() });
    }
    Ok(0.5 * f.robust_kernel().rho(s))
}

/// `‖v‖₂`.
fn norm(v: &[f64]) -> f64 {
    dot(v, v).sqrt()
}

/// `Σ aᵢ bᵢ`.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Replaces each column `x` of the column-major `m × n` array `data` by `scale · W x`, for the
/// upper-triangular `W` of a noise model (its [`slam_core::graph::NoiseModel`] invariant), in
/// place: row `i` of `W x` reads only rows `k ≥ i` of `x`, which are not yet overwritten.
/// Residuals of dimension 3 and 6 take a fixed-size copy of the loop (same sums, same order).
fn whiten_columns(w: &DMatrix<f64>, data: &mut [f64], m: usize, scale: f64) {
    let ws = w.as_slice();
    match m {
        3 => whiten_columns_fixed::<3>(ws.as_chunks().0, data.as_chunks_mut().0, scale),
        6 => whiten_columns_fixed::<6>(ws.as_chunks().0, data.as_chunks_mut().0, scale),
        _ => whiten_columns_general(ws, data, m, scale),
    }
}

/// [`whiten_columns`] for any `m` (`w`: `W` column-major).
fn whiten_columns_general(w: &[f64], data: &mut [f64], m: usize, scale: f64) {
    for col in data.chunks_exact_mut(m) {
        for i in 0..m {
            let mut acc = 0.0;
            for k in i..m {
                acc += w[k * m + i] * col[k];
            }
            col[i] = acc * scale;
        }
    }
}

/// [`whiten_columns`] for `m = M` (`w`: the columns of `W`; `data`: the columns to whiten).
fn whiten_columns_fixed<const M: usize>(w: &[[f64; M]], data: &mut [[f64; M]], scale: f64) {
    let w: &[[f64; M]; M] = w.try_into().expect("W is M × M");
    for col in data {
        for i in 0..M {
            let mut acc = 0.0;
            for k in i..M {
                acc += w[k][i] * col[k];
            }
            col[i] = acc * scale;
        }
    }
}

/// Evaluates one factor (residual dimension `m`, key slots of dimensions `dims`) with
/// Jacobians into `data` (its range, laid out as [`FactorLayout`] says), whitened by `W` and
/// scaled by `√w` of the robust kernel, and records its cost `½ ρ(s)`. Allocates nothing for
/// factors of up to three keys.
fn linearize_one(
    f: &dyn slam_core::Factor,
    values: &Values,
    m: usize,
    dims: &[usize],
    data: &mut [f64],
    cost: &mut f64,
) -> Result<(), FactorError> {
    let (residual, jacobian) = data.split_at_mut(m);
    evaluate_into(f, values, residual, jacobian, dims)?;
    let w = f.noise_model().sqrt_information();
    whiten_columns(w, residual, m, 1.0);
    let s = dot(residual, residual);
    if !s.is_finite() {
        return Err(FactorError::NonFinite { keys: f.keys().to_vec() });
    }
    let kernel = f.robust_kernel();
    *cost = 0.5 * kernel.rho(s);
    let scale = if kernel.is_none() { 1.0 } else { kernel.weight(s).sqrt() };
    if scale != 1.0 {
        residual.iter_mut().for_each(|r| *r *= scale);
    }
    whiten_columns(w, jacobian, m, scale);
    Ok(())
}

/// Fills one block column of `H` (`h`: its value range, which starts at `origin` in the value
/// array) and its gradient segment `g` from the linearised factors in `data`: `Σ J_aᵀ J_b`
/// over the column's `products` and `Σ J_bᵀ r` over its `gradients`, each sum in factor order.
fn assemble_column(
    data: &[f64],
    col_starts: &[usize],
    origin: usize,
    products: &[ProductPlan],
    gradients: &[GradientPlan],
    h: &mut [f64],
    g: &mut [f64],
) {
    h.fill(0.0);
    g.fill(0.0);
    for p in products {
        let a = &data[p.a..p.a + p.m * p.da];
        let b = &data[p.b..p.b + p.m * p.db];
        let bases = &col_starts[p.start..p.start + p.db];
        // The common residual sizes with fixed-length dot products (unrolled), the same sums
        // in the same order as the general case.
        match p.m {
            3 => add_products(
                h,
                bases,
                origin,
                a.as_chunks::<3>().0,
                b.as_chunks::<3>().0,
                p.diagonal,
            ),
            6 => add_products(
                h,
                bases,
                origin,
                a.as_chunks::<6>().0,
                b.as_chunks::<6>().0,
                p.diagonal,
            ),
            m => add_products(h, bases, origin, a.chunks_exact(m), b.chunks_exact(m), p.diagonal),
        }
    }
    for q in gradients {
        let r = &data[q.r..q.r + q.m];
        let b = &data[q.b..q.b + q.m * q.d];
        for (out, c) in g.iter_mut().zip(b.chunks_exact(q.m)) {
            *out += dot(c, r);
        }
    }
}

/// Adds the products `J_aᵀ J_b` of one factor's blocks (`a`, `b`: their columns) to the block
/// of `H` whose CSC columns start at `bases` (positions in the value array, of which `h` is the
/// range from `origin` on): column `j` of `b` against the columns of `a` from the first one on
/// (from the `j`-th for a diagonal block, whose upper triangle is not stored).
fn add_products<C: AsRef<[f64]>>(
    h: &mut [f64],
    bases: &[usize],
    origin: usize,
    a: impl IntoIterator<Item = C, IntoIter: Clone>,
    b: impl IntoIterator<Item = C>,
    diagonal: bool,
) {
    let a = a.into_iter();
    for ((j, bj), &base) in b.into_iter().enumerate().zip(bases) {
        let first = if diagonal { j } else { 0 };
        for (out, ai) in h[base - origin..].iter_mut().zip(a.clone().skip(first)) {
            *out += dot(ai.as_ref(), bj.as_ref());
        }
    }
}

/// Calls `f.evaluate` with `residual` and views of `jacobian` (slot blocks of `m × dims[i]`
/// side by side, column-major) as its output buffers.
fn evaluate_into(
    f: &dyn slam_core::Factor,
    values: &Values,
    residual: &mut [f64],
    jacobian: &mut [f64],
    dims: &[usize],
) -> Result<(), FactorError> {
    let m = residual.len();
    let r = DVectorViewMut::from_slice(residual, m);
    fn view(data: &mut [f64], m: usize, d: usize) -> DMatrixViewMut<'_, f64> {
        DMatrixViewMut::from_slice(data, m, d)
    }
    match *dims {
        [d0] => f.evaluate(values, r, Some(&mut [view(jacobian, m, d0)])),
        [d0, d1] => {
            let (a, b) = jacobian.split_at_mut(m * d0);
            f.evaluate(values, r, Some(&mut [view(a, m, d0), view(b, m, d1)]))
        }
        [d0, d1, d2] => {
            let (a, rest) = jacobian.split_at_mut(m * d0);
            let (b, c) = rest.split_at_mut(m * d1);
            f.evaluate(values, r, Some(&mut [view(a, m, d0), view(b, m, d1), view(c, m, d2)]))
        }
        _ => {
            let mut views = Vec::with_capacity(dims.len());
            let mut rest = jacobian;
            for &d in dims {
                let (a, b) = rest.split_at_mut(m * d);
                views.push(view(a, m, d));
                rest = b;
            }
            f.evaluate(values, r, Some(&mut views))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use slam_core::graph::RobustKernel;

    /// A seeded generator of values in `[-1, 1)` (SplitMix64), for reproducible random inputs.
    pub(super) struct Random(u64);

    impl Random {
        pub(super) fn new(seed: u64) -> Self {
            Self(seed)
        }
        pub(super) fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
        /// A random upper-triangular `m × m` matrix with a positive diagonal.
        pub(super) fn upper(&mut self, m: usize) -> DMatrix<f64> {
            DMatrix::from_fn(m, m, |i, k| match i.cmp(&k) {
                std::cmp::Ordering::Less => self.next(),
                std::cmp::Ordering::Equal => 1.5 + self.next(),
                std::cmp::Ordering::Greater => 0.0,
            })
        }
    }

    /// A graph of every factor kind (SE(3) and SE(2) between, priors on SE(3) and ℝ³, 3-D and
    /// 2-D point observations, range-bearing) with `kernel` on every factor and the `i`-th
    /// factor's information scaled by `scales[i]` (all 1 when `scales` is empty), its values,
    /// and the keys to hold fixed. Measurements are off by up to about one unit, so residuals
    /// reach every kernel's outer part.
    fn robust_test_graph(
        kernel: RobustKernel,
        scales: &[f64],
    ) -> (FactorGraph, Values, BTreeSet<KeyId>) {
        use crate::{BetweenFactor, PointObservationFactor, PriorFactor, RangeBearingFactor};
        use nalgebra::{Vector2, Vector3, Vector6};
        use slam_core::graph::{Key, NoiseModel};
        use slam_core::{LieGroup, Se2, Se3};

        let mut rng = Random::new(11);
        let mut next_scale = scales.iter().copied().chain(std::iter::repeat(1.0));
        let mut info = |n: usize, rng: &mut Random| {
            let u = rng.upper(n);
            NoiseModel::from_information(u.transpose() * u * next_scale.next().unwrap()).unwrap()
        };
        let twist6 = |rng: &mut Random, s: f64| Vector6::from_fn(|_, _| s * rng.next());
        let twist3 = |rng: &mut Random, s: f64| Vector3::from_fn(|_, _| s * rng.next());
        let x = |i: u32| Key::<Se3>::new(b'x', i);
        let y = |i: u32| Key::<Se2>::new(b'y', i);
        let (l3, l2) = (Key::<Vector3<f64>>::new(b'l', 0), Key::<Vector2<f64>>::new(b'm', 0));
        let mut values = Values::new();
        for i in 0..4 {
            values.insert(x(i), Se3::exp(&twist6(&mut rng, 2.0))).unwrap();
            values.insert(y(i), Se2::exp(&twist3(&mut rng, 2.0))).unwrap();
        }
        values.insert(l3, Vector3::new(1.0, -2.0, 0.5)).unwrap();
        values.insert(l2, Vector2::new(3.0, 1.0)).unwrap();
        let mut graph = FactorGraph::new();
        for (i, j) in [(0, 1), (1, 2), (2, 3), (0, 3)] {
            let z3 = values.get(x(i)).unwrap().between(values.get(x(j)).unwrap());
            let z3 = z3.compose(&Se3::exp(&twist6(&mut rng, 0.8)));
            let f = BetweenFactor::new(x(i), x(j), z3, info(6, &mut rng)).unwrap();
            graph.add(f.with_kernel(kernel));
            let z2 = values.get(y(i)).unwrap().between(values.get(y(j)).unwrap());
            let z2 = z2.compose(&Se2::exp(&twist3(&mut rng, 0.8)));
            let f = BetweenFactor::new(y(i), y(j), z2, info(3, &mut rng)).unwrap();
            graph.add(f.with_kernel(kernel));
        }
        let z = Se3::exp(&twist6(&mut rng, 1.0));
        graph.add(PriorFactor::new(x(1), z, info(6, &mut rng)).unwrap().with_kernel(kernel));
        let z = Vector3::new(0.5, 0.5, 0.5);
        graph.add(PriorFactor::new(l3, z, info(3, &mut rng)).unwrap().with_kernel(kernel));
        let z = Vector3::new(0.3, -0.2, 1.0);
        let f = PointObservationFactor::new(x(2), l3, z, info(3, &mut rng)).unwrap();
        graph.add(f.with_kernel(kernel));
        let z = Vector2::new(0.3, -0.2);
        let f = PointObservationFactor::new(y(2), l2, z, info(2, &mut rng)).unwrap();
        graph.add(f.with_kernel(kernel));
        let f = RangeBearingFactor::new(y(3), l2, 2.0, 0.4, info(2, &mut rng)).unwrap();
        graph.add(f.with_kernel(kernel));
        (graph, values, [x(0).id(), y(0).id()].into())
    }

    /// The assembled gradient `g = Σ w JᵀΩr` of `graph` at `values`.
    fn assembled_gradient(
        graph: &FactorGraph,
        values: &Values,
        fixed: &BTreeSet<KeyId>,
    ) -> Vec<f64> {
        let structure = Structure::new(graph, values, fixed).unwrap();
        let options = OptimizerOptions::default();
        let mut engine = Engine::new(graph, &structure, &options);
        engine.linearize(values).unwrap();
        engine.gradient.clone()
    }

    /// For the kernels whose weight is `ρ'(s)` (all but DCS), the assembled gradient is the
    /// derivative of the robust cost `½ Σ ρ(rᵀΩr)` along every tangent coordinate (central
    /// differences through the optimiser's own retraction), for every factor kind: the
    /// weights enter where theory.md §E.4 puts them.
    #[test]
    fn the_gradient_is_the_derivative_of_the_robust_cost() {
        let kernels = [
            RobustKernel::none(),
            RobustKernel::huber(0.7).unwrap(),
            RobustKernel::cauchy(0.7).unwrap(),
            RobustKernel::geman_mcclure(0.7).unwrap(),
        ];
        for (k, kernel) in kernels.into_iter().enumerate() {
            let (graph, values, fixed) = robust_test_graph(kernel, &[]);
            let structure = Structure::new(&graph, &values, &fixed).unwrap();
            let options = OptimizerOptions::default();
            let mut engine = Engine::new(&graph, &structure, &options);
            engine.linearize(&values).unwrap();
            let gradient = engine.gradient.clone();
            let mut moved = values.clone();
            let h = 1e-6;
            for c in 0..structure.n {
                let mut delta = vec![0.0; structure.n];
                delta[c] = h;
                engine.retract_into(&values, &delta, 1.0, &mut moved).unwrap();
                let plus = engine.cost(&moved).unwrap();
                engine.retract_into(&values, &delta, -1.0, &mut moved).unwrap();
                let minus = engine.cost(&moved).unwrap();
                let numeric = (plus - minus) / (2.0 * h);
                assert!(
                    (numeric - gradient[c]).abs() <= 1e-6 * (1.0 + gradient[c].abs()),
                    "kernel {k}, coordinate {c}: analytic {} against numeric {numeric}",
                    gradient[c]
                );
            }
            assert!(gradient.iter().any(|g| g.abs() > 1e-3), "kernel {k}: a trivial gradient");
        }
    }

    /// DCS scales each error by `σ = min(1, 2Φ/(Φ + s))` (g2o's `RobustKernelDCS`): its
    /// gradient is that of plain least squares with each factor's `Ω` multiplied by `σ²`
    /// (not the derivative of its cost `½ σ² s`, by definition).
    #[test]
    fn dcs_scales_each_information_by_its_sigma_squared() {
        let phi = 0.7;
        let (plain, values, fixed) = robust_test_graph(RobustKernel::none(), &[]);
        let scales: Vec<f64> = plain
            .factors()
            .iter()
            .map(|f| {
                let s = 2.0 * slam_core::graph::cost(f.as_ref(), &values).unwrap();
                let sigma = (2.0 * phi / (phi + s)).min(1.0);
                sigma * sigma
            })
            .collect();
        assert!(scales.iter().any(|&w| w < 0.5), "some residual in DCS's outer part: {scales:?}");
        let (dcs, _, _) = robust_test_graph(RobustKernel::dcs(phi).unwrap(), &[]);
        let (scaled, _, _) = robust_test_graph(RobustKernel::none(), &scales);
        let a = assembled_gradient(&dcs, &values, &fixed);
        let b = assembled_gradient(&scaled, &values, &fixed);
        for (c, (a, b)) in a.iter().zip(&b).enumerate() {
            assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "coordinate {c}: {a} against {b}");
        }
    }

    /// The fixed-size whitening kernels give the general loop's bits.
    #[test]
    fn fixed_size_whitening_matches_the_general_loop() {
        let mut rng = Random::new(7);
        for m in [3, 6] {
            for _ in 0..50 {
                let w = rng.upper(m);
                let cols = 1 + (rng.next().abs() * 12.0) as usize;
                let data: Vec<f64> = (0..m * cols).map(|_| 10.0 * rng.next()).collect();
                let scale = 0.5 + rng.next().abs();
                let (mut fast, mut general) = (data.clone(), data.clone());
                whiten_columns(&w, &mut fast, m, scale);
                whiten_columns_general(w.as_slice(), &mut general, m, scale);
                assert_eq!(fast, general, "m = {m}");
                let direct = &w * DMatrix::from_column_slice(m, cols, &data) * scale;
                for (a, b) in fast.iter().zip(direct.iter()) {
                    assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "m = {m}: {a} against {b}");
                }
                let r = &data[..m];
                let s = whitened_squared_norm(&w, r);
                assert_eq!(s.to_bits(), whitened_squared_norm_general(w.as_slice(), r).to_bits());
                let direct = (&w * DVector::from_column_slice(r)).norm_squared();
                assert!((s - direct).abs() <= 1e-12 * direct, "m = {m}: {s} against {direct}");
            }
        }
    }
}
