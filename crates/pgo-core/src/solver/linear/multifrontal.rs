//! A multifrontal numeric Cholesky factorisation on faer's supernodal symbolic structure,
//! parallel over independent subtrees of the supernodal elimination tree and bit-identical
//! whatever the thread count.
//!
//! faer's own supernodal factorisation is left-looking and visits the supernodes one after
//! another: each gathers the updates of all its descendants, so the work at the top of the
//! tree (the separators of a pose graph, where most of the flops are) cannot start before the
//! whole tree below is done, and two threads only help inside the dense kernels of one
//! supernode (which on pose graphs are too small to split; measured slower, see `linear.rs`).
//! The multifrontal form does the same arithmetic in the other direction: supernode `s`
//!
//! 1. takes its columns of `A` and adds (*extend-add*) the update matrices `U_c` of its
//!    children, in ascending child order, into its frontal matrix
//!    `F = [F₁₁ ·; F₂₁ F₂₂]` (rows: its own columns, then its off-diagonal pattern);
//! 2. factorises `F₁₁ = L₁₁ L₁₁ᵀ` (dense Cholesky) and solves `L₂₁ = F₂₁ L₁₁⁻ᵀ`; `[L₁₁; L₂₁]`
//!    is its block of the factor, in faer's layout, so faer's triangular solves and the
//!    marginals read it unchanged;
//! 3. leaves `U_s = F₂₂ − L₂₁ L₂₁ᵀ` (lower triangle) for its parent.
//!
//! A supernode reads nothing but its own columns of `A` and its children's `U`, and every sum
//! is formed in an order fixed by the tree, so the result does not depend on which thread ran
//! which subtree. The schedule (module docs of [`Schedule`]) hands whole subtrees to the
//! threads and runs the few supernodes above them afterwards, in order.
//!
//! This is the method of Duff & Reid (1983) and of CHOLMOD's and MUMPS's parallel factorisations;
//! GTSAM's multifrontal elimination over its Bayes tree is the same computation.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    LltError, LltRegularization, cholesky_in_place, cholesky_in_place_scratch,
};
use faer::linalg::matmul::triangular::{BlockStructure, matmul};
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Accum, MatMut, MatRef, Par};
use pulp::{Arch, Simd, WithSimd};
use std::collections::{BinaryHeap, HashSet};

use rayon::prelude::*;

use super::FactorLayout;

/// Supernodes whose estimated work is below this share of the total are not split further
/// when the schedule looks for independent subtrees.
const MIN_SPLIT_SHARE: f64 = 1.0 / 64.0;

/// The symbolic data the multifrontal factorisation needs beyond faer's supernodal layout:
/// the supernodal tree, where each child's update lands in its parent, where each entry of
/// `A` lands in the factor, the schedule and where each update matrix lives.
#[derive(Clone, Debug)]
pub(crate) struct Multifrontal {
    layout: FactorLayout,
    /// Children of each supernode, ascending.
    children: Vec<Vec<usize>>,
    /// For each supernode `c` with a parent `p`, the position of each of `c`'s pattern rows
    /// among `p`'s frontal rows (its own columns first, then its pattern); concatenated as
    /// `layout.rows`, so `rel[layout.row_ptr[c]..layout.row_ptr[c + 1]]`.
    rel: Vec<usize>,
    /// The same positions as runs `(first row, first position, length)` of consecutive rows
    /// landing on consecutive positions (pose graphs' variables are blocks of 3 or 6 rows),
    /// so the extend-add adds slices; supernode `c`'s at `runs[run_ptr[c]..run_ptr[c + 1]]`.
    runs: Vec<(usize, usize, usize)>,
    run_ptr: Vec<usize>,
    /// Start of each supernode's update matrix `U` (pattern × pattern, column-major) in the
    /// update arena. Updates whose lifetimes do not overlap share space (module docs of
    /// [`Schedule`]).
    u_off: Vec<usize>,
    /// For each stored entry of `A` (lower CSC, column by column), its position in the value
    /// array of the factor.
    a_target: Vec<usize>,
    /// The first entry of `A` of each supernode's columns, and `A`'s length at the end.
    a_ptr: Vec<usize>,
    schedule: Schedule,
    /// Each supernode's place in its task's list (or in the top's).
    place: Vec<usize>,
    /// Each supernode's pattern as runs `(supernode t, first row within t, length)` of
    /// consecutive rows of one ancestor, for the backward solve's gathers; supernode `s`'s
    /// at `gather_runs[gather_ptr[s]..gather_ptr[s + 1]]`.
    gather_runs: Vec<(usize, usize, usize)>,
    gather_ptr: Vec<usize>,
    /// Start of each supernode's update vector (one per pattern row) in the work space of
    /// [`Self::solve_in_place`], and its length at the end.
    w_ptr: Vec<usize>,
}

