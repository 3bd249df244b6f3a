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

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::amd;
use slam_core::graph::{FactorGraph, KeyId, Values};

use crate::error::PgoError;

/// One product `J_pᵀ J_q` of a factor's Jacobian blocks and where it goes in `H`.
#[derive(Clone, Debug)]
pub(crate) struct BlockTarget {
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
    pub(crate) values: std::ops::Range<usize>,
    /// `(factor, index into that factor's targets)` of the blocks in this column.
    pub(crate) targets: Vec<(usize, usize)>,
    /// `(factor, key slot)` of the factors on this variable.
    pub(crate) gradient: Vec<(usize, usize)>,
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
    /// Per factor: the blocks its products add to.
    pub(crate) targets: Vec<Vec<BlockTarget>>,
    /// Flattened per-column start positions (see [`BlockTarget::start`]).
    pub(crate) col_starts: Vec<usize>,
    /// Position of each diagonal entry of `H` in the value array.
    pub(crate) diagonal: Vec<usize>,
    /// The block columns in elimination order (their value ranges and gradient segments
    /// follow one another).
    pub(crate) columns: Vec<Column>,
}

impl Structure {
    /// Analyses `graph` with the variables of `values` not in `fixed` as unknowns.
    pub(crate) fn new(
        graph: &FactorGraph,
        values: &Values,
        fixed: &BTreeSet<KeyId>,
    ) -> Result<Self, PgoError> {
        graph.check(values)?;
        for key in fixed {
            if !values.contains(*key) {
                return Err(PgoError::UnknownFixedVariable { key: *key });
            }
        }
        // Free variables in key order (`values` iterates sorted), looked up by binary search.
        let mut keys = Vec::new();
        let mut dims = Vec::new();
        for (key, var) in values.iter() {
            if fixed.contains(&key) {
                continue;
            }
            keys.push(key);
            dims.push(var.dim());
        }
        let index = |k: &KeyId| keys.binary_search(k).ok();
        let n_vars = keys.len();
        // Free-variable slots of every factor, and the variable adjacency (both directions).
        let mut slots = Vec::with_capacity(graph.len());
        let mut neighbours: Vec<Vec<usize>> = vec![Vec::new(); n_vars];
        for (fi, f) in graph.factors().iter().enumerate() {
            let s: Vec<Option<usize>> = f.keys().iter().map(index).collect();
            let free: Vec<usize> = s.iter().flatten().copied().collect();
            for (i, &a) in free.iter().enumerate() {
                for &b in &free[..i] {
                    if a == b {
                        return Err(PgoError::RepeatedKey { factor: fi });
                    }
                    neighbours[a].push(b);
                    neighbours[b].push(a);
                }
            }
            slots.push(s);
        }
        for list in &mut neighbours {
            list.sort_unstable();
            list.dedup();
        }
        // Elimination order: `order[k]` is the variable eliminated k-th, `rank[v]` its place.
        let order = amd_order(&neighbours)?;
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
        // Per block column `b`: its row blocks (`rows[b]`, ascending rank) and, for each, the
        // offset of its per-column starts in `col_starts`.
        let mut block_rows: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n_vars];
        let mut col_starts = Vec::new();
        let mut diagonal = vec![0; n];
        for &b in &order {
            let mut rows: Vec<usize> = Vec::with_capacity(neighbours[b].len() + 1);
            rows.push(b);
            rows.extend(neighbours[b].iter().copied().filter(|&a| rank[a] > rank[b]));
            rows[1..].sort_unstable_by_key(|&a| rank[a]);
            let list: Vec<(usize, usize)> = rows
                .iter()
                .map(|&a| {
                    let start = col_starts.len();
                    col_starts.extend(std::iter::repeat_n(0, dims[b]));
                    (a, start)
                })
                .collect();
            for j in 0..dims[b] {
                for &(a, start) in &list {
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
            // Sorted by variable for the lookups below.
            let mut list = list;
            list.sort_unstable();
            block_rows[b] = list;
        }
        let block_start = |a: usize, b: usize| {
            let list = &block_rows[b];
            list[list.partition_point(|&(r, _)| r < a)].1
        };
        let targets: Vec<Vec<BlockTarget>> = slots
            .iter()
            .map(|s| {
                let mut t = Vec::new();
                for (p, a) in s.iter().enumerate() {
                    for (q, b) in s.iter().enumerate() {
                        if let (Some(a), Some(b)) = (a, b)
                            && rank[*a] >= rank[*b]
                        {
                            t.push(BlockTarget {
                                row_slot: p,
                                col_slot: q,
                                diagonal: a == b,
                                start: block_start(*a, *b),
                            });
                        }
                    }
                }
                t
            })
            .collect();
        let mut columns: Vec<Column> = order
            .iter()
            .map(|&v| Column {
                var: v,
                values: col_ptr[offsets[v]]..col_ptr[offsets[v] + dims[v]],
                targets: Vec::new(),
                gradient: Vec::new(),
            })
            .collect();
        for (fi, (s, ts)) in slots.iter().zip(&targets).enumerate() {
            for (ti, t) in ts.iter().enumerate() {
                if let Some(b) = s[t.col_slot] {
                    columns[rank[b]].targets.push((fi, ti));
                }
            }
            for (slot, var) in s.iter().enumerate() {
                if let Some(v) = var {
                    columns[rank[*v]].gradient.push((fi, slot));
                }
            }
        }
        Ok(Self {
            keys,
            offsets,
            dims,
            n,
            col_ptr,
            row_idx,
            targets,
            col_starts,
            diagonal,
            columns,
        })
    }

    /// Number of stored entries of the lower triangle.
    pub(crate) fn nnz(&self) -> usize {
        self.row_idx.len()
    }
}

/// Approximate minimum degree ordering (faer's AMD, with its default dense-row and aggressive
/// absorption settings) of the graph with adjacency lists `neighbours` (symmetric, sorted, no
/// self loops). Returns the variables in elimination order.
fn amd_order(neighbours: &[Vec<usize>]) -> Result<Vec<usize>, PgoError> {
    let n = neighbours.len();
    // The strictly upper pattern, column by column, rows ascending.
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::new();
    col_ptr.push(0);
    for (j, list) in neighbours.iter().enumerate() {
        row_idx.extend(list.iter().copied().take_while(|&i| i < j));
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
