//! Incremental smoothing: iSAM2's partial re-elimination and fluid relinearisation, in
//! Cholesky form (Kaess et al., *iSAM2: Incremental smoothing and mapping using the Bayes
//! tree*, IJRR 2012). See the crate README, "Incremental optimisation", for the maths.
//!
//! The state is a linearisation point `θ`, the factor `L` (one block column per variable, in
//! an elimination order) of the Gauss–Newton matrix `H = Σ JᵀJ` at `θ` (whitened, robust
//! weights as in batch), the forward solution `y` (`L y = −g`) and the step `Δ` (`Lᵀ Δ = y`);
//! the estimate is `θ ⊕ Δ`. An update with new factors (and any variables whose `‖Δ‖∞`
//! exceeded the relinearisation threshold, whose factors are linearised again at `θ ⊕ Δ`)
//! touches the variables `S` of those factors. Only the columns of `S` and their ancestors in
//! the elimination tree (`A`) depend on them: every other column of `L`, and its `y`, is
//! unchanged. `A` is eliminated again, in a minimum-degree order with the variables of the
//! new factors last (iSAM2's constrained ordering, which keeps the next update's `A` small),
//! from `H_AA − Σ_{v ∉ A} L_{A v} L_{A v}ᵀ`: the contributions of the unchanged columns, read
//! from `L` itself. Every column of `A` is placed after every other column, which leaves the
//! factorisation valid: a column outside `A` has no entry in a row of `A` that precedes it
//! (that row would be its ancestor, hence in `A`). `Δ` is then solved back from the root,
//! each column again only when its own column changed or a variable of its rows moved by more
//! than the wildfire threshold.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap};
use std::hash::{BuildHasherDefault, Hasher};

use slam_core::graph::{FactorGraph, KeyId, Values};
use slam_core::stages::{GraphOptimizer, OptimizationSummary, Termination};

use crate::error::PgoError;

/// A pivot of the elimination must exceed this times the largest diagonal entry of its
/// variable's information (before the other variables' elimination): below it the variable is
/// not determined by its factors, up to rounding.
const PIVOT_RELATIVE_FLOOR: f64 = 1e-10;

/// Options of [`IncrementalOptimizer`].
#[derive(Clone, Debug, PartialEq)]
pub struct IncrementalOptions {
    /// A variable whose step `‖Δ‖∞` exceeds this is relinearised: `θ ← θ ⊕ Δ` and every
    /// factor on it is linearised again (iSAM2's `relinearizeThreshold`, GTSAM's default 0.1).
    /// Default 0.05 (metres and radians); 0 relinearises every variable that moved.
    pub relinearize_threshold: f64,
    /// The relinearisation test runs every this many updates (GTSAM's `relinearizeSkip`, its
    /// default 10). Default 10.
    pub relinearize_skip: usize,
    /// Back-substitution stops at a column whose own factor is unchanged and none of whose
    /// rows' variables moved by more than this (iSAM2's wildfire threshold, GTSAM's 0.001).
    /// Default 1e-5 (10 µm, 10 µrad); 0 solves every column below a changed one again (the
    /// exact `Δ` of the current factor).
    pub wildfire_threshold: f64,
}

impl Default for IncrementalOptions {
    /// The defaults: on M3500 replayed pose by pose they end at a cost of 68.966 (batch
    /// optimum 68.957, GTSAM's iSAM2 with its defaults 68.973) with a fifth of the
    /// relinearisations and back-substitutions of `relinearize_threshold` 0.01, `skip` 1,
    /// wildfire 0 (crate README, "Incremental optimisation").
    fn default() -> Self {
        Self { relinearize_threshold: 0.05, relinearize_skip: 10, wildfire_threshold: 1e-5 }
    }
}

/// What one [`IncrementalOptimizer::update`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdateReport {
    /// Factors new in this update.
    pub new_factors: usize,
    /// Variables new in this update.
    pub new_variables: usize,
    /// Variables relinearised (`‖Δ‖∞` over the threshold).
    pub relinearized_variables: usize,
    /// Factors linearised (the new ones and those on relinearised variables).
    pub linearized_factors: usize,
    /// Variables eliminated again (`|A|`).
    pub eliminated_variables: usize,
    /// Columns of `L` solved again in the back-substitution.
    pub solved_variables: usize,
    /// Cost `½ Σ ρ(rᵀΩr)` at the linearisation point `θ` after relinearisation.
    pub linearization_cost: f64,
    /// The linear model's cost at the estimate `θ ⊕ Δ`: `linearization_cost − ½‖y‖²`.
    pub model_cost: f64,
    /// Largest `‖Δ_v‖∞` after the update: below the relinearisation threshold, the estimate
    /// is a Gauss–Newton fixed point to within it.
    pub max_step: f64,
}

/// One factor's linearisation at `θ`.
#[derive(Clone, Debug)]
struct FactorCache {
    /// The variable index of each key slot (`None`: a fixed variable).
    vars: Vec<Option<usize>>,
    /// Tangent dimension of each key slot.
    dims: Vec<usize>,
    /// Residual dimension.
    m: usize,
    /// The whitened, robust-weighted residual (`m`) then the Jacobian blocks side by side
    /// (`m × Σ dims`, column-major), as the batch optimiser lays them out.
    data: Vec<f64>,
    /// `½ ρ(rᵀΩr)` at `θ`.
    cost: f64,
}