/// Which supernodes run where. `tasks` are disjoint unions of subtrees, each listed in
/// postorder (children before parents), processed in parallel, heaviest first; `top` holds
/// the remaining supernodes (ancestors of the tasks' roots), processed afterwards in
/// ascending order (children first again) on the calling thread.
///
/// The update matrices live in one arena, cut into one region per task and one for the top
/// (`regions`, in that order, ending with the arena's length). Within a region, an update
/// lives from its supernode's step until its parent's and its space is then reused (first
/// fit, planned once per structure): processing a subtree in postorder keeps few alive.
#[derive(Clone, Debug, Default)]
struct Schedule {
    tasks: Vec<Vec<usize>>,
    top: Vec<usize>,
    regions: Vec<usize>,
}

impl Multifrontal {
    /// The tree, relative indices and schedule for the factor `layout` of the lower CSC
    /// pattern `(a_col_ptr, a_row_idx)`, planned for `threads` threads. `None` if the
    /// layout lacks a property the method relies on (every child's pattern within its
    /// parent's rows, every entry of `A` within the factor's pattern); faer's own
    /// factorisation is then used.
    pub(crate) fn new(
        layout: FactorLayout,
        a_col_ptr: &[usize],
        a_row_idx: &[usize],
        threads: usize,
    ) -> Option<Self> {
        let ns = layout.n_supernodes();
        let mut parent = vec![usize::MAX; ns];
        let mut children = vec![Vec::new(); ns];
        let mut rel = Vec::with_capacity(layout.rows.len());
        let mut runs = Vec::new();
        let mut run_ptr = vec![0];
        for c in 0..ns {
            let start = rel.len();
            let pattern = layout.pattern(c);
            let Some(&first) = pattern.first() else {
                run_ptr.push(runs.len());
                continue;
            };
            let p = layout.supernode_of[first];
            if p <= c {
                return None;
            }
            parent[c] = p;
            children[p].push(c);
            let (pb, pe) = (layout.begin[p], layout.begin[p + 1]);
            let p_pattern = layout.pattern(p);
            // Both lists ascend: one merge walk.
            let mut k = 0;
            for &r in pattern {
                if r < pe {
                    rel.push(r - pb);
                    continue;
                }
                while k < p_pattern.len() && p_pattern[k] < r {
                    k += 1;
                }
                if k == p_pattern.len() || p_pattern[k] != r {
                    return None;
                }
                rel.push(pe - pb + k);
            }
            // (Row 0 always starts a run: no run of an earlier supernode ends at row 0.)
            for (i, &r) in rel[start..].iter().enumerate() {
                match runs.last_mut() {
                    Some((i0, r0, len)) if i > 0 && *i0 + *len == i && *r0 + *len == r => {
                        *len += 1;
                    }
                    _ => runs.push((i, r, 1)),
                }
            }
            run_ptr.push(runs.len());
        }
        let n = layout.supernode_of.len();
        if a_col_ptr.len() != n + 1 {
            return None;
        }
        let mut a_target = Vec::with_capacity(a_row_idx.len());
        let mut a_ptr = Vec::with_capacity(ns + 1);
        for s in 0..ns {
            let (b, e) = (layout.begin[s], layout.begin[s + 1]);
            a_ptr.push(a_col_ptr[b]);
            let pattern = layout.pattern(s);
            let m = e - b + pattern.len();
            for j in b..e {
                let column = layout.val_ptr[s] + (j - b) * m;
                // Rows ascend in both A's column and the pattern: one merge walk.
                let mut k = 0;
                for &i in &a_row_idx[a_col_ptr[j]..a_col_ptr[j + 1]] {
                    if i < j {
                        return None;
                    }
                    if i < e {
                        a_target.push(column + i - b);
                        continue;
                    }
                    while k < pattern.len() && pattern[k] < i {
                        k += 1;
                    }
                    if k == pattern.len() || pattern[k] != i {
                        return None;
                    }
                    a_target.push(column + e - b + k);
                }
            }
        }
        a_ptr.push(a_col_ptr[n]);
        let mut schedule = Schedule::plan(&layout, &parent, &children, threads);
        let sizes: Vec<usize> = (0..ns).map(|s| layout.pattern(s).len().pow(2)).collect();
        let mut u_off = vec![0; ns];
        schedule.regions.push(0);
        for nodes in schedule.tasks.iter().chain(std::iter::once(&schedule.top)) {
            let base = schedule.regions[schedule.regions.len() - 1];
            let len = plan_arena(nodes, &children, &sizes, base, &mut u_off);
            schedule.regions.push(base + len);
        }
        let mut place = vec![0; ns];
        for nodes in schedule.tasks.iter().chain(std::iter::once(&schedule.top)) {
            for (k, &s) in nodes.iter().enumerate() {
                place[s] = k;
            }
        }
        let mut gather_runs: Vec<(usize, usize, usize)> = Vec::new();
        let mut gather_ptr = Vec::with_capacity(ns + 1);
        gather_ptr.push(0);
        for s in 0..ns {
            let mut previous = usize::MAX;
            for &r in layout.pattern(s) {
                let t = layout.supernode_of[r];
                let local = r - layout.begin[t];
                match gather_runs.last_mut() {
                    Some((rt, start, len))
                        if previous != usize::MAX && *rt == t && *start + *len == local =>
                    {
                        *len += 1;
                    }
                    _ => gather_runs.push((t, local, 1)),
                }
                previous = r;
            }
            gather_ptr.push(gather_runs.len());
        }
        let mut w_ptr = Vec::with_capacity(ns + 1);
        w_ptr.push(0);
        for s in 0..ns {
            w_ptr.push(w_ptr[s] + layout.pattern(s).len());
        }
        Some(Self {
            layout,
            children,
            rel,
            runs,
            run_ptr,
            u_off,
            a_target,
            a_ptr,
            schedule,
            place,
            gather_runs,
            gather_ptr,
            w_ptr,
        })
    }

