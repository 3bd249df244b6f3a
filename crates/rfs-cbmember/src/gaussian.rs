//! Gaussian-mixture pieces shared by the filters: the weighted Gaussian component, the
//! prune–merge–cap reduction of Vo & Ma's GM-PHD (theory.md §C.5), the χ² gate, and a seeded
//! standard-normal draw.

use nalgebra::{SMatrix, SVector};
use rand::{Rng, RngCore};

/// A weighted Gaussian `w N(x; m, P)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Gaussian<const NX: usize> {
    /// Weight `w`.
    pub weight: f64,
    /// Mean `m`.
    pub mean: SVector<f64, NX>,
    /// Covariance `P` (symmetric positive definite).
    pub cov: SMatrix<f64, NX, NX>,
}

impl<const NX: usize> Gaussian<NX> {
    /// A component of weight 1.
    pub fn new(mean: SVector<f64, NX>, cov: SMatrix<f64, NX, NX>) -> Self {
        Self { weight: 1.0, mean, cov }
    }
}

/// The settings of [`reduce`]; the defaults are the toolbox's (theory.md §C.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MixtureReduction {
    /// Drop components with weight below this (default `1e-5`).
    pub prune_weight: f64,
    /// Merge components within this squared Mahalanobis distance of the heaviest (default 4).
    pub merge_threshold: f64,
    /// Keep at most this many components, the heaviest (default 100).
    pub max_components: usize,
}

impl Default for MixtureReduction {
    fn default() -> Self {
        Self { prune_weight: 1e-5, merge_threshold: 4.0, max_components: 100 }
    }
}

/// Prunes, merges and caps a mixture, then renormalises its weights to sum to 1 (theory.md
/// §C.5). Merging: take the heaviest remaining component `j`, group every `l` with
/// `(m_l − m_j)ᵀ P_l⁻¹ (m_l − m_j) ≤ U`, replace the group by its moment-matched Gaussian;
/// repeat. If pruning would remove everything the heaviest component is kept. Deterministic:
/// ties are broken by the original order.
pub fn reduce<const NX: usize>(mixture: &mut Vec<Gaussian<NX>>, settings: &MixtureReduction) {
    if mixture.is_empty() {
        return;
    }
    let max_w = mixture.iter().map(|g| g.weight).fold(f64::NEG_INFINITY, f64::max);
    let threshold = settings.prune_weight.min(max_w);
    mixture.retain(|g| g.weight >= threshold);
    if mixture.len() > 1 {
        // Heaviest first (stable), so the greedy merge picks j = argmax w each time.
        mixture.sort_by(|a, b| b.weight.total_cmp(&a.weight));
        let inverses: Vec<Option<SMatrix<f64, NX, NX>>> =
            mixture.iter().map(|g| g.cov.try_inverse()).collect();
        let mut used = vec![false; mixture.len()];
        let mut merged = Vec::with_capacity(mixture.len());
        for j in 0..mixture.len() {
            if used[j] {
                continue;
            }
            let mj = mixture[j].mean;
            let mut w = 0.0;
            let mut m = SVector::<f64, NX>::zeros();
            let mut group = Vec::new();
            for l in j..mixture.len() {
                if used[l] {
                    continue;
                }
                let d = mixture[l].mean - mj;
                let close = l == j
                    || inverses[l].is_some_and(|inv| {
                        (d.transpose() * inv * d)[0] <= settings.merge_threshold
                    });
                if close {
                    used[l] = true;
                    group.push(l);
                    w += mixture[l].weight;
                    m += mixture[l].mean * mixture[l].weight;
                }
            }
            if group.len() == 1 {
                merged.push(mixture[j].clone());
                continue;
            }
            m /= w;
            let mut p = SMatrix::<f64, NX, NX>::zeros();
            for &l in &group {
                let d = m - mixture[l].mean;
                p += (mixture[l].cov + d * d.transpose()) * mixture[l].weight;
            }
            p /= w;
            merged.push(Gaussian { weight: w, mean: m, cov: symmetrise(&p) });
        }
        *mixture = merged;
        mixture.sort_by(|a, b| b.weight.total_cmp(&a.weight));
        mixture.truncate(settings.max_components.max(1));
    }
    let total: f64 = mixture.iter().map(|g| g.weight).sum();
    if total > 0.0 {
        for g in mixture.iter_mut() {
            g.weight /= total;
        }
    }
}

