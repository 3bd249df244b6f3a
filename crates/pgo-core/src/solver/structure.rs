//! The block structure of the normal equations: which variables are free, where each lies in
//! the stacked tangent vector, the scalar CSC pattern of the lower triangle of `H = JᵀΩJ`, and
//! for every factor where its Jacobian products land in `H`'s value array.
//!
//! The free variables are laid out in a fill-reducing elimination order (AMD on the graph of
//! variables, one node per variable rather than per scalar), so `H` is assembled already
//! permuted and the sparse Cholesky factorises it as it is, with no per-iteration permutation.
//!
//! Computed once per graph structure; every iteration only refills values.

use std::collections::BTreeSet;
use std::ops::Range;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::amd;
use slam_core::graph::{FactorGraph, KeyId, Values};

use crate::error::PgoError;

/// One product `J_pᵀ J_q` of a factor's Jacobian blocks and where it goes in `H`.
#[derive(Clone, Debug)]
pub(crate) struct BlockTarget {
    /// The factor.
    pub(crate) factor: usize,
    /// Slot (index into the factor's keys) of the block's rows.
    pub(crate) row_slot: usize,
    /// Slot of the block's columns.
    pub(crate) col_slot: usize,
    /// Whether this is a diagonal block (`row_slot == col_slot`): only its lower triangle is
    /// stored, column `j` holding rows `j..d`.
    pub(crate) diagonal: bool,
    /// Offset into [`Structure::col_starts`]: for column `j` of the block, the position in the
    /// value array of its first stored row is `col_starts[start + j]`.
    pub(crate) start: usize,
}

/// What one block column of `H` (one free variable, in elimination order) gathers: the
/// factor products that land in it and the factor gradients of its variable, each list in
/// factor order, so that columns can be assembled in parallel with every entry summed in the
/// same order as a serial pass over the factors would.
#[derive(Clone, Debug)]
pub(crate) struct Column {
    /// The free variable.
    pub(crate) var: usize,
    /// Its range in the value array of `H` (contiguous: the CSC columns of the variable).
    pub(crate) values: Range<usize>,
    /// Its range in [`Structure::targets`]: the blocks in this column.
    pub(crate) targets: Range<usize>,
    /// Its range in [`Structure::gradients`]: the factors on this variable.
    pub(crate) gradient: Range<usize>,
}

/// The structure of the normal equations of one graph with one set of fixed variables.
#[derive(Clone, Debug)]
pub(crate) struct Structure {
    /// Free variables in key order.
    pub(crate) keys: Vec<KeyId>,
    /// Offset of each free variable (in key order) in the stacked tangent vector, which is
    /// laid out in elimination order.
    pub(crate) offsets: Vec<usize>,
    /// Tangent dimension of each free variable.
    pub(crate) dims: Vec<usize>,
    /// Total dimension.
    pub(crate) n: usize,
    /// CSC column pointers of the lower triangle of `H`.
    pub(crate) col_ptr: Vec<usize>,
    /// CSC row indices (sorted within each column, the diagonal first).
    pub(crate) row_idx: Vec<usize>,
    /// The blocks the factors' products add to, block column by block column (elimination
    /// order), in factor order within a column ([`Column::targets`]).
    pub(crate) targets: Vec<BlockTarget>,
    /// `(factor, key slot)` of the factors on each variable, block column by block column, in
    /// factor order within a column ([`Column::gradient`]).
    pub(crate) gradients: Vec<(usize, usize)>,
    /// Flattened per-column start positions (see [`BlockTarget::start`]).
    pub(crate) col_starts: Vec<usize>,
    /// Position of each diagonal entry of `H` in the value array.
    pub(crate) diagonal: Vec<usize>,
    /// The key slots of every factor, flattened: factor `f`'s are
    /// `slot_ptr[f]..slot_ptr[f + 1]`.
    pub(crate) slot_ptr: Vec<usize>,
    /// The tangent dimension of the variable in each key slot (free or fixed).
    pub(crate) slot_dims: Vec<usize>,
    /// The block columns in elimination order (their value ranges and gradient segments
    /// follow one another).
    pub(crate) columns: Vec<Column>,
}