    /// Number of subtree bundles run in parallel (0 when planned for one thread).
    #[cfg(test)]
    pub(crate) fn parallel_tasks(&self) -> usize {
        self.schedule.tasks.len()
    }

    /// Length of the work space [`Self::solve_in_place`] needs.
    pub(crate) fn solve_work_len(&self) -> usize {
        self.w_ptr[self.w_ptr.len() - 1]
    }

    /// Solves `L Lᵀ x = b` in place (`x` holds `b` on entry) with the factor `l_values` of
    /// [`Self::factorize`], with the same schedule: the forward solve `L y = b` bottom-up,
    /// each supernode adding its children's update vectors (in ascending child order, as the
    /// factorisation adds their update matrices) and passing `−L₂₁ y_s` up; the backward solve
    /// `Lᵀ x = y` top-down, each supernode gathering its ancestors' values. Sums are formed
    /// in orders fixed by the tree, so the result does not depend on the thread count.
    pub(crate) fn solve_in_place(&self, l_values: &[f64], x: &mut [f64], work: &mut [f64]) {
        let lay = &self.layout;
        let sched = &self.schedule;
        let parallel = sched.tasks.len() > 1;
        // Forward: per supernode its part of x and its update vector.
        {
            let mut xs = split_blocks(x, &lay.begin);
            let mut ws = split_blocks(work, &self.w_ptr);
            let mut take = |nodes: &[usize]| -> Vec<Step<'_>> {
                nodes
                    .iter()
                    .map(|&s| Step {
                        s,
                        x: xs[s].take().unwrap_or_default(),
                        w: ws[s].take().unwrap_or_default(),
                    })
                    .collect()
            };
            let mut tasks: Vec<Vec<Step<'_>>> = sched.tasks.iter().map(|n| take(n)).collect();
            let mut top = take(&sched.top);
            let forward = |steps: &mut Vec<Step<'_>>| {
                for k in 0..steps.len() {
                    let (done, rest) = steps.split_at_mut(k);
                    self.forward_step(l_values, &mut rest[0], |c| done[self.place[c]].w);
                }
            };
            if parallel {
                tasks.par_iter_mut().for_each(forward);
            } else {
                tasks.iter_mut().for_each(forward);
            }
            // The top's children may be tasks' roots: look them up by supernode.
            let mut roots: Vec<Option<&[f64]>> = vec![None; lay.n_supernodes()];
            for step in tasks.iter().flatten() {
                roots[step.s] = Some(&*step.w);
            }
            for k in 0..top.len() {
                let (done, rest) = top.split_at_mut(k);
                let step = &mut rest[0];
                self.forward_step(l_values, step, |c| {
                    roots[c].unwrap_or_else(|| done[self.place[c]].w)
                });
            }
        }
        // Backward: the top first (descending), then the tasks, each in reverse postorder.
        let mut xs = split_blocks(x, &lay.begin);
        let mut take = |nodes: &[usize]| -> Vec<(usize, &mut [f64])> {
            nodes.iter().map(|&s| (s, xs[s].take().unwrap_or_default())).collect()
        };
        let mut tasks: Vec<Vec<(usize, &mut [f64])>> =
            sched.tasks.iter().map(|n| take(n)).collect();
        let mut top = take(&sched.top);
        let mut gather = Vec::new();
        for k in (0..top.len()).rev() {
            let (rest, done) = top.split_at_mut(k + 1);
            let (s, xs) = &mut rest[k];
            self.backward_step(l_values, *s, xs, &mut gather, |t| &*done[self.place[t] - k - 1].1);
        }
        let top: Vec<Option<&[f64]>> = {
            let mut by_node = vec![None; lay.n_supernodes()];
            for (s, xs) in &top {
                by_node[*s] = Some(&**xs);
            }
            by_node
        };
        let backward = |steps: &mut Vec<(usize, &mut [f64])>| {
            let mut gather = Vec::new();
            for k in (0..steps.len()).rev() {
                let (rest, done) = steps.split_at_mut(k + 1);
                let (s, xs) = &mut rest[k];
                self.backward_step(l_values, *s, xs, &mut gather, |t| {
                    top[t].unwrap_or_else(|| &*done[self.place[t] - k - 1].1)
                });
            }
        };
        if parallel {
            tasks.par_iter_mut().for_each(backward);
        } else {
            tasks.iter_mut().for_each(backward);
        }
    }

    /// One supernode of the forward solve: `y_s = L₁₁⁻¹ (b_s + Σ children's updates)`, and its
    /// own update `w_s = Σ children's updates (pattern rows) − L₂₁ y_s`. `child(c)` is child
    /// `c`'s update vector.
    fn forward_step<'c>(
        &self,
        l_values: &[f64],
        step: &mut Step<'_>,
        child: impl Fn(usize) -> &'c [f64],
    ) {
        let lay = &self.layout;
        let s = step.s;
        let ncols = lay.begin[s + 1] - lay.begin[s];
        let p = lay.pattern(s).len();
        step.w.fill(0.0);
        for &c in &self.children[s] {
            let wc = child(c);
            for &(i0, r0, len) in &self.runs[self.run_ptr[c]..self.run_ptr[c + 1]] {
                // The part of the run on the supernode's own columns, then the rest.
                let own = ncols.saturating_sub(r0).min(len);
                add(&mut step.x[r0.min(ncols)..][..own], &wc[i0..i0 + own]);
                if own < len {
                    add(&mut step.w[r0 + own - ncols..][..len - own], &wc[i0 + own..i0 + len]);
                }
            }
        }
        // y_s = L₁₁⁻¹ x_s and w_s −= L₂₁ y_s, one pass over the block's columns (each
        // contiguous: the diagonal entry, the rest of L₁₁'s column, then L₂₁'s).
        let block = &l_values[lay.val_ptr[s]..lay.val_ptr[s + 1]];
        Arch::new().dispatch(ForwardBlock { block, x: step.x, w: step.w, m: ncols + p });
    }

    /// One supernode of the backward solve: `x_s = L₁₁⁻ᵀ (y_s − L₂₁ᵀ x_pattern)`, where
    /// `ancestor(t)` is the solved part of `x` of supernode `t`.
    fn backward_step<'c>(
        &self,
        l_values: &[f64],
        s: usize,
        xs: &mut [f64],
        gather: &mut Vec<f64>,
        ancestor: impl Fn(usize) -> &'c [f64],
    ) {
        let lay = &self.layout;
        let ncols = lay.begin[s + 1] - lay.begin[s];
        let pattern = lay.pattern(s);
        gather.clear();
        for &(t, start, len) in &self.gather_runs[self.gather_ptr[s]..self.gather_ptr[s + 1]] {
            gather.extend_from_slice(&ancestor(t)[start..start + len]);
        }
        // x_j = (y_j − L₁₁[j+1.., j]ᵀ x_{j+1..} − L₂₁[.., j]ᵀ x_pattern) / L_jj, columns
        // descending: one pass over the block.
        let block = &l_values[lay.val_ptr[s]..lay.val_ptr[s + 1]];
        Arch::new().dispatch(BackwardBlock {
            block,
            x: xs,
            gathered: gather,
            m: ncols + pattern.len(),
        });
    }

    /// Length of the update arena [`Self::factorize`] needs.
    pub(crate) fn arena_len(&self) -> usize {
        self.schedule.regions.last().copied().unwrap_or(0)
    }

    /// `A + λI = L Lᵀ`: writes `L` into `l_values` (faer's supernodal layout, the strict upper
    /// triangles of the diagonal blocks zero), with `arena` (of [`Self::arena_len`]) as work
    /// space. On a non-positive pivot returns the smallest column index at which one was met.
    pub(crate) fn factorize(
        &self,
        a_values: &[f64],
        lambda: f64,
        l_values: &mut [f64],
        arena: &mut [f64],
    ) -> Result<(), usize> {
        let sched = &self.schedule;
        // One mutable block of the factor per supernode, handed to the step that writes it.
        let mut l_blocks = split_blocks(l_values, &self.layout.val_ptr);
        let mut take = |nodes: &[usize]| -> Nodes<'_> {
            nodes.iter().map(|&s| (s, l_blocks[s].take().unwrap_or_default())).collect()
        };
        let mut tasks: Vec<(Nodes<'_>, usize)> =
            sched.tasks.iter().zip(&sched.regions).map(|(nodes, &b)| (take(nodes), b)).collect();
        let mut top = take(&sched.top);
        let mut poisoned = HashSet::new();
        let failure = {
            let mut regions = split_blocks(arena, &sched.regions);
            let mut work: Vec<_> = tasks
                .iter_mut()
                .zip(regions.iter_mut())
                .map(|((nodes, base), region)| (nodes, *base, region.take().unwrap_or_default()))
                .collect();
            type Work<'w, 'l> = (&'w mut Nodes<'l>, usize, &'l mut [f64]);
            let run = |(nodes, base, region): &mut Work<'_, '_>| {
                let mut poisoned = HashSet::new();
                let failure = self.run(a_values, lambda, nodes, region, *base, &mut poisoned);
                (failure, poisoned)
            };
            let results: Vec<(Option<usize>, HashSet<usize>)> = if work.len() > 1 {
                work.par_iter_mut().map(run).collect()
            } else {
                work.iter_mut().map(run).collect()
            };
            let mut failure = None;
            for (f, p) in results {
                failure = min_option(failure, f);
                poisoned.extend(p);
            }
            failure
        };
        // The top reads the tasks' roots' updates: it gets the whole arena.
        let top_failure = self.run(a_values, lambda, &mut top, arena, 0, &mut poisoned);
        min_option(failure, top_failure).map_or(Ok(()), Err)
    }

    /// Factorises the supernodes `nodes` (with their blocks of `L`) in the given order, each
    /// one's children before it, with their updates in `region`, which starts at `base` of
    /// the arena.
    ///
    /// A supernode whose pivot is not positive is added to `poisoned`, and so is every
    /// supernode above a poisoned child (it is skipped). Returns the first column of the
    /// smallest failing supernode that was not skipped: across all runs, the smallest of
    /// these is the column at which this factorisation run in ascending supernode order
    /// would stop, so the report does not depend on the schedule.
    fn run(
        &self,
        a_values: &[f64],
        lambda: f64,
        nodes: &mut [(usize, &mut [f64])],
        region: &mut [f64],
        base: usize,
        poisoned: &mut HashSet<usize>,
    ) -> Option<usize> {
        let mut failure = None;
        let lay = &self.layout;
        let max_cols = nodes.iter().map(|(s, _)| lay.begin[s + 1] - lay.begin[*s]).max()?;
        let mut buffer = MemBuffer::new(cholesky_in_place_scratch::<f64>(
            max_cols,
            Par::Seq,
            Default::default(),
        ));
        for (s, l) in nodes.iter_mut() {
            let s = *s;
            if !poisoned.is_empty() && self.children[s].iter().any(|c| poisoned.contains(c)) {
                poisoned.insert(s);
                continue;
            }
            let (b, e) = (lay.begin[s], lay.begin[s + 1]);
            let ncols = e - b;
            let p = lay.pattern(s).len();
            let m = ncols + p;
            let val_base = lay.val_ptr[s];
            let off = self.u_off[s] - base;
            let (left, rest) = region.split_at_mut(off);
            let (u, right) = rest.split_at_mut(p * p);
            // 1. F₁₁, F₂₁ from A and the children's updates' columns that land there.
            l.fill(0.0);
            for k in self.a_ptr[s]..self.a_ptr[s + 1] {
                l[self.a_target[k] - val_base] = a_values[k];
            }
            if lambda != 0.0 {
                for j in 0..ncols {
                    l[j * m + j] += lambda;
                }
            }
            let child_update = |c: usize| {
                let pc = lay.pattern(c).len();
                let at = self.u_off[c] - base;
                let child: &[f64] = if at < off {
                    &left[at..at + pc * pc]
                } else {
                    &right[at - off - p * p..][..pc * pc]
                };
                let rel = &self.rel[lay.row_ptr[c]..lay.row_ptr[c + 1]];
                let runs = &self.runs[self.run_ptr[c]..self.run_ptr[c + 1]];
                // Columns landing on the supernode's own columns come first.
                (child, rel, runs, rel.partition_point(|&r| r < ncols))
            };
            for &c in &self.children[s] {
                let (child, rel, runs, own) = child_update(c);
                extend_add(child, rel, runs, 0..own, l, m, 0);
            }
            // 2. L₁₁ and L₂₁.
            let mut f = MatMut::from_column_major_slice_mut(l, m, ncols);
            let (mut top, mut bottom) = f.rb_mut().split_at_row_mut(ncols);
            if let Err(LltError::NonPositivePivot { index }) = cholesky_in_place(
                top.rb_mut(),
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut buffer),
                Default::default(),
            ) {
                poisoned.insert(s);
                failure = min_option(failure, Some(b + index));
                continue;
            }
            // faer's dense Cholesky uses the strict upper triangle as work space; it is not
            // part of L.
            for j in 1..ncols {
                for i in 0..j {
                    top[(i, j)] = 0.0;
                }
            }
            solve_lower_triangular_in_place(top.rb(), bottom.rb_mut().transpose_mut(), Par::Seq);
            // 3. U = −L₂₁ L₂₁ᵀ (lower triangle) plus the children's columns that land there.
            if p > 0 {
                let l21: MatRef<'_, f64> = bottom.rb();
                matmul(
                    MatMut::from_column_major_slice_mut(&mut *u, p, p),
                    BlockStructure::TriangularLower,
                    Accum::Replace,
                    l21,
                    BlockStructure::Rectangular,
                    l21.transpose(),
                    BlockStructure::Rectangular,
                    -1.0,
                    Par::Seq,
                );
                for &c in &self.children[s] {
                    let (child, rel, runs, own) = child_update(c);
                    extend_add(child, rel, runs, own..rel.len(), u, p, ncols);
                }
            }
        }
        failure
    }
}

