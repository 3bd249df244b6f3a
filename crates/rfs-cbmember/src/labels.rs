//! The label rules shared by the GM and SMC filters (theory.md §D.4 item 3).
//!
//! * **Origins** ([`assign_origins`]): each measurement-updated Bernoulli takes the label of
//!   one predicted Bernoulli, its origin, one-to-one: of the predicted Bernoullis in whose gate
//!   its measurement fell, by an optimal assignment that first assigns as many as possible and
//!   then maximises `Σ ln share` (the share of the updated Bernoulli's weight that each origin
//!   contributes, `r/(1 − r) Σ_j w_j ψ_z`). This is the most likely joint origin of the updated
//!   Bernoullis. Taking each one's largest share instead lets several take the same label
//!   where targets cross or are born together, and all but one are then hidden as shadows. An
//!   updated Bernoulli left without a candidate (more measurements in a gate than predicted
//!   Bernoullis there: clutter next to a target, or an object not yet born) is a shadow of the
//!   origin of its largest share.
//! * **Sharing** ([`resolve_shared_labels`]): of the Bernoullis that carry the same label after
//!   an update (a legacy Bernoulli and the updated one of its origin), the one with the largest
//!   association weight (then the larger existence) keeps it; the others get fresh labels and
//!   remember whom they were split from (`shadowed_by`).

use std::collections::HashMap;

/// What the label rule reads and writes of a Bernoulli.
pub(crate) trait Labelled {
    /// Its label.
    fn label(&self) -> u64;
    /// Its association weight and existence, compared in that order.
    fn rank(&self) -> (f64, f64);
    /// Gives it the fresh label `label`, split from `from`.
    fn relabel(&mut self, label: u64, from: u64);
    /// The label it was split from, if it is a shadow.
    fn shadow_of(&self) -> Option<u64>;
}

/// The object of each predicted Bernoulli, as an index into `tracks`: a legacy shadow (a
/// missed-detection hypothesis that lost its label to the updated Bernoulli of the same
/// predicted track: a shadow with no association weight) belongs to the Bernoulli that holds
/// the label it was split from, when that is still there; every other Bernoulli is its own
/// object. The origins are assigned over objects, so that the two hypotheses of one target do
/// not become two origins.
pub(crate) fn objects<T: Labelled>(tracks: &[T]) -> Vec<usize> {
    let holder: HashMap<u64, usize> = tracks
        .iter()
        .enumerate()
        .filter(|(_, t)| t.shadow_of().is_none())
        .map(|(k, t)| (t.label(), k))
        .collect();
    tracks
        .iter()
        .enumerate()
        .map(|(k, t)| match t.shadow_of() {
            Some(from) if t.rank().0 == 0.0 => holder.get(&from).copied().unwrap_or(k),
            _ => k,
        })
        .collect()
}

/// Applies the rule to `tracks`, drawing fresh labels from `next_label`. The order of `tracks`
/// decides ties (the first keeps the label), so the result is deterministic.
pub(crate) fn resolve_shared_labels<T: Labelled>(tracks: &mut [T], next_label: &mut u64) {
    let mut keeper: HashMap<u64, usize> = HashMap::new();
    for (k, t) in tracks.iter().enumerate() {
        keeper
            .entry(t.label())
            .and_modify(|best| {
                let (w, r) = t.rank();
                let (bw, br) = tracks[*best].rank();
                if w > bw || (w == bw && r > br) {
                    *best = k;
                }
            })
            .or_insert(k);
    }
    for (k, t) in tracks.iter_mut().enumerate() {
        let label = t.label();
        if keeper[&label] != k {
            t.relabel(*next_label, label);
            *next_label += 1;
        }
    }
}