/// No free variable in a factor's key slot (the key is fixed).
const FIXED: usize = usize::MAX;

/// Sorts and deduplicates each segment `idx[ptr[i]..ptr[i + 1]]` of a compressed adjacency,
/// compacting the array; `ptr` is updated.
fn sort_dedup_segments(ptr: &mut [usize], idx: &mut Vec<usize>) {
    let mut write = 0;
    let mut start = 0;
    for i in 0..ptr.len() - 1 {
        let end = ptr[i + 1];
        idx[start..end].sort_unstable();
        let first = write;
        for k in start..end {
            if write == first || idx[write - 1] != idx[k] {
                idx[write] = idx[k];
                write += 1;
            }
        }
        ptr[i] = first;
        start = end;
    }
    let last = ptr.len() - 1;
    ptr[last] = write;
    idx.truncate(write);
}

impl Structure {
    /// Analyses `graph` with the variables of `values` not in `fixed` as unknowns.
    ///
    /// Everything is built in flat arrays (compressed adjacency lists, one slot table for all
    /// factors, lists grouped by counting sort), with one lookup per factor key.
    pub(crate) fn new(
        graph: &FactorGraph,
        values: &Values,
        fixed: &BTreeSet<KeyId>,
    ) -> Result<Self, PgoError> {
        // All variables in key order (`values` iterates sorted), their dimensions, and for each
        // its index among the free variables (`FIXED` if fixed).
        let mut all_keys = Vec::with_capacity(values.len());
        let mut all_dims = Vec::with_capacity(values.len());
        let mut free_of = Vec::with_capacity(values.len());
        let mut keys = Vec::new();
        let mut dims = Vec::new();
        for (key, var) in values.iter() {
            all_keys.push(key);
            all_dims.push(var.dim());
            if fixed.contains(&key) {
                free_of.push(FIXED);
            } else {
                free_of.push(keys.len());
                keys.push(key);
                dims.push(var.dim());
            }
        }
        // The free variable of every factor's key slot (`FIXED` for a fixed one), factor `f`'s
        // slots at `slot_ptr[f]..slot_ptr[f + 1]`. A missing key or a noise model of the wrong
        // dimension is reported as `FactorGraph::check` reports it.
        let factors = graph.factors();
        let mut slot_ptr = Vec::with_capacity(factors.len() + 1);
        slot_ptr.push(0);
        let mut slot_var = Vec::with_capacity(2 * factors.len());
        let mut slot_dims = Vec::with_capacity(2 * factors.len());
        let mut valid = true;
        for f in factors {
            valid &= f.residual_dim() == f.noise_model().dim();
            for k in f.keys() {
                match all_keys.binary_search(k) {
                    Ok(i) => {
                        slot_var.push(free_of[i]);
                        slot_dims.push(all_dims[i]);
                    }
                    Err(_) => {
                        valid = false;
                        slot_var.push(FIXED);
                        slot_dims.push(0);
                    }
                }
            }
            slot_ptr.push(slot_var.len());
        }
        if !valid {
            graph.check(values)?;
            unreachable!("FactorGraph::check accepts what the analysis rejected");
        }
        for key in fixed {
            if !values.contains(*key) {
                return Err(PgoError::UnknownFixedVariable { key: *key });
            }
        }
        let n_vars = keys.len();
        let slots = |f: usize| &slot_var[slot_ptr[f]..slot_ptr[f + 1]];
        // The variable adjacency (both directions), compressed: count, fill, sort and dedup.
        let mut adj_ptr = vec![0usize; n_vars + 1];
        for fi in 0..factors.len() {
            let s = slots(fi);
            for (i, &a) in s.iter().enumerate() {
                if a == FIXED {
                    continue;
                }
                for &b in &s[..i] {
                    if b == FIXED {
                        continue;
                    }
                    if a == b {
                        return Err(PgoError::RepeatedKey { factor: fi });
                    }
                    adj_ptr[a + 1] += 1;
                    adj_ptr[b + 1] += 1;
                }
            }
        }
        for v in 0..n_vars {
            adj_ptr[v + 1] += adj_ptr[v];
        }
        let mut adj = vec![0usize; adj_ptr[n_vars]];
        {
            let mut fill = adj_ptr.clone();
            for fi in 0..factors.len() {
                let s = slots(fi);
                for (i, &a) in s.iter().enumerate() {
                    for &b in &s[..i] {
                        if a != FIXED && b != FIXED {
                            adj[fill[a]] = b;
                            fill[a] += 1;
                            adj[fill[b]] = a;
                            fill[b] += 1;
                        }
                    }
                }
            }
        }
        sort_dedup_segments(&mut adj_ptr, &mut adj);
        let neighbours = |v: usize| &adj[adj_ptr[v]..adj_ptr[v + 1]];
        // Elimination order: `order[k]` is the variable eliminated k-th, `rank[v]` its place.
        let order = amd_order(&adj_ptr, &adj)?;
        let mut rank = vec![0; n_vars];
        for (k, &v) in order.iter().enumerate() {
            rank[v] = k;
        }
        let mut offsets = vec![0; n_vars];
        let mut n = 0;
        for &v in &order {
            offsets[v] = n;
            n += dims[v];
        }
        // Scalar CSC pattern of the lower triangle, block column by block column in elimination
        // order; within a column, row blocks ascend (the diagonal block first).
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        // Per block column `b`: its row blocks sorted by variable, each with the offset of its
        // per-column starts in `col_starts` (`block_rows[block_ptr[b]..block_ptr[b + 1]]`),
        // for the lookups below.
        let mut block_ptr = vec![0usize; n_vars + 1];
        for &b in &order {
            let below = neighbours(b).iter().filter(|&&a| rank[a] > rank[b]).count();
            block_ptr[b + 1] = below + 1;
        }
        for v in 0..n_vars {
            block_ptr[v + 1] += block_ptr[v];
        }
        let mut block_rows = vec![(0usize, 0usize); block_ptr[n_vars]];
        let mut col_starts = Vec::with_capacity(block_rows.len() * 6);
        let mut diagonal = vec![0; n];
        let mut rows: Vec<(usize, usize)> = Vec::new();
        for &b in &order {
            // Row blocks in elimination order: the diagonal block, then ascending rank.
            rows.clear();
            rows.push((b, col_starts.len()));
            col_starts.extend(std::iter::repeat_n(0, dims[b]));
            let first_below = rows.len();
            for &a in neighbours(b) {
                if rank[a] > rank[b] {
                    rows.push((a, 0));
                }
            }
            rows[first_below..].sort_unstable_by_key(|&(a, _)| rank[a]);
            for row in &mut rows[first_below..] {
                row.1 = col_starts.len();
                col_starts.extend(std::iter::repeat_n(0, dims[b]));
            }
            for j in 0..dims[b] {
                for &(a, start) in &rows {
                    let pos = row_idx.len();
                    col_starts[start + j] = pos;
                    let first = if a == b { j } else { 0 };
                    row_idx.extend(offsets[a] + first..offsets[a] + dims[a]);
                    if a == b {
                        diagonal[offsets[b] + j] = pos;
                    }
                }
                col_ptr.push(row_idx.len());
            }
            let list = &mut block_rows[block_ptr[b]..block_ptr[b + 1]];
            list.copy_from_slice(&rows);
            list.sort_unstable();
        }
        let block_start = |a: usize, b: usize| {
            let list = &block_rows[block_ptr[b]..block_ptr[b + 1]];
            list[list.partition_point(|&(r, _)| r < a)].1
        };
        // The products and gradients of each block column, in factor order (a counting sort
        // by column: count, then fill in factor order).
        let mut target_ptr = vec![0usize; n_vars + 1];
        let mut gradient_ptr = vec![0usize; n_vars + 1];
        for fi in 0..factors.len() {
            let s = slots(fi);
            for &a in s {
                if a == FIXED {
                    continue;
                }
                gradient_ptr[rank[a] + 1] += 1;
                for &b in s {
                    if b != FIXED && rank[a] >= rank[b] {
                        target_ptr[rank[b] + 1] += 1;
                    }
                }
            }
        }
        for k in 0..n_vars {
            target_ptr[k + 1] += target_ptr[k];
            gradient_ptr[k + 1] += gradient_ptr[k];
        }
        let placeholder =
            BlockTarget { factor: 0, row_slot: 0, col_slot: 0, diagonal: false, start: 0 };
        let mut targets = vec![placeholder; target_ptr[n_vars]];
        let mut gradients = vec![(0, 0); gradient_ptr[n_vars]];
        {
            let mut next_target = target_ptr.clone();
            let mut next_gradient = gradient_ptr.clone();
            for fi in 0..factors.len() {
                let s = slots(fi);
                for (p, &a) in s.iter().enumerate() {
                    if a == FIXED {
                        continue;
                    }
                    for (q, &b) in s.iter().enumerate() {
                        if b != FIXED && rank[a] >= rank[b] {
                            let k = &mut next_target[rank[b]];
                            targets[*k] = BlockTarget {
                                factor: fi,
                                row_slot: p,
                                col_slot: q,
                                diagonal: a == b,
                                start: block_start(a, b),
                            };
                            *k += 1;
                        }
                    }
                }
                for (slot, &v) in s.iter().enumerate() {
                    if v != FIXED {
                        let k = &mut next_gradient[rank[v]];
                        gradients[*k] = (fi, slot);
                        *k += 1;
                    }
                }
            }
        }
        let columns: Vec<Column> = order
            .iter()
            .enumerate()
            .map(|(k, &v)| Column {
                var: v,
                values: col_ptr[offsets[v]]..col_ptr[offsets[v] + dims[v]],
                targets: target_ptr[k]..target_ptr[k + 1],
                gradient: gradient_ptr[k]..gradient_ptr[k + 1],
            })
            .collect();
        Ok(Self {
            keys,
            offsets,
            dims,
            n,
            col_ptr,
            row_idx,
            targets,
            gradients,
            col_starts,
            diagonal,
            slot_ptr,
            slot_dims,
            columns,
        })
    }