/// The smaller of two optional values (`None` counts as larger than any value).
fn min_option(a: Option<usize>, b: Option<usize>) -> Option<usize> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// A supernode of the forward solve: its part of `x` and its update vector.
struct Step<'a> {
    s: usize,
    x: &'a mut [f64],
    w: &'a mut [f64],
}

/// Supernodes to factorise, each with its block of the factor.
type Nodes<'a> = Vec<(usize, &'a mut [f64])>;

/// Places the updates of `nodes` (processed in that order; an update is freed once its parent
/// is processed, if it was placed here) in a region starting at `base`: first fit in a list
/// of free intervals. Writes the offsets into `u_off` and returns the region's length.
fn plan_arena(
    nodes: &[usize],
    children: &[Vec<usize>],
    sizes: &[usize],
    base: usize,
    u_off: &mut [usize],
) -> usize {
    let mut placed = vec![false; sizes.len()];
    // Free intervals (start, length), ascending and not touching one another.
    let mut free: Vec<(usize, usize)> = Vec::new();
    let mut end = 0;
    for &s in nodes {
        let need = sizes[s];
        let at = if need == 0 {
            0
        } else if let Some(i) = free.iter().position(|&(_, len)| len >= need) {
            let (start, len) = free[i];
            if len == need {
                free.remove(i);
            } else {
                free[i] = (start + need, len - need);
            }
            start
        } else if let Some(&(start, _)) = free.last().filter(|&&(st, len)| st + len == end) {
            free.pop();
            end = start + need;
            start
        } else {
            end += need;
            end - need
        };
        u_off[s] = base + at;
        placed[s] = true;
        for &c in &children[s] {
            if sizes[c] > 0 && placed[c] {
                release(&mut free, u_off[c] - base, sizes[c]);
            }
        }
    }
    end
}