/// The origin of each measurement-updated Bernoulli (module docs). `candidates[u]` lists the
/// predicted Bernoullis `(index, weight)` in whose gate the measurement `z_u` of updated
/// Bernoulli `u` fell, with the weight of the hypothesis that it produced `z_u`,
/// `r/(1 − r ρ) ⟨p, ψ_z⟩` (positive and finite); `clutter[u] = κ(z_u)`, the weight of the
/// hypothesis that `z_u` is clutter or a new object. `object_of` maps every predicted Bernoulli
/// to its object ([`objects`]), whose weights add up. The assignment maximises the product of
/// the chosen weights, each measurement taking an object or its `κ` and each object taken at
/// most once. Returns `(object, weight)` per updated Bernoulli, `None` where it is left to
/// clutter. Deterministic: the Hungarian method visits rows and columns in index order.
pub(crate) fn assign_origins(
    candidates: &[Vec<(usize, f64)>],
    clutter: &[f64],
    object_of: &[usize],
) -> Vec<Option<(usize, f64)>> {
    debug_assert_eq!(candidates.len(), clutter.len());
    let candidates: Vec<Vec<(usize, f64)>> = candidates
        .iter()
        .map(|row| {
            let mut merged: Vec<(usize, f64)> = Vec::with_capacity(row.len());
            for &(t, weight) in row {
                let o = object_of[t];
                match merged.iter_mut().find(|(m, _)| *m == o) {
                    Some((_, w)) => *w += weight,
                    None => merged.push((o, weight)),
                }
            }
            merged
        })
        .collect();
    let predicted = object_of.len();
    let rows = candidates.len();
    // The problem splits into the groups of measurements linked through shared candidates;
    // each group is solved on its own (the same optimum, in a fraction of the time of one
    // Hungarian run over every measurement and object).
    let mut group: Vec<usize> = (0..rows).collect();
    fn root(group: &mut [usize], mut u: usize) -> usize {
        while group[u] != u {
            group[u] = group[group[u]];
            u = group[u];
        }
        u
    }
    let mut first_row = vec![usize::MAX; predicted];
    for (u, row) in candidates.iter().enumerate() {
        for &(o, _) in row {
            if first_row[o] == usize::MAX {
                first_row[o] = u;
            } else {
                let (a, b) = (root(&mut group, u), root(&mut group, first_row[o]));
                group[a.max(b)] = a.min(b);
            }
        }
    }
    let mut origins = vec![None; rows];
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); rows];
    for u in 0..rows {
        if !candidates[u].is_empty() {
            let r = root(&mut group, u);
            members[r].push(u);
        }
    }
    let mut local = vec![usize::MAX; predicted];
    for rows_g in members.iter().filter(|m| !m.is_empty()) {
        let mut objects_g: Vec<usize> =
            rows_g.iter().flat_map(|&u| candidates[u].iter().map(|&(o, _)| o)).collect();
        objects_g.sort_unstable();
        objects_g.dedup();
        for (k, &o) in objects_g.iter().enumerate() {
            local[o] = k;
        }
        let kappa: Vec<f64> = rows_g.iter().map(|&u| clutter[u]).collect();
        let rows_local: Vec<Vec<(usize, f64)>> = rows_g
            .iter()
            .map(|&u| candidates[u].iter().map(|&(o, w)| (local[o], w)).collect())
            .collect();
        let column = solve_group(&rows_local, &kappa, objects_g.len());
        for (k, &u) in rows_g.iter().enumerate() {
            origins[u] = candidates[u].iter().find(|(o, _)| local[*o] == column[k]).copied();
        }
    }
    origins
}

/// One group of [`assign_origins`]: the column of each row (an object below `objects`, or a
/// clutter column at or beyond it).
fn solve_group(candidates: &[Vec<(usize, f64)>], clutter: &[f64], objects: usize) -> Vec<usize> {
    let rows = candidates.len();
    // Rows: the measurements, then one filler row per object (cost 0 everywhere, taking the
    // objects no measurement takes). Columns: the objects, then one clutter column per
    // measurement. Costs are negative log-weights; the entries that are not allowed cost
    // FORBIDDEN, beyond any sum of allowed ones (|ln x| < 745 for a positive finite f64); with
    // no clutter (κ = 0) the clutter column costs NO_CLUTTER, so a measurement takes any
    // candidate before it and it before a forbidden entry.
    const FORBIDDEN: f64 = 1e12;
    const NO_CLUTTER: f64 = 1e9;
    let n = rows + objects;
    let mut cost = vec![0.0; n * n];
    for (u, row) in candidates.iter().enumerate() {
        let line = &mut cost[u * n..(u + 1) * n];
        line.iter_mut().for_each(|c| *c = FORBIDDEN);
        for &(t, weight) in row {
            debug_assert!(weight > 0.0 && weight.is_finite() && t < objects);
            line[t] = -weight.ln();
        }
        let kappa = clutter[u];
        line[objects + u] = if kappa > 0.0 { -kappa.ln() } else { NO_CLUTTER };
    }
    let mut column = min_cost_assignment(&cost, n);
    column.truncate(rows);
    column
}