    /// Number of stored entries of the lower triangle.
    pub(crate) fn nnz(&self) -> usize {
        self.row_idx.len()
    }
}

/// Approximate minimum degree ordering (faer's AMD, with its default dense-row and aggressive
/// absorption settings) of the graph with compressed adjacency lists `adj[adj_ptr[v]..adj_ptr[v + 1]]`
/// (symmetric, sorted, no self loops). Returns the variables in elimination order.
fn amd_order(adj_ptr: &[usize], adj: &[usize]) -> Result<Vec<usize>, PgoError> {
    let n = adj_ptr.len() - 1;
    // The strictly upper pattern, column by column, rows ascending.
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(adj.len() / 2);
    col_ptr.push(0);
    for j in 0..n {
        row_idx.extend(adj[adj_ptr[j]..adj_ptr[j + 1]].iter().copied().take_while(|&i| i < j));
        col_ptr.push(row_idx.len());
    }
    let nnz = row_idx.len();
    let pattern = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
    let mut perm = vec![0usize; n];
    let mut perm_inv = vec![0usize; n];
    let mut buffer = MemBuffer::try_new(amd::order_scratch::<usize>(n, nnz))
        .map_err(|_| PgoError::LinearSolver("out of memory for the ordering".into()))?;
    amd::order(
        &mut perm,
        &mut perm_inv,
        pattern,
        amd::Control::default(),
        MemStack::new(&mut buffer),
    )
    .map_err(|e| PgoError::LinearSolver(format!("AMD ordering failed: {e:?}")))?;
    Ok(perm)
}
