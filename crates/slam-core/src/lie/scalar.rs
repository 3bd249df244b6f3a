//! The scalar functions of the rotation angle that the closed forms of `exp`, `log` and their
//! Jacobians are built from, each evaluated without catastrophic cancellation.
//!
//! Below `SERIES_THETA2` (θ < 0.5) the functions with a removable singularity at 0 are summed
//! from their Taylor series (alternating, terms falling by at least θ²/20, so 12 terms reach
//! round-off); above it the closed forms lose at most a few ulps.

/// Below this θ² the series are used.
const SERIES_THETA2: f64 = 0.25;

/// Sum of `Σ_k (−x)^k · c_k` for the first `coeffs.len()` terms (Horner).
fn alternating_series(x: f64, coeffs: &[f64]) -> f64 {
    coeffs.iter().rev().fold(0.0, |acc, c| c - x * acc)
}

/// `1/n!` for `n = 0..=25`.
const INV_FACT: [f64; 26] = {
    let mut t = [1.0; 26];
    let mut n = 1;
    while n < 26 {
        t[n] = t[n - 1] / n as f64;
        n += 1;
    }
    t
};

/// `A(θ) = sin θ / θ`.
pub(crate) fn sinc(theta: f64, theta2: f64) -> f64 {
    if theta2 < SERIES_THETA2 {
        // Σ (−θ²)^k / (2k+1)!
        let c: [f64; 10] = core::array::from_fn(|k| INV_FACT[2 * k + 1]);
        alternating_series(theta2, &c)
    } else {
        theta.sin() / theta
    }
}

/// `B(θ) = (1 − cos θ) / θ²`.
pub(crate) fn one_minus_cos_over_t2(theta: f64, theta2: f64) -> f64 {
    if theta2 < SERIES_THETA2 {
        // Σ (−θ²)^k / (2k+2)!
        let c: [f64; 10] = core::array::from_fn(|k| INV_FACT[2 * k + 2]);
        alternating_series(theta2, &c)
    } else {
        let s = (0.5 * theta).sin();
        2.0 * s * s / theta2
    }
}

/// `C(θ) = (θ − sin θ) / θ³`.
pub(crate) fn t_minus_sin_over_t3(theta: f64, theta2: f64) -> f64 {
    if theta2 < SERIES_THETA2 {
        // Σ (−θ²)^k / (2k+3)!
        let c: [f64; 10] = core::array::from_fn(|k| INV_FACT[2 * k + 3]);
        alternating_series(theta2, &c)
    } else {
        (theta - theta.sin()) / (theta2 * theta)
    }
}

/// `D(θ) = 1/θ² − (1 + cos θ) / (2 θ sin θ) = 1/θ² − cot(θ/2) / (2θ)`, the coefficient of
/// `(φ^)²` in `J_r⁻¹(φ)`; finite at θ = π (`1/π²`).
pub(crate) fn jr_inv_coeff(theta: f64, theta2: f64) -> f64 {
    if theta2 < SERIES_THETA2 {
        // 1/12 + θ²/720 + θ⁴/30240 + θ⁶/1209600 + θ⁸/47900160 + ...
        // = Σ_k |B_{2k+2}| θ^{2k} / (2k+2)!   (Bernoulli numbers)
        const C: [f64; 8] = [
            1.0 / 12.0,
            1.0 / 720.0,
            1.0 / 30240.0,
            1.0 / 1209600.0,
            1.0 / 47900160.0,
            691.0 / 1307674368000.0,
            1.0 / 74724249600.0,
            3617.0 / 10670622842880000.0,
        ];
        C.iter().rev().fold(0.0, |acc, c| c + theta2 * acc)
    } else {
        let half = 0.5 * theta;
        1.0 / theta2 - half.cos() / (2.0 * theta * half.sin())
    }
}

/// `(θ/2) · cot(θ/2)`, the diagonal of the inverse of the SE(2) `V` matrix; 1 at θ = 0.
pub(crate) fn half_theta_cot_half_theta(theta: f64, theta2: f64) -> f64 {
    if theta2 < SERIES_THETA2 {
        // x cot x = 1 − Σ 2^{2k} |B_{2k}| x^{2k} / (2k)!, x = θ/2  ⇒  1 − θ²/12 − θ⁴/720 − ...
        1.0 - theta2 * jr_inv_coeff(theta, theta2)
    } else {
        let half = 0.5 * theta;
        half * half.cos() / half.sin()
    }
}

