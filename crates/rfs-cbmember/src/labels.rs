//! The label rule shared by the GM and SMC filters (theory.md §D.4 item 3): of the Bernoullis
//! that carry the same label after an update, the one with the largest association weight
//! (then the larger existence) keeps it; the others get fresh labels and remember whom they
//! were split from (`shadowed_by`).

use std::collections::HashMap;

/// What the label rule reads and writes of a Bernoulli.
pub(crate) trait Labelled {
    /// Its label.
    fn label(&self) -> u64;
    /// Its association weight and existence, compared in that order.
    fn rank(&self) -> (f64, f64);
    /// Gives it the fresh label `label`, split from `from`.
    fn relabel(&mut self, label: u64, from: u64);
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
