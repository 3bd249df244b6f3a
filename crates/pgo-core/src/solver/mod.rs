//! Sparse nonlinear least squares over slam-core factors: Levenberg–Marquardt (Nielsen's damping
//! update, as g2o), Gauss–Newton and Powell's dogleg.
//!
//! Each iteration linearises every factor (in parallel; each factor writes only its own
//! buffers), assembles `H = Σ w JᵀΩJ` and `g = Σ w JᵀΩr` serially in factor order (so the result
//! does not depend on the thread count), and solves with a sparse Cholesky whose ordering and
//! symbolic factorisation were computed once (module `linear`). Robust kernels enter as g2o applies
//! them (theory.md §E.4): the weight `w = ρ'(s)`, `s = rᵀΩr`, multiplies `Ω`; the cost is
//! `½ Σ ρ(s)`.

mod linear;
mod structure;

use std::collections::BTreeSet;

use nalgebra::{DMatrix, DVector};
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
    /// LM: rejected trials per iteration before giving up (g2o: 10).
    pub lm_max_rejections: usize,
    /// Dogleg: initial trust-region radius (GTSAM's default 1).
    pub dogleg_initial_radius: f64,
    /// Linearise factors in parallel (results are identical either way).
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
            lm_max_rejections: 10,
            dogleg_initial_radius: 1.0,
            parallel: true,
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
    /// `‖δ‖₂` of the accepted step (0 if none).
    pub step_norm: f64,
    /// LM: λ used for the accepted step; dogleg: the trust-region radius; GN: 0.
    pub damping: f64,
    /// Trials rejected in this iteration (LM, dogleg).
    pub rejected: usize,
}

impl IterationInfo {
    /// An iteration that ended without a step (converged, or no trial decreased the cost).
    fn no_step(cost: f64, gradient_norm: f64, damping: f64, rejected: usize) -> Self {
        Self { cost, gradient_norm, step_norm: 0.0, damping, rejected }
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
    /// Stored entries of the upper triangle of `H`.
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

/// Per-factor linearisation buffers (whitened and robust-weighted).
struct FactorBuffers {
    residual: DVector<f64>,
    jacobians: Vec<DMatrix<f64>>,
    /// `½ ρ(s)` at the linearisation point.
    cost: f64,
    /// The factor's blocks of `H`, `J_pᵀ J_q` for each of its [`structure::BlockTarget`]s in
    /// order, column by column (diagonal blocks: upper triangle only); computed in the parallel
    /// phase so that assembly only adds.
    products: Vec<f64>,
    /// The factor's contributions `J_pᵀ r` to `g`, for each free slot in order.
    gradient: Vec<f64>,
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
        let start = std::time::Instant::now();
        let structure = Structure::new(graph, values, &self.fixed)?;
        if structure.n == 0 {
            return Err(PgoError::NothingToOptimize);
        }
        let mut solver = SparseCholesky::new(&structure)?;
        let analysis_s = start.elapsed().as_secs_f64();
        let mut engine = Engine::new(graph, &structure, &self.options)?;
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
        Ok(Report {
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
        })
    }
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
    buffers: Vec<FactorBuffers>,
    /// Upper triangle of `H` (undamped).
    hessian: Vec<f64>,
    /// `g = Σ w JᵀΩr`.
    gradient: Vec<f64>,
    /// Work array for the damped matrix.
    damped: Vec<f64>,
}

impl<'a> Engine<'a> {
    fn new(
        graph: &'a FactorGraph,
        structure: &'a Structure,
        options: &'a OptimizerOptions,
    ) -> Result<Self, PgoError> {
        let buffers = graph
            .factors()
            .iter()
            .map(|f| FactorBuffers {
                residual: DVector::zeros(f.residual_dim()),
                jacobians: Vec::new(),
                cost: 0.0,
                products: Vec::new(),
                gradient: Vec::new(),
            })
            .collect();
        Ok(Self {
            graph,
            structure,
            options,
            buffers,
            hessian: vec![0.0; structure.nnz()],
            gradient: vec![0.0; structure.n],
            damped: vec![0.0; structure.nnz()],
        })
    }

    /// `½ Σ ρ(rᵀΩr)` at `values`; per-factor terms are computed in parallel and summed in
    /// factor order.
    fn cost(&self, values: &Values) -> Result<f64, PgoError> {
        let factors = self.graph.factors();
        let terms: Vec<Result<f64, FactorError>> = if self.options.parallel {
            factors
                .par_iter()
                .map_init(
                    || DVector::zeros(MAX_RESIDUAL),
                    |r, f| factor_cost(f.as_ref(), values, r),
                )
                .collect()
        } else {
            let mut r = DVector::zeros(MAX_RESIDUAL);
            factors.iter().map(|f| factor_cost(f.as_ref(), values, &mut r)).collect()
        };
        let mut total = 0.0;
        for t in terms {
            total += t?;
        }
        Ok(total)
    }