/// Returns `[start, start + len)` to the free list, merging it with its neighbours.
fn release(free: &mut Vec<(usize, usize)>, start: usize, len: usize) {
    let i = free.partition_point(|&(s, _)| s < start);
    free.insert(i, (start, len));
    if i + 1 < free.len() && free[i].0 + free[i].1 == free[i + 1].0 {
        free[i].1 += free[i + 1].1;
        free.remove(i + 1);
    }
    if i > 0 && free[i - 1].0 + free[i - 1].1 == free[i].0 {
        free[i - 1].1 += free[i].1;
        free.remove(i);
    }
}

/// Adds the columns `columns` of the lower triangle of a child's update `u` (`p_c × p_c`,
/// column-major), whose rows land at `rel` (as `runs`) among the parent's frontal rows, to
/// `dst`, the part of the parent's front (leading dimension `ld`) whose row and column
/// positions start at `shift`.
fn extend_add(
    u: &[f64],
    rel: &[usize],
    runs: &[(usize, usize, usize)],
    columns: std::ops::Range<usize>,
    dst: &mut [f64],
    ld: usize,
    shift: usize,
) {
    Arch::new().dispatch(ExtendAdd { u, rel, runs, columns, dst, ld, shift });
}

/// The kernel of [`extend_add`], compiled for the instruction sets `pulp` dispatches to.
struct ExtendAdd<'a> {
    u: &'a [f64],
    rel: &'a [usize],
    runs: &'a [(usize, usize, usize)],
    columns: std::ops::Range<usize>,
    dst: &'a mut [f64],
    ld: usize,
    shift: usize,
}