/// One block column of `L`.
#[derive(Clone, Debug, Default)]
struct Column {
    /// Position in the elimination order (increasing; only compared).
    pos: u64,
    /// The variables of the column's off-diagonal blocks.
    rows: Vec<usize>,
    /// The diagonal block `L_vv` (`d × d`, lower, column-major), then one block `L_rv`
    /// (`d_r × d`, column-major) per row.
    data: Vec<f64>,
    /// Offsets of the row blocks in `data`.
    offsets: Vec<usize>,
    /// `y_v`.
    y: Vec<f64>,
    /// The elimination-tree parent (the row with the smallest position).
    parent: Option<usize>,
}

/// An incremental Gauss–Newton optimiser (iSAM2's algorithm on a block Cholesky factor; see
/// the module documentation).
///
/// Each [`update`](Self::update) takes the caller's [`FactorGraph`], which must extend the
/// graph of the previous update (factors are only appended: the first factors keep their
/// keys; the length and the newest factor's keys are checked), and the values, from which the initial guesses of new variables are read.
/// [`GraphOptimizer::optimize`] is an update followed by writing the estimate into `values`;
/// a graph that does not extend the previous one starts the optimiser again from scratch.
#[derive(Debug, Default)]
pub struct IncrementalOptimizer {
    /// Options.
    pub options: IncrementalOptions,
    fixed: std::collections::BTreeSet<KeyId>,
    keys: Vec<KeyId>,
    dims: Vec<usize>,
    index: BTreeMap<KeyId, usize>,
    /// The linearisation point (every variable seen, the fixed ones too).
    theta: Values,
    /// `Δ`, one vector per variable.
    delta: Vec<Vec<f64>>,
    factors: Vec<FactorCache>,
    /// Factors on each variable.
    var_factors: Vec<Vec<usize>>,
    columns: Vec<Column>,
    /// The columns having an off-diagonal block in each variable's row.
    row_users: Vec<Vec<usize>>,
    /// Variables in elimination order.
    order: Vec<usize>,
    next_pos: u64,
    updates: usize,
    /// Variables whose estimate changed since the last [`GraphOptimizer::optimize`] wrote it.
    dirty: Vec<bool>,
}

/// A multiplicative hash for the `u64` pair keys of [`Reduced`] (lookups only: the map is
/// never iterated, so the hash does not affect any result).
#[derive(Default)]
struct PairHasher(u64);

impl Hasher for PairHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 =
                (self.0.rotate_left(5) ^ u64::from(*b)).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (v ^ (v >> 29)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}

/// The reduced system over the variables being eliminated again, with local ids.
struct Reduced {
    dims: Vec<usize>,
    /// `(other, block)` per local variable, the eliminated ones removed as they go.
    adj: Vec<Vec<(u32, u32)>>,
    /// Block offsets in `arena`; the block of pair `(i, j)`, `i < j`, is `d_i × d_j`.
    blocks: Vec<usize>,
    lookup: HashMap<u64, u32, BuildHasherDefault<PairHasher>>,
    /// Diagonal block offsets (`d × d`, full).
    diag: Vec<usize>,
    arena: Vec<f64>,
    rhs: Vec<Vec<f64>>,
}

impl Reduced {
    fn new(dims: Vec<usize>) -> Self {
        let n = dims.len();
        let mut arena = Vec::new();
        let mut diag = Vec::with_capacity(n);
        for &d in &dims {
            diag.push(arena.len());
            arena.resize(arena.len() + d * d, 0.0);
        }
        let rhs = dims.iter().map(|&d| vec![0.0; d]).collect();
        Self {
            dims,
            adj: vec![Vec::new(); n],
            blocks: Vec::new(),
            lookup: HashMap::default(),
            diag,
            arena,
            rhs,
        }
    }
    /// The offset of the block of `(i, j)`, `i < j`, created (zero) if missing.
    fn block(&mut self, i: usize, j: usize) -> usize {
        debug_assert!(i < j);
        let key = ((i as u64) << 32) | j as u64;
        if let Some(&b) = self.lookup.get(&key) {
            return self.blocks[b as usize];
        }
        let b = self.blocks.len() as u32;
        let off = self.arena.len();
        self.arena.resize(off + self.dims[i] * self.dims[j], 0.0);
        self.blocks.push(off);
        self.lookup.insert(key, b);
        self.adj[i].push((j as u32, b));
        self.adj[j].push((i as u32, b));
        off
    }
}

/// In-place lower Cholesky of the column-major `d × d` `a` (full storage; the upper triangle
/// is zeroed). `false` if not positive definite: a pivot at or below `floor` (a relative
/// threshold on the matrix before elimination, so that a singular system that rounding left
/// with a tiny positive pivot is caught).
fn cholesky(a: &mut [f64], d: usize, floor: f64) -> bool {
    for j in 0..d {
        let mut s = a[j + j * d];
        for k in 0..j {
            s -= a[j + k * d] * a[j + k * d];
        }
        if s.is_nan() || s <= floor || !s.is_finite() {
            return false;
        }
        let l = s.sqrt();
        a[j + j * d] = l;
        for i in j + 1..d {
            let mut s = a[i + j * d];
            for k in 0..j {
                s -= a[i + k * d] * a[j + k * d];
            }
            a[i + j * d] = s / l;
        }
        for i in 0..j {
            a[i + j * d] = 0.0;
        }
    }
    true
}