    /// Linearises every factor at `values` and assembles `H` and `g`; returns the cost there.
    fn linearize(&mut self, values: &Values) -> Result<f64, PgoError> {
        let factors = self.graph.factors();
        let s = self.structure;
        let work = |fi: usize, f: &dyn slam_core::Factor, buf: &mut FactorBuffers| {
            linearize_one(f, values, buf, &s.targets[fi], &s.slots[fi])
        };
        let results: Vec<Result<(), FactorError>> = if self.options.parallel {
            factors
                .par_iter()
                .zip(self.buffers.par_iter_mut())
                .enumerate()
                .map(|(fi, (f, buf))| work(fi, f.as_ref(), buf))
                .collect()
        } else {
            factors
                .iter()
                .zip(self.buffers.iter_mut())
                .enumerate()
                .map(|(fi, (f, buf))| work(fi, f.as_ref(), buf))
                .collect()
        };
        for r in results {
            r?;
        }
        self.hessian.iter_mut().for_each(|v| *v = 0.0);
        self.gradient.iter_mut().for_each(|v| *v = 0.0);
        let mut cost = 0.0;
        for (fi, buf) in self.buffers.iter().enumerate() {
            cost += buf.cost;
            let mut k = 0;
            for t in &s.targets[fi] {
                let cols = buf.jacobians[t.col_slot].ncols();
                let rows = buf.jacobians[t.row_slot].ncols();
                for j in 0..cols {
                    let base = s.col_starts[t.start + j];
                    let height = if t.diagonal { j + 1 } else { rows };
                    for (h, p) in self.hessian[base..base + height]
                        .iter_mut()
                        .zip(&buf.products[k..k + height])
                    {
                        *h += p;
                    }
                    k += height;
                }
            }
            let mut k = 0;
            for (slot, var) in s.slots[fi].iter().enumerate() {
                if let Some(v) = var {
                    let off = s.offsets[*v];
                    let d = buf.jacobians[slot].ncols();
                    for (g, p) in
                        self.gradient[off..off + d].iter_mut().zip(&buf.gradient[k..k + d])
                    {
                        *g += p;
                    }
                    k += d;
                }
            }
        }
        Ok(cost)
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
        self.damped.copy_from_slice(&self.hessian);
        if lambda != 0.0 {
            for &d in &self.structure.diagonal {
                self.damped[d] += lambda;
            }
        }
        if !solver.factorize(&self.damped) {
            return Ok(None);
        }
        let mut delta: Vec<f64> = self.gradient.iter().map(|g| -g).collect();
        solver.solve_in_place(&mut delta)?;
        if delta.iter().any(|v| !v.is_finite()) {
            return Ok(None);
        }
        Ok(Some(delta))
    }

    /// `values ⊕ δ` for the free variables.
    fn retracted(&self, values: &Values, delta: &[f64]) -> Result<Values, PgoError> {
        let mut out = values.clone();
        let s = self.structure;
        for (v, key) in s.keys.iter().enumerate() {
            out.retract(*key, &delta[s.offsets[v]..s.offsets[v] + s.dims[v]])?;
        }
        Ok(out)
    }