impl WithSimd for ExtendAdd<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, _simd: S) {
        let Self { u, rel, runs, columns, dst, ld, shift } = self;
        let pc = rel.len();
        for j in columns {
            let col = &u[j * pc..(j + 1) * pc];
            let out = &mut dst[(rel[j] - shift) * ld..(rel[j] - shift + 1) * ld];
            // Rows j.. of the column: the runs ending after j, the first one cut at j.
            let first = runs.partition_point(|&(i0, _, len)| i0 + len <= j);
            for &(i0, r0, len) in &runs[first..] {
                let a = i0.max(j);
                let target = r0 + (a - i0) - shift;
                let n = i0 + len - a;
                add(&mut out[target..target + n], &col[a..a + n]);
            }
        }
    }
}

/// One supernode's block of the forward solve: `y = L₁₁⁻¹ x` in place and `w −= L₂₁ y`, in
/// one pass over the block's columns (each contiguous: the diagonal entry, the rest of
/// `L₁₁`'s column, then `L₂₁`'s); `m` is the block's number of rows.
struct ForwardBlock<'a> {
    block: &'a [f64],
    x: &'a mut [f64],
    w: &'a mut [f64],
    m: usize,
}

impl WithSimd for ForwardBlock<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, _simd: S) {
        let Self { block, x, w, m } = self;
        let ncols = x.len();
        for j in 0..ncols {
            let col = &block[j * m..(j + 1) * m];
            let yj = x[j] / col[j];
            x[j] = yj;
            axpy(&mut x[j + 1..], &col[j + 1..ncols], -yj);
            axpy(w, &col[ncols..], -yj);
        }
    }
}