/// `X ← X L⁻ᵀ` for the `r × d` column-major `x` and lower `l` (`d × d`).
fn right_solve_lt(x: &mut [f64], r: usize, l: &[f64], d: usize) {
    for j in 0..d {
        for k in 0..j {
            let ljk = l[j + k * d];
            if ljk != 0.0 {
                for i in 0..r {
                    x[i + j * r] -= x[i + k * r] * ljk;
                }
            }
        }
        let inv = 1.0 / l[j + j * d];
        for i in 0..r {
            x[i + j * r] *= inv;
        }
    }
}

/// `y ← L⁻¹ y`.
fn forward(l: &[f64], d: usize, y: &mut [f64]) {
    for i in 0..d {
        let mut s = y[i];
        for k in 0..i {
            s -= l[i + k * d] * y[k];
        }
        y[i] = s / l[i + i * d];
    }
}

/// `y ← L⁻ᵀ y`.
fn backward(l: &[f64], d: usize, y: &mut [f64]) {
    for i in (0..d).rev() {
        let mut s = y[i];
        for k in i + 1..d {
            s -= l[k + i * d] * y[k];
        }
        y[i] = s / l[i + i * d];
    }
}

/// `C −= A Bᵀ` for column-major `A` (`ra × d`), `B` (`rb × d`), `C` (`ra × rb`).
fn sub_abt(c: &mut [f64], a: &[f64], ra: usize, b: &[f64], rb: usize, d: usize) {
    match (ra, rb, d) {
        (3, 3, 3) => sub_abt_fixed::<3>(c, a, b),
        (6, 6, 6) => sub_abt_fixed::<6>(c, a, b),
        _ => sub_abt_general(c, a, ra, b, rb, d),
    }
}

/// [`sub_abt`] for square `N × N` blocks.
fn sub_abt_fixed<const N: usize>(c: &mut [f64], a: &[f64], b: &[f64]) {
    let (c, a, b) = (&mut c[..N * N], &a[..N * N], &b[..N * N]);
    for j in 0..N {
        for k in 0..N {
            let bjk = b[j + k * N];
            for i in 0..N {
                c[i + j * N] -= a[i + k * N] * bjk;
            }
        }
    }
}

/// `x −= Bᵀ δ` for a column-major `N × N` `B`.
fn sub_btx_fixed<const N: usize>(x: &mut [f64], b: &[f64], delta: &[f64]) {
    let (x, b, delta) = (&mut x[..N], &b[..N * N], &delta[..N]);
    for k in 0..N {
        let mut s = 0.0;
        for t in 0..N {
            s += b[t + k * N] * delta[t];
        }
        x[k] -= s;
    }
}

/// [`sub_abt`] for any shapes.
fn sub_abt_general(c: &mut [f64], a: &[f64], ra: usize, b: &[f64], rb: usize, d: usize) {
    for j in 0..rb {
        for k in 0..d {
            let bjk = b[j + k * rb];
            if bjk != 0.0 {
                let col = &mut c[j * ra..(j + 1) * ra];
                let ak = &a[k * ra..(k + 1) * ra];
                for i in 0..ra {
                    col[i] -= ak[i] * bjk;
                }
            }
        }
    }
}

/// `C += Aᵀ B` for column-major `A` (`m × da`), `B` (`m × db`), `C` (`da × db`).
fn add_atb(c: &mut [f64], a: &[f64], da: usize, b: &[f64], db: usize, m: usize) {
    for j in 0..db {
        let bj = &b[j * m..(j + 1) * m];
        for i in 0..da {
            let ai = &a[i * m..(i + 1) * m];
            let mut s = 0.0;
            for k in 0..m {
                s += ai[k] * bj[k];
            }
            c[i + j * da] += s;
        }
    }
}