/// The minimum-cost perfect assignment of a square cost matrix (row-major `n × n`): the column
/// of each row. The Hungarian method with potentials (Kuhn–Munkres, O(n³)); the same algorithm
/// as `eval`'s OSPA, which this crate may not depend on (architecture.md §3).
fn min_cost_assignment(cost: &[f64], n: usize) -> Vec<usize> {
    // 1-based potentials and matching; column 0 is the virtual start.
    let mut u = vec![0.0f64; n + 1];
    let mut v = vec![0.0f64; n + 1];
    let mut row_of_col = vec![0usize; n + 1];
    let mut way = vec![0usize; n + 1];
    let mut minv = vec![f64::INFINITY; n + 1];
    let mut used = vec![false; n + 1];
    for i in 1..=n {
        row_of_col[0] = i;
        let mut j0 = 0;
        minv.iter_mut().for_each(|m| *m = f64::INFINITY);
        used.iter_mut().for_each(|x| *x = false);
        while row_of_col[j0] != 0 {
            used[j0] = true;
            let i0 = row_of_col[j0];
            let (mut delta, mut j1) = (f64::INFINITY, 0);
            for j in 1..=n {
                if used[j] {
                    continue;
                }
                let reduced = cost[(i0 - 1) * n + (j - 1)] - u[i0] - v[j];
                if reduced < minv[j] {
                    minv[j] = reduced;
                    way[j] = j0;
                }
                if minv[j] < delta {
                    delta = minv[j];
                    j1 = j;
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
        }
        while j0 != 0 {
            let j1 = way[j0];
            row_of_col[j0] = row_of_col[j1];
            j0 = j1;
        }
    }
    let mut column = vec![0usize; n];
    for j in 1..=n {
        if row_of_col[j] > 0 {
            column[row_of_col[j] - 1] = j - 1;
        }
    }
    column
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The score of an assignment: how many measurements are left to a zero clutter weight
    /// (fewer is better), then `Σ ln weight` over the assigned and `Σ ln κ` over the others.
    fn score(a: &[Option<(usize, f64)>], clutter: &[f64]) -> (usize, f64) {
        let mut origins: Vec<usize> = a.iter().flatten().map(|(t, _)| *t).collect();
        let assigned = origins.len();
        origins.sort_unstable();
        origins.dedup();
        assert_eq!(origins.len(), assigned, "one-to-one: {a:?}");
        let mut lost = 0;
        let mut ln = 0.0;
        for (o, &kappa) in a.iter().zip(clutter) {
            match o {
                Some((_, w)) => ln += w.ln(),
                None if kappa > 0.0 => ln += kappa.ln(),
                None => lost += 1,
            }
        }
        (lost, ln)
    }

    /// The best score over every one-to-one assignment, by brute force.
    fn brute_force(c: &[Vec<(usize, f64)>], clutter: &[f64], predicted: usize) -> (usize, f64) {
        fn go(
            u: usize,
            c: &[Vec<(usize, f64)>],
            clutter: &[f64],
            taken: &mut Vec<bool>,
            chosen: &mut Vec<Option<(usize, f64)>>,
            best: &mut (usize, f64),
        ) {
            if u == c.len() {
                let s = score(chosen, clutter);
                if s.0 < best.0 || (s.0 == best.0 && s.1 > best.1) {
                    *best = s;
                }
                return;
            }
            chosen.push(None);
            go(u + 1, c, clutter, taken, chosen, best);
            chosen.pop();
            for &(t, w) in &c[u] {
                if !taken[t] {
                    taken[t] = true;
                    chosen.push(Some((t, w)));
                    go(u + 1, c, clutter, taken, chosen, best);
                    chosen.pop();
                    taken[t] = false;
                }
            }
        }
        let mut best = (usize::MAX, f64::NEG_INFINITY);
        go(0, c, clutter, &mut vec![false; predicted], &mut Vec::new(), &mut best);
        best
    }

    /// Every Bernoulli its own object.
    fn own(n: usize) -> Vec<usize> {
        (0..n).collect()
    }

    struct B {
        label: u64,
        weight: f64,
        shadow_of: Option<u64>,
    }
    impl Labelled for B {
        fn label(&self) -> u64 {
            self.label
        }
        fn rank(&self) -> (f64, f64) {
            (self.weight, 0.5)
        }
        fn relabel(&mut self, label: u64, from: u64) {
            self.shadow_of = Some(from);
            self.label = label;
        }
        fn shadow_of(&self) -> Option<u64> {
            self.shadow_of
        }
    }

    #[test]
    fn a_legacy_shadow_is_one_object_with_its_holder() {
        let b = |label, weight, shadow_of| B { label, weight, shadow_of };
        let tracks = [
            b(7, 2.0, None),     // holds label 7 (updated last step)
            b(12, 0.0, Some(7)), // its missed-detection twin: the same object
            b(13, 1.5, Some(7)), // an updated shadow (a second measurement): its own object
            b(9, 0.0, Some(4)),  // a legacy shadow whose holder is gone: its own object
        ];
        assert_eq!(objects(&tracks), vec![0, 0, 2, 3]);
        // The target's measurement fits both hypotheses of object 0, clutter only the twin:
        // one origin for the two, so the clutter is left to clutter.
        let c = vec![vec![(0, 5.0), (1, 1.0)], vec![(1, 2.0)]];
        let kappa = [1e-3, 1e-3];
        assert_eq!(assign_origins(&c, &kappa, &objects(&tracks)), vec![Some((0, 6.0)), None]);
        assert_eq!(assign_origins(&c, &kappa, &own(4)), vec![Some((0, 5.0)), Some((1, 2.0))]);
    }

    #[test]
    fn crossing_targets_get_distinct_origins() {
        // Three measurements where three tracks cross: every one's largest weight is track 0
        // (the most certain), so taking each one's largest weight would label all three 0.
        let c = vec![
            vec![(0, 9.0), (1, 5.0), (2, 4.0)],
            vec![(0, 8.0), (1, 7.0), (2, 1.0)],
            vec![(0, 7.0), (1, 2.0), (2, 6.0)],
        ];
        let a = assign_origins(&c, &[1e-3; 3], &own(3));
        assert_eq!(a, vec![Some((0, 9.0)), Some((1, 7.0)), Some((2, 6.0))]);
    }

    #[test]
    fn clutter_weight_decides_what_is_left_out() {
        // Without clutter every measurement that can take a track takes one, even a poor fit.
        let c = vec![vec![(0, 100.0), (1, 1e-3)], vec![(0, 1.0)]];
        assert_eq!(assign_origins(&c, &[0.0, 0.0], &own(2)), vec![Some((1, 1e-3)), Some((0, 1.0))]);
        // With κ above the poor fit's weight the product is larger leaving one to clutter.
        assert_eq!(assign_origins(&c, &[0.01, 0.01], &own(2)), vec![Some((0, 100.0)), None]);
        // Two measurements in one track's gate (clutter by a target): the better one keeps it.
        let c = vec![vec![(0, 2.0)], vec![(0, 3.0)]];
        assert_eq!(assign_origins(&c, &[1e-3, 1e-3], &own(5)), vec![None, Some((0, 3.0))]);
        // A weight below κ is left to clutter even when nothing else wants the track.
        assert_eq!(assign_origins(&[vec![(0, 1e-4)]], &[1e-3], &own(1)), vec![None]);
        assert_eq!(assign_origins(&[vec![], vec![]], &[1.0, 0.0], &own(3)), vec![None, None]);
        assert_eq!(assign_origins(&[vec![]], &[0.0], &own(0)), vec![None]);
        assert!(assign_origins(&[], &[], &own(4)).is_empty());
    }

    #[test]
    fn optimal_against_brute_force_on_seeded_cases() {
        // A small LCG, so the cases are fixed.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for case in 0..600 {
            let rows = 1 + case % 6;
            let predicted = 1 + (case / 6) % 6;
            // Dense cases are one group; sparse ones split into several.
            let density = if case % 3 == 0 { 0.25 } else { 0.6 };
            let mut candidates: Vec<Vec<(usize, f64)>> = vec![Vec::new(); rows];
            for row in &mut candidates {
                for t in 0..predicted {
                    if next() < density {
                        row.push((t, (40.0 * next() - 20.0).exp()));
                    }
                }
            }
            // Every fourth case without clutter, the others with κ on the weights' scale.
            let clutter: Vec<f64> = (0..rows)
                .map(|_| if case % 4 == 0 { 0.0 } else { (40.0 * next() - 20.0).exp() })
                .collect();
            let a = assign_origins(&candidates, &clutter, &own(predicted));
            let (lost, ln) = score(&a, &clutter);
            let (best_lost, best_ln) = brute_force(&candidates, &clutter, predicted);
            assert_eq!(lost, best_lost, "case {case}: {candidates:?} {clutter:?}");
            assert!(
                (ln - best_ln).abs() <= 1e-9 * best_ln.abs().max(1.0),
                "case {case}: {ln} against {best_ln}"
            );
        }
    }
}