    /// `δᵀ H δ` with the stored upper triangle.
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
                lambda = self.options.lm_tau * max_diag.max(1e-300);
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
                    let trial = self.retracted(values, &delta)?;
                    let new_cost = self.cost(&trial)?;
                    // g2o's gain ratio in χ² = 2·cost units: predicted decrease δᵀ(λδ − g).
                    let predicted: f64 =
                        delta.iter().zip(&self.gradient).map(|(d, g)| d * (lambda * d - g)).sum();
                    let rho = 2.0 * (cost - new_cost) / (predicted + 1e-3);
                    if new_cost.is_finite() && new_cost < cost && rho > 0.0 {
                        let step_norm = delta.iter().map(|d| d * d).sum::<f64>().sqrt();
                        let used = lambda;
                        held = Some(lambda);
                        let alpha = (1.0 - (2.0 * rho - 1.0).powi(3)).clamp(1.0 / 3.0, 2.0 / 3.0);
                        lambda *= alpha;
                        nu = 2.0;
                        break Some((trial, new_cost, step_norm, used));
                    }
                }
                rejected += 1;
                lambda *= nu;
                nu *= 2.0;
                if rejected >= self.options.lm_max_rejections || !lambda.is_finite() {
                    break None;
                }
            };
            match accepted {
                None => {
                    log.push(IterationInfo::no_step(cost, gnorm, lambda, rejected));
                    return Ok(Outcome { cost, termination: Termination::NoDecrease, log });
                }
                Some((trial, new_cost, step_norm, used)) => {
                    *values = trial;
                    log.push(IterationInfo {
                        cost: new_cost,
                        gradient_norm: gnorm,
                        step_norm,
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
        for iteration in 0..self.options.max_iterations {
            cost = self.linearize(values)?;
            let gnorm = self.gradient_norm();
            if gnorm < self.options.gradient_tolerance {
                log.push(IterationInfo::no_step(cost, gnorm, 0.0, 0));
                return Ok(Outcome { cost, termination: Termination::Gradient, log });
            }
            let delta =
                self.solve(solver, 0.0)?.ok_or(PgoError::NotPositiveDefinite { iteration })?;
            let trial = self.retracted(values, &delta)?;
            let new_cost = self.cost(&trial)?;
            let step_norm = delta.iter().map(|d| d * d).sum::<f64>().sqrt();
            *values = trial;
            log.push(IterationInfo {
                cost: new_cost,
                gradient_norm: gnorm,
                step_norm,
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
            let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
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
                let trial = self.retracted(values, &delta)?;
                let new_cost = self.cost(&trial)?;
                let rho = (cost - new_cost) / predicted.max(1e-300);
                let step_norm = norm(&delta);
                if rho > 0.75 {
                    radius = radius.max(3.0 * step_norm);
                } else if rho < 0.25 {
                    radius = 0.5 * step_norm.min(radius);
                }
                if new_cost.is_finite() && new_cost < cost {
                    break Some((trial, new_cost, step_norm));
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
                Some((trial, new_cost, step_norm)) => {
                    *values = trial;
                    log.push(IterationInfo {
                        cost: new_cost,
                        gradient_norm: gnorm,
                        step_norm,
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

/// Residual dimension that the per-thread scratch of the cost evaluation starts with (grown on
/// demand).
const MAX_RESIDUAL: usize = 16;

/// `‖W r‖²` for the upper-triangular `W` of a noise model, without allocating.
fn whitened_squared_norm(w: &DMatrix<f64>, r: &[f64]) -> f64 {
    let m = r.len();
    let mut total = 0.0;
    for i in 0..m {
        let mut acc = 0.0;
        for k in i..m {
            acc += w[(i, k)] * r[k];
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

/// `Σ aᵢ bᵢ`.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Replaces each column `x` of the column-major `m × n` array `data` by `scale · W x`, for the
/// upper-triangular `W` of a noise model (its [`slam_core::graph::NoiseModel`] invariant), in
/// place: row `i` of `W x` reads only rows `k ≥ i` of `x`, which are not yet overwritten.
fn whiten_columns(w: &DMatrix<f64>, data: &mut [f64], m: usize, scale: f64) {
    let w = w.as_slice();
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

/// Evaluates one factor with Jacobians into `buf`, whitened by `W` and scaled by `√w` of the
/// robust kernel, records its cost `½ ρ(s)`, and forms its products `J_pᵀ J_q` for `targets`
/// and `J_pᵀ r` for the free `slots`. Allocates only on the first call.
fn linearize_one(
    f: &dyn slam_core::Factor,
    values: &Values,
    buf: &mut FactorBuffers,
    targets: &[structure::BlockTarget],
    slots: &[Option<usize>],
) -> Result<(), FactorError> {
    let m = f.residual_dim();
    if buf.jacobians.len() != f.keys().len() {
        buf.jacobians = f
            .keys()
            .iter()
            .map(|k| values.dim(*k).map(|d| DMatrix::zeros(m, d)))
            .collect::<Result<_, _>>()?;
    }
    {
        let mut views: Vec<nalgebra::DMatrixViewMut<'_, f64>> =
            buf.jacobians.iter_mut().map(|j| j.as_view_mut()).collect();
        f.evaluate(values, buf.residual.as_view_mut(), Some(&mut views))?;
    }
    let w = f.noise_model().sqrt_information();
    whiten_columns(w, buf.residual.as_mut_slice(), m, 1.0);
    let s = buf.residual.norm_squared();
    if !s.is_finite() {
        return Err(FactorError::NonFinite { keys: f.keys().to_vec() });
    }
    let kernel = f.robust_kernel();
    buf.cost = 0.5 * kernel.rho(s);
    let scale = if kernel.is_none() { 1.0 } else { kernel.weight(s).sqrt() };
    if scale != 1.0 {
        buf.residual *= scale;
    }
    for j in &mut buf.jacobians {
        whiten_columns(w, j.as_mut_slice(), m, scale);
    }
    buf.products.clear();
    for t in targets {
        let a = buf.jacobians[t.row_slot].as_slice();
        let b = buf.jacobians[t.col_slot].as_slice();
        for (j, bj) in b.chunks_exact(m).enumerate() {
            let height = if t.diagonal { j + 1 } else { a.len() / m };
            buf.products.extend(a.chunks_exact(m).take(height).map(|ai| dot(ai, bj)));
        }
    }
    buf.gradient.clear();
    for (slot, var) in slots.iter().enumerate() {
        if var.is_some() {
            let r = buf.residual.as_slice();
            buf.gradient.extend(buf.jacobians[slot].as_slice().chunks_exact(m).map(|c| dot(c, r)));
        }
    }
    Ok(())
}