/// The three coefficients of the `Q(φ, ρ)` block of the SE(3) left Jacobian (Barfoot,
/// *State Estimation for Robotics*, eq. 7.86):
/// `c1 = (θ − sin θ)/θ³`, `c2 = (θ² + 2 cos θ − 2)/(2θ⁴)`, `c3 = (2θ − 3 sin θ + θ cos θ)/(2θ⁵)`.
pub(crate) fn se3_q_coeffs(theta: f64, theta2: f64) -> (f64, f64, f64) {
    let c1 = t_minus_sin_over_t3(theta, theta2);
    if theta2 < SERIES_THETA2 {
        // c2 = Σ_{k≥2} (−1)^k θ^{2k−4} / (2k)!
        let c2c: [f64; 10] = core::array::from_fn(|i| INV_FACT[2 * (i + 2)]);
        // c3 = Σ_{k≥2} (−1)^k (k − 1) θ^{2k−4} / (2k+1)!
        let c3c: [f64; 10] = core::array::from_fn(|i| (i + 1) as f64 * INV_FACT[2 * (i + 2) + 1]);
        (c1, alternating_series(theta2, &c2c), alternating_series(theta2, &c3c))
    } else {
        let (s, c) = theta.sin_cos();
        let t4 = theta2 * theta2;
        let c2 = (theta2 + 2.0 * c - 2.0) / (2.0 * t4);
        let c3 = (2.0 * theta - 3.0 * s + theta * c) / (2.0 * t4 * theta);
        (c1, c2, c3)
    }
}

/// `(θ − sin θ)/θ²` and `(1 − cos θ)/θ²` for a signed planar angle θ (SE(2) Jacobians).
pub(crate) fn se2_coeffs(theta: f64) -> (f64, f64) {
    let theta2 = theta * theta;
    (theta * t_minus_sin_over_t3(theta, theta2), one_minus_cos_over_t2(theta, theta2))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference values in extended precision are hard to come by without a dependency, so
    /// compare the two branches where both are accurate (θ near the switch point) and the
    /// series against the exact limits.
    #[test]
    fn branches_agree_at_the_switch() {
        for &theta in &[0.49, 0.4999999, 0.5, 0.5000001, 0.51] {
            let t2: f64 = theta * theta;
            let closed_a = theta.sin() / theta;
            let closed_b = (1.0 - theta.cos()) / t2;
            let closed_c = (theta - theta.sin()) / (t2 * theta);
            let closed_d = 1.0 / t2 - (1.0 + theta.cos()) / (2.0 * theta * theta.sin());
            assert!((sinc(theta, t2) - closed_a).abs() < 1e-15);
            assert!((one_minus_cos_over_t2(theta, t2) - closed_b).abs() < 1e-15);
            assert!((t_minus_sin_over_t3(theta, t2) - closed_c).abs() < 1e-14);
            assert!((jr_inv_coeff(theta, t2) - closed_d).abs() < 1e-14);
            let (c1, c2, c3) = se3_q_coeffs(theta, t2);
            let (s, c) = theta.sin_cos();
            assert!((c1 - closed_c).abs() < 1e-14);
            assert!((c2 - (t2 + 2.0 * c - 2.0) / (2.0 * t2 * t2)).abs() < 1e-13);
            assert!(
                (c3 - (2.0 * theta - 3.0 * s + theta * c) / (2.0 * t2 * t2 * theta)).abs() < 1e-12
            );
            let hc = half_theta_cot_half_theta(theta, t2);
            assert!((hc - 0.5 * theta / (0.5 * theta).tan()).abs() < 1e-15);
        }
    }

    #[test]
    fn limits_at_zero() {
        assert_eq!(sinc(0.0, 0.0), 1.0);
        assert_eq!(one_minus_cos_over_t2(0.0, 0.0), 0.5);
        assert_eq!(t_minus_sin_over_t3(0.0, 0.0), 1.0 / 6.0);
        assert_eq!(jr_inv_coeff(0.0, 0.0), 1.0 / 12.0);
        assert_eq!(se3_q_coeffs(0.0, 0.0), (1.0 / 6.0, 1.0 / 24.0, 1.0 / 120.0));
        assert_eq!(half_theta_cot_half_theta(0.0, 0.0), 1.0);
        assert_eq!(se2_coeffs(0.0), (0.0, 0.5));
    }

    #[test]
    fn jr_inv_coeff_is_finite_at_pi() {
        let pi = core::f64::consts::PI;
        let d = jr_inv_coeff(pi, pi * pi);
        assert!((d - 1.0 / (pi * pi)).abs() < 1e-16);
    }
}