impl IncrementalOptimizer {
    /// An optimiser with `options` and no variables.
    pub fn new(options: IncrementalOptions) -> Self {
        Self { options, ..Self::default() }
    }
    /// Holds `keys` constant (before the first update).
    pub fn with_fixed(mut self, keys: impl IntoIterator<Item = KeyId>) -> Self {
        self.fixed.extend(keys);
        self
    }
    /// Number of variables (not counting fixed ones).
    pub fn len(&self) -> usize {
        self.keys.len()
    }
    /// Whether no variable has been added.
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }
    /// The variables in the order they were first seen (fixed ones excluded).
    pub fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    /// The linearisation point `θ` (the estimate is `θ ⊕ Δ`).
    pub fn linearization_point(&self) -> &Values {
        &self.theta
    }
    /// Number of factors taken in so far.
    pub fn n_factors(&self) -> usize {
        self.factors.len()
    }
    /// Stored entries of `L` (scalars, lower triangle), a measure of the factor's fill.
    pub fn factor_nnz(&self) -> usize {
        self.columns
            .iter()
            .zip(&self.dims)
            .map(|(c, &d)| d * (d + 1) / 2 + (c.data.len() - d * d))
            .sum()
    }
    /// Forgets everything (options and fixed keys stay).
    pub fn clear(&mut self) {
        *self =
            Self { options: self.options.clone(), fixed: self.fixed.clone(), ..Self::default() };
    }

    /// The current estimate `θ ⊕ Δ` of every variable (fixed ones included).
    pub fn estimate(&self) -> Values {
        let mut out = self.theta.clone();
        for (v, key) in self.keys.iter().enumerate() {
            // every key is in θ by construction; a failure cannot happen
            let _ = out.retract(*key, &self.delta[v]);
        }
        out
    }

    /// The estimate `θ ⊕ Δ` of one variable (a fixed one: its value).
    pub fn estimate_of(
        &self,
        key: KeyId,
    ) -> Result<Box<dyn slam_core::graph::DynVariable>, PgoError> {
        let mut value = self.theta.get_dyn(key)?.clone_boxed();
        if let Some(&v) = self.index.get(&key) {
            value.retract_in_place(&self.delta[v]);
        }
        Ok(value)
    }

    /// Writes the estimate of every variable into `values` (inserting missing ones).
    pub fn write_estimate(&self, values: &mut Values) {
        for key in self.theta.keys() {
            if let Ok(value) = self.estimate_of(key) {
                values.insert_boxed(key, value);
            }
        }
    }

    /// The joint marginal covariance of `keys` (in that order, blocks in tangent order; a
    /// fixed key's rows and columns are zero) of the linear model at the linearisation point:
    /// blocks of `H⁻¹ = L⁻ᵀ L⁻¹`, as GTSAM's `ISAM2::marginalCovariance` reads them from the
    /// Bayes tree.
    ///
    /// `Σ_ab = (L⁻¹ E_a)ᵀ (L⁻¹ E_b)` with `E_a` the identity columns of variable `a`, and
    /// `L⁻¹ E_a` is zero outside `a`'s ancestors in the elimination tree (the forward solve
    /// from `a` reaches only the rows of the columns it passes, which are ancestors), so each
    /// key costs one forward solve along its path to the root, `Σ_path nnz(L_u) · d`, not the
    /// graph's size: the newest variables, which the last update placed near the root, cost
    /// almost nothing.
    ///
    /// Errors: [`PgoError::Input`] naming a key that is not a variable of the optimiser.
    pub fn joint_marginal(&self, keys: &[KeyId]) -> Result<nalgebra::DMatrix<f64>, PgoError> {
        let mut paths = Vec::with_capacity(keys.len());
        let mut dims = Vec::with_capacity(keys.len());
        for key in keys {
            match self.index.get(key) {
                Some(&v) => {
                    paths.push(Some(self.inverse_columns(v)));
                    dims.push(self.dims[v]);
                }
                None if self.fixed.contains(key) && self.theta.contains(*key) => {
                    paths.push(None);
                    dims.push(self.theta.dim(*key)?);
                }
                None => {
                    return Err(PgoError::Input(format!(
                        "marginal covariance requested for {key}, which is not a variable of \
                         the incremental optimiser"
                    )));
                }
            }
        }
        let total: usize = dims.iter().sum();
        let mut out = nalgebra::DMatrix::zeros(total, total);
        let starts: Vec<usize> = dims
            .iter()
            .scan(0, |s, d| {
                let o = *s;
                *s += d;
                Some(o)
            })
            .collect();
        for (i, pi) in paths.iter().enumerate() {
            let Some(pi) = pi else { continue };
            for (j, pj) in paths.iter().enumerate().skip(i) {
                let Some(pj) = pj else { continue };
                let (di, dj) = (dims[i], dims[j]);
                // Σ_ij = Σ_u Z_i[u]ᵀ Z_j[u] over the common ancestors u
                for (u, zi) in pi {
                    let Some(zj) = pj.get(u) else { continue };
                    let du = self.dims[*u];
                    for a in 0..di {
                        for b in 0..dj {
                            let s: f64 = (0..du).map(|t| zi[t + a * du] * zj[t + b * du]).sum();
                            out[(starts[i] + a, starts[j] + b)] += s;
                        }
                    }
                }
                if i != j {
                    for a in 0..di {
                        for b in 0..dj {
                            out[(starts[j] + b, starts[i] + a)] =
                                out[(starts[i] + a, starts[j] + b)];
                        }
                    }
                }
            }
        }
        Ok(out)
    }

    /// `Z = L⁻¹ E_v` by blocks: for each ancestor `u` of `v` (and `v`), `Z_u` (`d_u × d_v`,
    /// column-major).
    fn inverse_columns(&self, v: usize) -> HashMap<usize, Vec<f64>> {
        let dv = self.dims[v];
        let mut z: HashMap<usize, Vec<f64>> = HashMap::new();
        let mut identity = vec![0.0; dv * dv];
        for k in 0..dv {
            identity[k + k * dv] = 1.0;
        }
        z.insert(v, identity);
        let mut cur = Some(v);
        while let Some(u) = cur {
            let col = &self.columns[u];
            let du = self.dims[u];
            let mut zu = z.remove(&u).unwrap_or_else(|| vec![0.0; du * dv]);
            for k in 0..dv {
                forward(&col.data[..du * du], du, &mut zu[k * du..(k + 1) * du]);
            }
            for (r, &o) in col.rows.iter().zip(&col.offsets) {
                let dr = self.dims[*r];
                let b = &col.data[o..o + dr * du];
                let zr = z.entry(*r).or_insert_with(|| vec![0.0; dr * dv]);
                for k in 0..dv {
                    for t in 0..du {
                        let x = zu[t + k * du];
                        if x != 0.0 {
                            for s in 0..dr {
                                zr[s + k * dr] -= b[s + t * dr] * x;
                            }
                        }
                    }
                }
            }
            z.insert(u, zu);
            cur = col.parent;
        }
        z
    }

    /// Takes in the factors of `graph` beyond those of the previous update (the graph must
    /// extend it) and the initial guesses of their new variables from `values`, relinearises
    /// the variables that moved more than the threshold, and updates the factorisation and
    /// the step. `values` may hold other variables; only new ones are read. The
    /// relinearisation test runs every `relinearize_skip` updates, and at every update that
    /// brings no new factor (a request to iterate further).
    ///
    /// Errors: [`PgoError::GraphNotExtended`] when `graph` has fewer factors than were taken
    /// in or the newest of them has other keys; a new variable missing from `values`; a factor that
    /// names a variable twice or cannot be evaluated; [`PgoError::IndefiniteVariable`] when a
    /// variable is not determined by its factors (a free gauge: fix a variable or add a prior).
    /// After an error the optimiser is empty, as after [`clear`](Self::clear).
    pub fn update(
        &mut self,
        graph: &FactorGraph,
        values: &Values,
    ) -> Result<UpdateReport, PgoError> {
        let out = self.update_inner(graph, values);
        if out.is_err() {
            self.clear();
        }
        out
    }

    fn update_inner(
        &mut self,
        graph: &FactorGraph,
        values: &Values,
    ) -> Result<UpdateReport, PgoError> {
        let factors = graph.factors();
        if factors.len() < self.factors.len() {
            return Err(PgoError::GraphNotExtended { factor: factors.len() });
        }
        // The contract is checked where it is cheap: the length above and the keys of the
        // newest factor taken in (a full check would cost O(factors) on every update).
        let newest = self.factors.len().saturating_sub(1);
        for (i, (f, c)) in factors.iter().zip(&self.factors).enumerate().skip(newest) {
            let same = f.keys().len() == c.vars.len()
                && f.keys().iter().zip(&c.vars).all(|(k, v)| match v {
                    Some(v) => self.keys[*v] == *k,
                    None => self.fixed.contains(k),
                });
            if !same {
                return Err(PgoError::GraphNotExtended { factor: i });
            }
        }
        let mut report = UpdateReport::default();
        let first_new = self.factors.len();
        // New variables and factors.
        let n_before = self.keys.len();
        for (fi, f) in factors.iter().enumerate().skip(first_new) {
            let keys = f.keys();
            for (a, k) in keys.iter().enumerate() {
                if keys[..a].contains(k) {
                    return Err(PgoError::RepeatedKey { factor: fi });
                }
            }
            let mut vars = Vec::with_capacity(keys.len());
            let mut dims = Vec::with_capacity(keys.len());
            for k in keys {
                if !self.theta.contains(*k) {
                    let value = values.get_dyn(*k)?;
                    if !self.fixed.contains(k) {
                        let v = self.keys.len();
                        self.keys.push(*k);
                        self.dims.push(value.dim());
                        self.index.insert(*k, v);
                        self.delta.push(vec![0.0; value.dim()]);
                        self.var_factors.push(Vec::new());
                        self.columns.push(Column::default());
                        self.row_users.push(Vec::new());
                        self.dirty.push(true);
                    }
                    self.theta.insert_boxed(*k, value.clone_boxed());
                }
                let v = self.index.get(k).copied();
                vars.push(v);
                dims.push(self.theta.dim(*k)?);
            }
            for v in vars.iter().flatten() {
                self.var_factors[*v].push(fi);
            }
            let m = f.residual_dim();
            let len = m + m * dims.iter().sum::<usize>();
            self.factors.push(FactorCache { vars, dims, m, data: vec![0.0; len], cost: 0.0 });
        }
        for f in &factors[first_new..] {
            if f.noise_model().dim() != f.residual_dim() {
                return Err(PgoError::Factor(slam_core::FactorError::Shape(format!(
                    "residual has dimension {} but the noise model has dimension {}",
                    f.residual_dim(),
                    f.noise_model().dim()
                ))));
            }
        }
        report.new_factors = self.factors.len() - first_new;
        report.new_variables = self.keys.len() - n_before;
        let n = self.keys.len();
        // Relinearisation.
        let mut relin_factor = vec![false; self.factors.len()];
        for f in first_new..self.factors.len() {
            relin_factor[f] = true;
        }
        // An update with nothing new is a request to iterate: it always relinearises.
        let check = self.options.relinearize_skip <= 1
            || first_new == self.factors.len()
            || self.updates.is_multiple_of(self.options.relinearize_skip);
        if check {
            for v in 0..n {
                let step = self.delta[v].iter().fold(0.0f64, |m, x| m.max(x.abs()));
                if step > self.options.relinearize_threshold && step > 0.0 {
                    self.theta.retract(self.keys[v], &self.delta[v])?;
                    self.delta[v].iter_mut().for_each(|x| *x = 0.0);
                    self.dirty[v] = true;
                    report.relinearized_variables += 1;
                    for &f in &self.var_factors[v] {
                        relin_factor[f] = true;
                    }
                }
            }
        }
        self.updates += 1;
        // Linearise; S = their variables.
        let mut in_s = vec![false; n];
        for (fi, flag) in relin_factor.iter().enumerate() {
            if !flag {
                continue;
            }
            let cache = &mut self.factors[fi];
            super::linearize_one(
                factors[fi].as_ref(),
                &self.theta,
                cache.m,
                &cache.dims,
                &mut cache.data,
                &mut cache.cost,
            )?;
            report.linearized_factors += 1;
            for v in cache.vars.iter().flatten() {
                in_s[*v] = true;
            }
        }
        report.linearization_cost = self.factors.iter().map(|f| f.cost).sum();
        // The constrained group: the variables of the new factors.
        let mut last_group = vec![false; n];
        for f in &self.factors[first_new..] {
            for v in f.vars.iter().flatten() {
                last_group[*v] = true;
            }
        }
        // A = S and its ancestors.
        let mut in_a = vec![false; n];
        let mut affected = Vec::new();
        for s in 0..n {
            let mut v = Some(s);
            if !in_s[s] {
                continue;
            }
            while let Some(x) = v {
                if in_a[x] {
                    break;
                }
                in_a[x] = true;
                affected.push(x);
                v = self.columns[x].parent;
            }
        }
        affected.sort_unstable();
        report.eliminated_variables = affected.len();
        if !affected.is_empty() {
            self.reeliminate(&affected, &in_a, &last_group)?;
        }
        report.solved_variables = self.back_substitute(&affected);
        report.model_cost = report.linearization_cost
            - 0.5
                * self.columns.iter().map(|c| c.y.iter().map(|x| x * x).sum::<f64>()).sum::<f64>();
        report.max_step =
            self.delta.iter().flat_map(|d| d.iter()).fold(0.0f64, |m, x| m.max(x.abs()));
        Ok(report)
    }

    /// Re-eliminates the variables `affected` (sorted; `in_a` marks them).
    fn reeliminate(
        &mut self,
        affected: &[usize],
        in_a: &[bool],
        last_group: &[bool],
    ) -> Result<(), PgoError> {
        let mut local = vec![u32::MAX; self.keys.len()];
        for (l, &v) in affected.iter().enumerate() {
            local[v] = l as u32;
        }
        // Drop the old columns of A from the row index.
        for &a in affected {
            let rows = std::mem::take(&mut self.columns[a].rows);
            for r in rows {
                if let Some(p) = self.row_users[r].iter().position(|&c| c == a) {
                    self.row_users[r].swap_remove(p);
                }
            }
        }
        let mut red = Reduced::new(affected.iter().map(|&v| self.dims[v]).collect());
        // H_AA and −g_A from every factor on A (each once).
        let mut seen: Vec<usize> =
            affected.iter().flat_map(|&a| self.var_factors[a].iter().copied()).collect();
        seen.sort_unstable();
        seen.dedup();
        for fi in seen {
            let f = &self.factors[fi];
            let m = f.m;
            let (r, jac) = f.data.split_at(m);
            let mut offs = Vec::with_capacity(f.dims.len());
            let mut o = 0;
            for &d in &f.dims {
                offs.push(o);
                o += m * d;
            }
            for (p, vp) in f.vars.iter().enumerate() {
                let Some(vp) = *vp else { continue };
                let lp = local[vp];
                if lp == u32::MAX {
                    continue;
                }
                let lp = lp as usize;
                let dp = f.dims[p];
                let jp = &jac[offs[p]..offs[p] + m * dp];
                // −Jᵀ r
                for i in 0..dp {
                    let mut s = 0.0;
                    for k in 0..m {
                        s += jp[i * m + k] * r[k];
                    }
                    red.rhs[lp][i] -= s;
                }
                for (q, vq) in f.vars.iter().enumerate() {
                    let Some(vq) = *vq else { continue };
                    let lq = local[vq];
                    if lq == u32::MAX || (lq as usize) < lp {
                        continue;
                    }
                    let lq = lq as usize;
                    let dq = f.dims[q];
                    let jq = &jac[offs[q]..offs[q] + m * dq];
                    let off = if lq == lp { red.diag[lp] } else { red.block(lp, lq) };
                    add_atb(&mut red.arena[off..off + dp * dq], jp, dp, jq, dq, m);
                }
            }
        }
        // The scale of each variable's information, for the pivot test.
        let floors: Vec<f64> = (0..red.dims.len())
            .map(|l| {
                let (d, off) = (red.dims[l], red.diag[l]);
                let max = (0..d).map(|i| red.arena[off + i + i * d]).fold(0.0f64, f64::max);
                PIVOT_RELATIVE_FLOOR * max
            })
            .collect();
        // − Σ_{v ∉ A} L_{Av} L_{Av}ᵀ and − Σ L_{Av} y_v.
        let mut users: Vec<usize> =
            affected.iter().flat_map(|&a| self.row_users[a].iter().copied()).collect();
        users.sort_unstable();
        users.dedup();
        for &u in &users {
            let col = &self.columns[u];
            let d = self.dims[u];
            let picked: Vec<(usize, usize)> = col
                .rows
                .iter()
                .zip(&col.offsets)
                .filter(|(r, _)| in_a[**r])
                .map(|(r, o)| (local[*r] as usize, *o))
                .collect();
            for (x, &(li, oi)) in picked.iter().enumerate() {
                let di = red.dims[li];
                let bi = &col.data[oi..oi + di * d];
                for t in 0..di {
                    let mut s = 0.0;
                    for k in 0..d {
                        s += bi[t + k * di] * col.y[k];
                    }
                    red.rhs[li][t] -= s;
                }
                for &(lj, oj) in &picked[x..] {
                    let dj = red.dims[lj];
                    let bj = &col.data[oj..oj + dj * d];
                    if li == lj {
                        let off = red.diag[li];
                        sub_abt(&mut red.arena[off..off + di * di], bi, di, bi, di, d);
                    } else {
                        let (a, b, ba, bb, ra, rb) = if li < lj {
                            (li, lj, bi, bj, di, dj)
                        } else {
                            (lj, li, bj, bi, dj, di)
                        };
                        let off = red.block(a, b);
                        sub_abt(&mut red.arena[off..off + ra * rb], ba, ra, bb, rb, d);
                    }
                }
            }
        }
        // Minimum-degree elimination, the constrained group last.
        let na = affected.len();
        let mut eliminated = vec![false; na];
        let mut heap = BinaryHeap::new();
        let group = |l: usize| usize::from(last_group[affected[l]]);
        for l in 0..na {
            heap.push(Reverse((group(l), red.adj[l].len(), l)));
        }
        let mut order = Vec::with_capacity(na);
        let mut scratch: Vec<f64> = Vec::new();
        while let Some(Reverse((_, deg, v))) = heap.pop() {
            if eliminated[v] || deg != red.adj[v].len() {
                continue;
            }
            eliminated[v] = true;
            order.push(affected[v]);
            let d = red.dims[v];
            let doff = red.diag[v];
            let mut lvv = red.arena[doff..doff + d * d].to_vec();
            if !cholesky(&mut lvv, d, floors[v]) {
                return Err(PgoError::IndefiniteVariable { key: self.keys[affected[v]] });
            }
            // Neighbours in local-id order (deterministic), each block as L_nv = K_nv L⁻ᵀ.
            let mut nbrs: Vec<(u32, u32)> = red.adj[v].clone();
            nbrs.sort_unstable();
            let mut data = lvv.clone();
            let mut offsets = Vec::with_capacity(nbrs.len());
            let mut rows = Vec::with_capacity(nbrs.len());
            for &(nb, b) in &nbrs {
                let nb = nb as usize;
                let dn = red.dims[nb];
                let off = red.blocks[b as usize];
                // K_nv as dn × d
                scratch.clear();
                scratch.resize(dn * d, 0.0);
                let blk = &red.arena[off..off + dn * d];
                if nb > v {
                    // stored (v, nb): d × dn → transpose
                    for i in 0..d {
                        for j in 0..dn {
                            scratch[j + i * dn] = blk[i + j * d];
                        }
                    }
                } else {
                    scratch.copy_from_slice(blk);
                }
                right_solve_lt(&mut scratch, dn, &lvv, d);
                offsets.push(data.len());
                data.extend_from_slice(&scratch);
                rows.push(affected[nb]);
            }
            let mut y = red.rhs[v].clone();
            forward(&lvv, d, &mut y);
            // Schur complement on the neighbours.
            for (x, &(ni, _)) in nbrs.iter().enumerate() {
                let ni = ni as usize;
                let di = red.dims[ni];
                let (oi, li) = (offsets[x], di * d);
                {
                    let bi = &data[oi..oi + li];
                    for t in 0..di {
                        let mut s = 0.0;
                        for k in 0..d {
                            s += bi[t + k * di] * y[k];
                        }
                        red.rhs[ni][t] -= s;
                    }
                }
                for (z, &(nj, _)) in nbrs.iter().enumerate().skip(x) {
                    let nj = nj as usize;
                    let dj = red.dims[nj];
                    let oj = offsets[z];
                    let off = if ni == nj { red.diag[ni] } else { red.block(ni, nj) };
                    let (bi, bj) = (&data[oi..oi + li], &data[oj..oj + dj * d]);
                    sub_abt(&mut red.arena[off..off + di * dj], bi, di, bj, dj, d);
                }
            }
            for &(nb, _) in &nbrs {
                let list = &mut red.adj[nb as usize];
                if let Some(p) = list.iter().position(|&(o, _)| o as usize == v) {
                    list.swap_remove(p);
                }
                let nb = nb as usize;
                heap.push(Reverse((group(nb), red.adj[nb].len(), nb)));
            }
            red.adj[v].clear();
            let var = affected[v];
            let pos = self.next_pos;
            self.next_pos += 1;
            self.columns[var] = Column { pos, rows, data, offsets, y, parent: None };
        }
        // Parents and the row index of the new columns; parents of the old columns that hung
        // from A.
        for &a in &order {
            let rows = self.columns[a].rows.clone();
            let parent = rows.iter().copied().min_by_key(|r| self.columns[*r].pos);
            self.columns[a].parent = parent;
            for r in rows {
                self.row_users[r].push(a);
            }
        }
        for &u in &users {
            if self.columns[u].parent.is_some_and(|p| in_a[p]) {
                let parent =
                    self.columns[u].rows.iter().copied().min_by_key(|r| self.columns[*r].pos);
                self.columns[u].parent = parent;
            }
        }
        self.order.retain(|v| !in_a[*v]);
        self.order.extend(order);
        Ok(())
    }

    /// `Δ` from the root down; returns how many columns were solved.
    ///
    /// A column is solved again when it is in `A` or a variable of its rows moved; those are
    /// found from the rows' users (`row_users`), not by scanning every column, and solved in
    /// decreasing position (a row is an ancestor, so it comes first): the same columns in the
    /// same order as a scan of the whole order, at the cost of the columns touched.
    fn back_substitute(&mut self, affected: &[usize]) -> usize {
        let n = self.keys.len();
        let mut queued = vec![false; n];
        let mut heap: BinaryHeap<(u64, usize)> = BinaryHeap::with_capacity(affected.len());
        for &v in affected {
            queued[v] = true;
            heap.push((self.columns[v].pos, v));
        }
        let mut solved = 0;
        let thr = self.options.wildfire_threshold;
        let mut x = Vec::new();
        while let Some((_, v)) = heap.pop() {
            let col = &self.columns[v];
            solved += 1;
            let d = self.dims[v];
            x.clear();
            x.extend_from_slice(&col.y);
            for (r, &o) in col.rows.iter().zip(&col.offsets) {
                let dr = self.dims[*r];
                let b = &col.data[o..o + dr * d];
                let dl = &self.delta[*r];
                match (dr, d) {
                    (3, 3) => sub_btx_fixed::<3>(&mut x, b, dl),
                    (6, 6) => sub_btx_fixed::<6>(&mut x, b, dl),
                    _ => {
                        for k in 0..d {
                            let mut s = 0.0;
                            for t in 0..dr {
                                s += b[t + k * dr] * dl[t];
                            }
                            x[k] -= s;
                        }
                    }
                }
            }
            backward(&col.data[..d * d], d, &mut x);
            let change =
                x.iter().zip(&self.delta[v]).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            if change > thr || (thr == 0.0 && change != 0.0) {
                for &c in &self.row_users[v] {
                    if !queued[c] {
                        queued[c] = true;
                        heap.push((self.columns[c].pos, c));
                    }
                }
            }
            if change != 0.0 {
                self.dirty[v] = true;
            }
            self.delta[v].copy_from_slice(&x);
        }
        solved
    }

    /// Relinearises every variable that moved more than `tolerance` and updates (wildfire
    /// off), until the largest step is at most `tolerance` or `max_iterations` updates ran:
    /// Gauss–Newton iterations on the incremental factorisation, each re-eliminating only the
    /// variables that moved. New factors of `graph` are taken in by the first. Returns the
    /// last update's report.
    pub fn converge(
        &mut self,
        graph: &FactorGraph,
        values: &Values,
        tolerance: f64,
        max_iterations: usize,
    ) -> Result<UpdateReport, PgoError> {
        let saved = self.options.clone();
        self.options.relinearize_threshold = tolerance;
        self.options.relinearize_skip = 1;
        self.options.wildfire_threshold = 0.0;
        let mut report = self.update(graph, values);
        for _ in 1..max_iterations {
            match &report {
                Ok(r) if r.max_step > tolerance => report = self.update(graph, values),
                _ => break,
            }
        }
        self.options = saved;
        report
    }
}