/// One supernode's block of the backward solve: `x_j = (y_j − L₁₁[j+1.., j]ᵀ x_{j+1..} −
/// L₂₁[.., j]ᵀ x_pattern) / L_jj` for the columns in descending order (`x` holds `y` on
/// entry, `gathered` the pattern rows' solution).
struct BackwardBlock<'a> {
    block: &'a [f64],
    x: &'a mut [f64],
    gathered: &'a [f64],
    m: usize,
}

impl WithSimd for BackwardBlock<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, _simd: S) {
        let Self { block, x, gathered, m } = self;
        let ncols = x.len();
        for j in (0..ncols).rev() {
            let col = &block[j * m..(j + 1) * m];
            let v = x[j] - dot(&col[j + 1..ncols], &x[j + 1..]) - dot(&col[ncols..], gathered);
            x[j] = v / col[j];
        }
    }
}

/// Splits `values` at the offsets `ptr` (ascending, from 0 to `values.len()`) into one
/// mutable block per interval.
fn split_blocks<'a>(values: &'a mut [f64], ptr: &[usize]) -> Vec<Option<&'a mut [f64]>> {
    let mut blocks = Vec::with_capacity(ptr.len().saturating_sub(1));
    let mut rest = values;
    for w in ptr.windows(2) {
        let (block, tail) = std::mem::take(&mut rest).split_at_mut(w[1] - w[0]);
        blocks.push(Some(block));
        rest = tail;
    }
    blocks
}