/// `(P + Pᵀ)/2`.
pub fn symmetrise<const N: usize>(p: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    (p + p.transpose()) * 0.5
}

/// A square root `L` of a positive semi-definite `P` (`L Lᵀ = P`): Cholesky, retried with a
/// growing diagonal jitter (relative to the trace) when `P` is only semi-definite, and the
/// square root of the clamped diagonal as the last resort.
pub fn psd_sqrt<const N: usize>(p: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    let p = symmetrise(p);
    if let Some(c) = nalgebra::Cholesky::new(p) {
        return c.l();
    }
    let scale = p.trace().abs().max(f64::MIN_POSITIVE) / N.max(1) as f64;
    for k in [1e-12, 1e-9, 1e-6] {
        if let Some(c) = nalgebra::Cholesky::new(p + SMatrix::<f64, N, N>::identity() * (k * scale))
        {
            return c.l();
        }
    }
    SMatrix::<f64, N, N>::from_diagonal(&p.diagonal().map(|v| v.max(0.0).sqrt()))
}

/// A standard-normal draw (Box–Muller on two uniforms in (0, 1]).
pub fn standard_normal(rng: &mut dyn RngCore) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The regularised lower incomplete gamma function `P(a, x)` (series, then Lentz's continued
/// fraction for `x > a + 1`; Numerical Recipes §6.2).
fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let ln_gamma_a = ln_gamma(a);
    if x < a + 1.0 {
        let (mut sum, mut term, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..1000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        sum * (-x + a * x.ln() - ln_gamma_a).exp()
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        1.0 - (-x + a * x.ln() - ln_gamma_a).exp() * h
    }
}

/// `ln Γ(a)` for `a > 0` (Lanczos, g = 7, n = 9).
fn ln_gamma(a: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    let x = a - 1.0;
    let mut s = C[0];
    for (i, c) in C.iter().enumerate().skip(1) {
        s += c / (x + i as f64);
    }
    let t = x + 7.5;
    0.5 * std::f64::consts::TAU.ln() + (x + 0.5) * t.ln() - t + s.ln()
}

/// The `probability` quantile of the χ² distribution with `dof` degrees of freedom (the gate
/// `χ²_{n_z}(0.999)` of theory.md §C.5), by bisection on `P(dof/2, x/2)`.
pub fn chi2_quantile(probability: f64, dof: usize) -> f64 {
    let a = dof as f64 / 2.0;
    let (mut lo, mut hi) = (0.0, 1.0);
    while gamma_p(a, hi / 2.0) < probability {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if gamma_p(a, mid / 2.0) < probability { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi2_quantiles_match_tables() {
        // scipy.stats.chi2.ppf(0.999, k) for k = 1, 2, 4.
        assert!((chi2_quantile(0.999, 1) - 10.827566170662733).abs() < 1e-9);
        assert!((chi2_quantile(0.999, 2) - 13.815510557964274).abs() < 1e-9);
        assert!((chi2_quantile(0.999, 4) - 18.46682695290317).abs() < 1e-9);
    }

    #[test]
    fn merging_preserves_mass_and_moments() {
        let p = SMatrix::<f64, 2, 2>::identity();
        let mut mix = vec![
            Gaussian { weight: 0.6, mean: SVector::<f64, 2>::new(0.0, 0.0), cov: p },
            Gaussian { weight: 0.3, mean: SVector::<f64, 2>::new(1.0, 0.0), cov: p },
            Gaussian { weight: 0.1, mean: SVector::<f64, 2>::new(50.0, 0.0), cov: p },
            Gaussian { weight: 1e-7, mean: SVector::<f64, 2>::new(-50.0, 0.0), cov: p },
        ];
        reduce(&mut mix, &MixtureReduction::default());
        assert_eq!(mix.len(), 2);
        assert!((mix[0].weight - 0.9 / (1.0 - 1e-7) / (1.0 / (1.0 - 1e-7))).abs() < 1e-6);
        assert!((mix[0].mean[0] - 1.0 / 3.0).abs() < 1e-12);
        // P = Σ w (P_l + d dᵀ)/w̃: 1 + (0.6·(1/3)² + 0.3·(2/3)²)/0.9 = 1 + 2/9.
        assert!((mix[0].cov[(0, 0)] - (1.0 + 2.0 / 9.0)).abs() < 1e-12);
        let total: f64 = mix.iter().map(|g| g.weight).sum();
        assert!((total - 1.0).abs() < 1e-12);
    }
}