impl GraphOptimizer for IncrementalOptimizer {
    type Error = PgoError;
    /// An [`update`](IncrementalOptimizer::update) with `graph` (from scratch when `graph` does
    /// not extend the previous update's), then the estimate written into `values`: the
    /// variables whose estimate changed since the previous call (all of them when `values`
    /// holds fewer variables than the optimiser, such as a fresh copy), so a caller that passes
    /// the same `values` every time has the whole estimate there. The summary's
    /// `initial_cost` is the cost at the linearisation point, `final_cost` the linear model's
    /// at the estimate, one iteration; the termination is `StepSize` when no variable's step
    /// exceeds the relinearisation threshold (a fixed point to within it) and
    /// `MaxIterations` otherwise.
    fn is_incremental(&self) -> bool {
        true
    }
    /// [`IncrementalOptimizer::joint_marginal`]: blocks of `H⁻¹` at the linearisation point.
    fn joint_marginal(&self, keys: &[KeyId]) -> Result<Option<nalgebra::DMatrix<f64>>, PgoError> {
        IncrementalOptimizer::joint_marginal(self, keys).map(Some)
    }
    fn optimize(
        &mut self,
        graph: &FactorGraph,
        values: &mut Values,
    ) -> Result<OptimizationSummary, PgoError> {
        let report = match self.update(graph, values) {
            Ok(r) => r,
            Err(PgoError::GraphNotExtended { .. }) => self.update(graph, values)?,
            Err(e) => return Err(e),
        };
        if values.len() < self.theta.len() {
            self.write_estimate(values);
            self.dirty.iter_mut().for_each(|d| *d = false);
        } else {
            for v in 0..self.keys.len() {
                if !std::mem::take(&mut self.dirty[v]) {
                    continue;
                }
                // θ ⊕ Δ written over the caller's value in place (no allocation per variable)
                let key = self.keys[v];
                let theta = self.theta.get_dyn(key)?;
                let mut in_place = false;
                if let Some(dst) = values.get_dyn_mut(key)
                    && dst.assign_from(theta)
                {
                    dst.retract_in_place(&self.delta[v]);
                    in_place = true;
                }
                if !in_place {
                    values.insert_boxed(key, self.estimate_of(key)?);
                }
            }
        }
        let termination = if report.max_step <= self.options.relinearize_threshold {
            Termination::StepSize
        } else {
            Termination::MaxIterations
        };
        Ok(OptimizationSummary {
            initial_cost: report.linearization_cost,
            final_cost: report.model_cost,
            iterations: 1,
            termination,
        })
    }
}
