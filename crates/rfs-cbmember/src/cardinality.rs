//! The cardinality distribution of a multi-Bernoulli RFS and the toolbox's state extraction
//! (theory.md §C.1, §C.6).

/// `ρ(n)`, `n = 0..=M`, of independent Bernoullis with existences `r`:
/// `ρ(n) = Π_j (1 − r_j) σ_{M,n}(r_1/(1 − r_1), …)`, computed without the division as the
/// coefficients of `Π_j ((1 − r_j) + r_j x)` (so `r = 1` is fine). Sums to 1; mean `Σ r`.
pub fn cardinality_distribution(existences: &[f64]) -> Vec<f64> {
    let mut rho = Vec::with_capacity(existences.len() + 1);
    rho.push(1.0);
    for &r in existences {
        rho.push(0.0);
        for n in (0..rho.len()).rev() {
            let carried = if n > 0 { rho[n - 1] * r } else { 0.0 };
            rho[n] = rho[n] * (1.0 - r) + carried;
        }
    }
    rho
}

/// The MAP cardinality `argmax_n ρ(n)` (the smallest such `n` on ties).
pub fn map_cardinality(existences: &[f64]) -> usize {
    let rho = cardinality_distribution(existences);
    let mut best = 0;
    for n in 1..rho.len() {
        if rho[n] > rho[best] {
            best = n;
        }
    }
    best
}

/// How estimates are extracted from the posterior multi-Bernoulli.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Extraction {
    /// The toolbox's rule: `N̂ = argmax ρ(n)` (MAP cardinality), then the `N̂` Bernoullis with
    /// the largest existence (the default).
    #[default]
    MapCardinality,
    /// Every Bernoulli whose existence exceeds the threshold (commonly 0.5).
    ExistenceAbove(f64),
}

/// The indices of the Bernoullis to report, in decreasing existence (ties by index).
pub fn extract(existences: &[f64], rule: Extraction) -> Vec<usize> {
    let mut order: Vec<usize> = (0..existences.len()).collect();
    order.sort_by(|&a, &b| existences[b].total_cmp(&existences[a]).then(a.cmp(&b)));
    match rule {
        Extraction::MapCardinality => {
            order.truncate(map_cardinality(existences));
            order
        }
        Extraction::ExistenceAbove(t) => order.into_iter().filter(|&i| existences[i] > t).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distribution_of_two_bernoullis() {
        let rho = cardinality_distribution(&[0.5, 0.2]);
        assert!((rho[0] - 0.4).abs() < 1e-15);
        assert!((rho[1] - 0.5).abs() < 1e-15);
        assert!((rho[2] - 0.1).abs() < 1e-15);
        assert_eq!(map_cardinality(&[0.5, 0.2]), 1);
        assert_eq!(cardinality_distribution(&[]), vec![1.0]);
        assert_eq!(extract(&[0.2, 0.9, 0.6], Extraction::MapCardinality), vec![1, 2]);
        assert_eq!(extract(&[0.2, 0.9, 0.6], Extraction::ExistenceAbove(0.5)), vec![1, 2]);
    }
}
