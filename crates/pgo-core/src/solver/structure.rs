//! The block structure of the normal equations: which variables are free, where each lies in
//! the stacked tangent vector, the scalar CSC pattern of the upper triangle of `H = JᵀΩJ`, and
//! for every factor where its Jacobian products land in `H`'s value array.
//!
//! Computed once per graph structure; every iteration only refills values.

use std::collections::{BTreeSet, HashMap};

use slam_core::graph::{FactorGraph, KeyId, Values};

use crate::error::PgoError;

/// One product `J_pᵀ J_q` of a factor's Jacobian blocks and where it goes in `H`.
#[derive(Clone, Debug)]
pub(crate) struct BlockTarget {
    /// Slot (index into the factor's keys) of the block's rows.
    pub(crate) row_slot: usize,
    /// Slot of the block's columns.
    pub(crate) col_slot: usize,
    /// Whether this is a diagonal block (`row_slot == col_slot`): only its upper triangle is
    /// stored.
    pub(crate) diagonal: bool,
    /// Offset into [`Structure::col_starts`]: for column `j` of the block, the position in the
    /// value array of its first row is `col_starts[start + j]`.
    pub(crate) start: usize,
}

/// The structure of the normal equations of one graph with one set of fixed variables.
#[derive(Clone, Debug)]
pub(crate) struct Structure {
    /// Free variables in key order.
    pub(crate) keys: Vec<KeyId>,
    /// Offset of each free variable in the stacked tangent vector.
    pub(crate) offsets: Vec<usize>,
    /// Tangent dimension of each free variable.
    pub(crate) dims: Vec<usize>,
    /// Total dimension.
    pub(crate) n: usize,
    /// CSC column pointers of the upper triangle of `H`.
    pub(crate) col_ptr: Vec<usize>,
    /// CSC row indices (sorted within each column).
    pub(crate) row_idx: Vec<usize>,
    /// Per factor, per key slot: the free-variable index, or `None` for a fixed variable.
    pub(crate) slots: Vec<Vec<Option<usize>>>,
    /// Per factor: the blocks its products add to.
    pub(crate) targets: Vec<Vec<BlockTarget>>,
    /// Flattened per-column start positions (see [`BlockTarget::start`]).
    pub(crate) col_starts: Vec<usize>,
    /// Position of each diagonal entry of `H` in the value array.
    pub(crate) diagonal: Vec<usize>,
}

impl Structure {
    /// Analyses `graph` with the variables of `values` not in `fixed` as unknowns.
    pub(crate) fn new(
        graph: &FactorGraph,
        values: &Values,
        fixed: &BTreeSet<KeyId>,
    ) -> Result<Self, PgoError> {
        graph.check(values)?;
        let mut keys = Vec::new();
        let mut offsets = Vec::new();
        let mut dims = Vec::new();
        let mut index = HashMap::new();
        let mut n = 0;
        for (key, var) in values.iter() {
            if fixed.contains(&key) {
                continue;
            }
            index.insert(key, keys.len());
            keys.push(key);
            offsets.push(n);
            dims.push(var.dim());
            n += var.dim();
        }
        for key in fixed {
            if !values.contains(*key) {
                return Err(PgoError::UnknownFixedVariable { key: *key });
            }
        }
        // Which blocks (row variable a ≤ column variable b) are structurally non-zero.
        let n_vars = keys.len();
        let mut rows_of: Vec<BTreeSet<usize>> = (0..n_vars).map(|b| BTreeSet::from([b])).collect();
        let mut slots = Vec::with_capacity(graph.len());
        for (fi, f) in graph.factors().iter().enumerate() {
            let s: Vec<Option<usize>> = f.keys().iter().map(|k| index.get(k).copied()).collect();
            let free: Vec<usize> = s.iter().flatten().copied().collect();
            let distinct: BTreeSet<usize> = free.iter().copied().collect();
            if distinct.len() != free.len() {
                return Err(PgoError::RepeatedKey { factor: fi });
            }
            for &a in &free {
                for &b in &free {
                    if a <= b {
                        rows_of[b].insert(a);
                    }
                }
            }
            slots.push(s);
        }
        // Scalar CSC pattern of the upper triangle, and where each block column starts.
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        // block_col_start[(a, b)][j]: value position of row offsets[a] in column offsets[b] + j.
        let mut block_start: HashMap<(usize, usize), usize> = HashMap::new();
        let mut col_starts = Vec::new();
        let mut diagonal = vec![0; n];
        for b in 0..n_vars {
            let rows: Vec<usize> = rows_of[b].iter().copied().collect();
            for &a in &rows {
                block_start.insert((a, b), col_starts.len());
                col_starts.extend(std::iter::repeat_n(0, dims[b]));
            }
            for j in 0..dims[b] {
                for &a in &rows {
                    let pos = row_idx.len();
                    col_starts[block_start[&(a, b)] + j] = pos;
                    let height = if a == b { j + 1 } else { dims[a] };
                    row_idx.extend(offsets[a]..offsets[a] + height);
                    if a == b {
                        diagonal[offsets[b] + j] = pos + j;
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        let targets = slots
            .iter()
            .map(|s| {
                let mut t = Vec::new();
                for (p, a) in s.iter().enumerate() {
                    for (q, b) in s.iter().enumerate() {
                        if let (Some(a), Some(b)) = (a, b)
                            && a <= b
                        {
                            t.push(BlockTarget {
                                row_slot: p,
                                col_slot: q,
                                diagonal: a == b,
                                start: block_start[&(*a, *b)],
                            });
                        }
                    }
                }
                t
            })
            .collect();
        Ok(Self { keys, offsets, dims, n, col_ptr, row_idx, slots, targets, col_starts, diagonal })
    }

    /// Number of stored entries of the upper triangle.
    pub(crate) fn nnz(&self) -> usize {
        self.row_idx.len()
    }
}
