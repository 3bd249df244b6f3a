//! OSPA, the optimal sub-pattern assignment metric (Schuhmacher, Vo, Vo, IEEE TSP 56(8), 2008;
//! theory.md §C.9): the one implementation in the workspace, for multi-target tracking
//! (rfs-cbmember's filter output against truth) as well as for map landmarks.
//!
//! For finite sets `X = {x_1..x_m}`, `Y = {y_1..y_n}` with `m ≤ n` (else swap), cut-off `c > 0`
//! and order `1 ≤ p < ∞`, with `d_c(x, y) = min(c, ‖x − y‖)`:
//!
//! `OSPA = ( (1/n) [ min_π Σ_{i=1..m} d_c(x_i, y_π(i))^p + c^p (n − m) ] )^{1/p}`,
//!
//! `0` when both sets are empty and `c` when exactly one is. It splits into a localisation part
//! `((1/n) min_π Σ d_c^p)^{1/p}` and a cardinality part `(c^p (n − m)/n)^{1/p}` (their `p`-th
//! powers add up to OSPA's). The minimum over assignments is an exact linear assignment
//! (Hungarian method with potentials, O(n³)) on the `n × n` cost matrix `C_ij = d_c(x_i, y_j)^p`
//! padded with `c^p` rows. The toolbox's convention for tracking is `c = 100`, `p = 1`, on
//! positions only.

use slam_core::nalgebra::SVector;

use crate::error::EvalError;

/// OSPA and its two parts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ospa {
    /// The OSPA distance.
    pub distance: f64,
    /// Localisation part.
    pub localisation: f64,
    /// Cardinality part.
    pub cardinality: f64,
}

/// The minimum-cost perfect assignment of a square cost matrix (row-major `n × n`): the column
/// of each row. Hungarian method with potentials (Kuhn–Munkres, O(n³)).
pub fn linear_assignment(cost: &[f64], n: usize) -> Vec<usize> {
    // 1-based potentials and matching, column 0 is the virtual start.
    let mut u = vec![0.0f64; n + 1];
    let mut v = vec![0.0f64; n + 1];
    let mut row_of_col = vec![0usize; n + 1];
    let mut way = vec![0usize; n + 1];
    for i in 1..=n {
        row_of_col[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[j0] = true;
            let i0 = row_of_col[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=n {
                if !used[j] {
                    let cur = cost[(i0 - 1) * n + (j - 1)] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=n {
                if used[j] {
                    u[row_of_col[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if row_of_col[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            row_of_col[j0] = row_of_col[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut col_of_row = vec![0usize; n];
    for j in 1..=n {
        if row_of_col[j] > 0 {
            col_of_row[row_of_col[j] - 1] = j - 1;
        }
    }
    col_of_row
}

/// OSPA between two point sets (module docs). Errors unless `cutoff > 0` and `1 ≤ order < ∞`
/// are finite and every coordinate is finite.
pub fn ospa<const D: usize>(
    x: &[SVector<f64, D>],
    y: &[SVector<f64, D>],
    cutoff: f64,
    order: f64,
) -> Result<Ospa, EvalError> {
    if !(cutoff.is_finite() && cutoff > 0.0) {
        return Err(EvalError::InvalidOption {
            what: "OSPA cut-off c",
            value: cutoff.to_string(),
            expected: "positive and finite",
        });
    }
    if !(order.is_finite() && order >= 1.0) {
        return Err(EvalError::InvalidOption {
            what: "OSPA order p",
            value: order.to_string(),
            expected: "finite and at least 1",
        });
    }
    for (what, set) in [("OSPA set X", x), ("OSPA set Y", y)] {
        if let Some(index) = set.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(EvalError::NonFinite { what, index });
        }
    }
    let (small, large) = if x.len() <= y.len() { (x, y) } else { (y, x) };
    let (m, n) = (small.len(), large.len());
    if n == 0 {
        return Ok(Ospa { distance: 0.0, localisation: 0.0, cardinality: 0.0 });
    }
    let cp = cutoff.powf(order);
    let mut cost = vec![cp; n * n];
    for i in 0..m {
        for j in 0..n {
            cost[i * n + j] = (small[i] - large[j]).norm().min(cutoff).powf(order);
        }
    }
    let assignment = linear_assignment(&cost, n);
    let loc_sum: f64 = (0..m).map(|i| cost[i * n + assignment[i]]).sum();
    let card_sum = cp * (n - m) as f64;
    let nf = n as f64;
    Ok(Ospa {
        distance: ((loc_sum + card_sum) / nf).powf(1.0 / order),
        localisation: (loc_sum / nf).powf(1.0 / order),
        cardinality: (card_sum / nf).powf(1.0 / order),
    })
}