impl Schedule {
    /// Splits the supernodal tree for `threads` threads: starting from the roots as tasks,
    /// the heaviest task is split (its root moves to `top`, its children become tasks) while
    /// it carries more than [`MIN_SPLIT_SHARE`] of the work; of all the splits seen, the one
    /// with the smallest estimated time (the top's work plus the larger of the heaviest task
    /// and an even share of the rest) is kept. The tasks are then packed, longest first, into
    /// one bundle per thread.
    fn plan(
        layout: &FactorLayout,
        parent: &[usize],
        children: &[Vec<usize>],
        threads: usize,
    ) -> Self {
        let ns = layout.n_supernodes();
        if threads <= 1 || ns < 2 {
            return Self { tasks: Vec::new(), top: (0..ns).collect(), regions: Vec::new() };
        }
        // Flops of a supernode with c columns and p pattern rows: Cholesky c³/3, solve c²p,
        // update c·p²; plus its update's extend-add into the parent, p²/2.
        let work: Vec<f64> = (0..ns)
            .map(|s| {
                let c = (layout.begin[s + 1] - layout.begin[s]) as f64;
                let p = layout.pattern(s).len() as f64;
                c * c * c / 3.0 + c * c * p + c * p * p + 0.5 * p * p
            })
            .collect();
        // Children precede their parents, so one ascending pass sums the subtrees.
        let mut subtree = work.clone();
        for s in 0..ns {
            if parent[s] != usize::MAX {
                subtree[parent[s]] += subtree[s];
            }
        }
        let total: f64 = work.iter().sum();
        // The tasks in a heap by subtree work (ties: the lower supernode first). The time of a
        // split is estimated as the top's work plus the larger of the heaviest task and an
        // even share of the rest: a lower bound of the longest-first schedule, which it
        // approaches once the tasks are many and small, computed in O(1) per split.
        // (The bits of a non-negative float order as the float does.)
        let key = |s: usize| (subtree[s].to_bits(), std::cmp::Reverse(s));
        let is_root = |s: usize| parent[s] == usize::MAX;
        let mut tasks: BinaryHeap<_> = (0..ns).filter(|&s| is_root(s)).map(key).collect();
        let estimate = |heaviest: f64, top: f64| top + heaviest.max((total - top) / threads as f64);
        let heaviest = |tasks: &BinaryHeap<(u64, std::cmp::Reverse<usize>)>| {
            tasks.peek().map_or(0.0, |&(bits, _)| f64::from_bits(bits))
        };
        let mut top_work = 0.0;
        let mut splits = Vec::new();
        let (mut best, mut best_splits) = (estimate(heaviest(&tasks), 0.0), 0);
        while let Some(&(bits, std::cmp::Reverse(t))) = tasks.peek() {
            if f64::from_bits(bits) < MIN_SPLIT_SHARE * total {
                break;
            }
            tasks.pop();
            tasks.extend(children[t].iter().map(|&c| key(c)));
            splits.push(t);
            top_work += work[t];
            let e = estimate(heaviest(&tasks), top_work);
            if e < best {
                (best, best_splits) = (e, splits.len());
            }
        }
        // Replay the best split: the top is its first splits, the tasks the subtrees below.
        let mut top: Vec<usize> = splits[..best_splits].to_vec();
        let mut in_top = vec![false; ns];
        for &t in &top {
            in_top[t] = true;
        }
        let mut roots: Vec<usize> =
            (0..ns).filter(|&s| !in_top[s] && (is_root(s) || in_top[parent[s]])).collect();
        top.sort_unstable();
        // Bundle the subtrees, one bundle per thread, filled longest task first (each bundle has
        // its own region of the update arena, so fewer bundles take less memory: sphere2500
        // 12.8 MB with two bundles against 16.6 MB with eight, and fresh pages are expensive).
        roots.sort_by(|a, b| subtree[*b].total_cmp(&subtree[*a]).then(a.cmp(b)));
        let n_bundles = threads.min(roots.len());
        let mut bundles: Vec<(f64, Vec<usize>)> = vec![(0.0, Vec::new()); n_bundles];
        for &r in &roots {
            let Some(lightest) = bundles.iter_mut().min_by(|a, b| a.0.total_cmp(&b.0)) else {
                break;
            };
            lightest.0 += subtree[r];
            postorder(r, children, &mut lightest.1);
        }
        bundles.sort_by(|a, b| b.0.total_cmp(&a.0));
        let tasks = bundles.into_iter().map(|(_, nodes)| nodes).filter(|n| !n.is_empty()).collect();
        Self { tasks, top, regions: Vec::new() }
    }
}

/// Appends the subtree of `root` to `out` in postorder (children in ascending order, each
/// before its parent).
fn postorder(root: usize, children: &[Vec<usize>], out: &mut Vec<usize>) {
    // (node, next child to visit)
    let mut stack = vec![(root, 0)];
    while let Some((s, k)) = stack.pop() {
        if let Some(&c) = children[s].get(k) {
            stack.push((s, k + 1));
            stack.push((c, 0));
        } else {
            out.push(s);
        }
    }
}

/// `y += x`.
#[inline(always)]
fn add(y: &mut [f64], x: &[f64]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += x;
    }
}

/// `y += a x`.
#[inline(always)]
fn axpy(y: &mut [f64], x: &[f64], a: f64) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

/// `xᵀ y` with four interleaved partial sums (so that it vectorises; the order is fixed, so
/// the result is too).
#[inline(always)]
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len().min(y.len());
    let (x, y) = (&x[..n], &y[..n]);
    let mut acc = [0.0; 4];
    let (xc, xr) = x.split_at(n - n % 4);
    let (yc, yr) = y.split_at(n - n % 4);
    for (a, b) in xc.chunks_exact(4).zip(yc.chunks_exact(4)) {
        for k in 0..4 {
            acc[k] += a[k] * b[k];
        }
    }
    let mut total = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (a, b) in xr.iter().zip(yr) {
        total += a * b;
    }
    total
}
