//! The SO(3) quantities the per-sample update needs, computed together from one rotation
//! vector so that the hot loop evaluates each scalar coefficient once and forms no `(φ^)²`
//! product (`(φ^)² = φφᵀ − θ² I`).
//!
//! Below θ = 1 rad every coefficient is summed from its Taylor series in θ² by Estrin's scheme
//! (twelve terms: the series of `D` has radius 2π, the others are entire, so the truncation is
//! below 10⁻¹⁹ relative; no trigonometry, no division, no cancellation). Above, the closed
//! forms use the half angle, which stays accurate up to and past π. slam-core's `So3` maps are
//! the reference these are tested against.

use nalgebra::{Matrix3, Vector3};

/// Below this θ² the coefficients come from their series.
const SERIES_THETA2: f64 = 1.0;

/// Powers `x, x², x⁴, x⁸` for Estrin's scheme (short dependency chains: the hot loop is
/// latency-bound, and Horner's rule over nine terms is nine multiply-adds deep).
#[derive(Clone, Copy)]
struct Powers {
    x: f64,
    x2: f64,
    x4: f64,
    x8: f64,
}

impl Powers {
    #[inline(always)]
    fn new(x: f64) -> Self {
        let x2 = x * x;
        let x4 = x2 * x2;
        Self { x, x2, x4, x8: x4 * x4 }
    }
    /// `Σ_k c_k x^k`, summed to the last term that matters for this `x`: twelve terms up to
    /// `x = 1`, eight up to `x = 1/4`, six up to `x = 1/100` (for every series here the first
    /// omitted term is below 3·10⁻¹⁷ of the sum, under half an ulp).
    #[inline(always)]
    fn eval(&self, c: &[f64; 12]) -> f64 {
        let x = self.x;
        let g0 = (c[0] + c[1] * x) + self.x2 * (c[2] + c[3] * x);
        if x < 0.01 {
            return g0 + self.x4 * (c[4] + c[5] * x);
        }
        let g1 = (c[4] + c[5] * x) + self.x2 * (c[6] + c[7] * x);
        if x < 0.25 {
            return g0 + self.x4 * g1;
        }
        let g2 = (c[8] + c[9] * x) + self.x2 * (c[10] + c[11] * x);
        g0 + self.x4 * g1 + self.x8 * g2
    }
}

/// `(−1)^k/(2k+1)!`: the series of `A = sin θ/θ` in θ².
const A_SERIES: [f64; 12] = [
    1.0,
    -0.16666666666666666,
    0.008333333333333333,
    -0.0001984126984126984,
    2.7557319223985893e-06,
    -2.505210838544172e-08,
    1.6059043836821613e-10,
    -7.647163731819816e-13,
    2.8114572543455206e-15,
    -8.22063524662433e-18,
    1.9572941063391263e-20,
    -3.868170170630684e-23,
];
/// `(−1)^k/(2k+2)!`: `B = (1 − cos θ)/θ²`.
const B_SERIES: [f64; 12] = [
    0.5,
    -0.041666666666666664,
    0.001388888888888889,
    -2.48015873015873e-05,
    2.755731922398589e-07,
    -2.08767569878681e-09,
    1.1470745597729725e-11,
    -4.779477332387385e-14,
    1.5619206968586225e-16,
    -4.110317623312165e-19,
    8.896791392450574e-22,
    -1.6117375710961184e-24,
];
/// `(−1)^k/(2k+3)!`: `C = (θ − sin θ)/θ³`.
const C_SERIES: [f64; 12] = [
    0.16666666666666666,
    -0.008333333333333333,
    0.0001984126984126984,
    -2.7557319223985893e-06,
    2.505210838544172e-08,
    -1.6059043836821613e-10,
    7.647163731819816e-13,
    -2.8114572543455206e-15,
    8.22063524662433e-18,
    -1.9572941063391263e-20,
    3.868170170630684e-23,
    -6.446950284384474e-26,
];
/// `|B_{2k+2}|/(2k+2)!` (Bernoulli numbers): `D = 1/θ² − cot(θ/2)/(2θ)`.
const D_SERIES: [f64; 12] = [
    0.08333333333333333,
    0.001388888888888889,
    3.306878306878307e-05,
    8.267195767195768e-07,
    2.08767569878681e-08,
    5.284190138687493e-10,
    1.3382536530684679e-11,
    3.3896802963225827e-13,
    8.586062056277845e-15,
    2.174868698558062e-16,
    5.5090028283602295e-18,
    1.3954464685812522e-19,
];
/// `2(k+1) |B_{2k+4}|/(2k+4)!`: `D′(θ)/θ`.
const DD_SERIES: [f64; 12] = [
    0.002777777777777778,
    0.00013227513227513228,
    4.96031746031746e-06,
    1.670140559029448e-07,
    5.2841901386874934e-09,
    1.6059043836821613e-10,
    4.745552414851616e-12,
    1.3737699290044552e-13,
    3.914763657404511e-15,
    1.1018005656720459e-16,
    3.069982230878755e-18,
    8.483296895110721e-20,
];

/// `A = sin θ/θ` and `B = (1 − cos θ)/θ²`: enough for `Exp`.
#[inline(always)]
pub(crate) fn exp_coefficients(theta2: f64) -> (f64, f64) {
    if theta2 < SERIES_THETA2 {
        let x = Powers::new(theta2);
        (x.eval(&A_SERIES), x.eval(&B_SERIES))
    } else {
        let theta = theta2.sqrt();
        let (sh, ch) = (0.5 * theta).sin_cos();
        (2.0 * sh * ch / theta, 2.0 * sh * sh / theta2)
    }
}

/// `A`, `B` and `C = (θ − sin θ)/θ³`: `Exp` and `J_r`.
#[inline(always)]
pub(crate) fn exp_jacobian_coefficients(theta2: f64) -> (f64, f64, f64) {
    if theta2 < SERIES_THETA2 {
        let x = Powers::new(theta2);
        (x.eval(&A_SERIES), x.eval(&B_SERIES), x.eval(&C_SERIES))
    } else {
        let theta = theta2.sqrt();
        let (sh, ch) = (0.5 * theta).sin_cos();
        let s = 2.0 * sh * ch;
        (s / theta, 2.0 * sh * sh / theta2, (theta - s) / (theta2 * theta))
    }
}

/// Every coefficient of the tangent scheme at one θ: `A`, `B`, `C`, `D` (of `J_r⁻¹`) and
/// `D′(θ)/θ` (of the derivative of `J_r⁻¹(θ) ω` with respect to θ).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Coefficients {
    pub(crate) a: f64,
    pub(crate) b: f64,
    pub(crate) c: f64,
    pub(crate) d: f64,
    pub(crate) dd: f64,
}

impl Coefficients {
    #[inline(always)]
    pub(crate) fn new(theta2: f64) -> Self {
        if theta2 < SERIES_THETA2 {
            let x = Powers::new(theta2);
            Self {
                a: x.eval(&A_SERIES),
                b: x.eval(&B_SERIES),
                c: x.eval(&C_SERIES),
                d: x.eval(&D_SERIES),
                dd: x.eval(&DD_SERIES),
            }
        } else {
            let theta = theta2.sqrt();
            let (sh, ch) = (0.5 * theta).sin_cos();
            let s = 2.0 * sh * ch;
            let cot_half = ch / sh;
            Self {
                a: s / theta,
                b: 2.0 * sh * sh / theta2,
                c: (theta - s) / (theta2 * theta),
                d: 1.0 / theta2 - cot_half / (2.0 * theta),
                // D′/θ = −2/θ⁴ + 1/(4θ² sin²(θ/2)) + cot(θ/2)/(2θ³)
                dd: -2.0 / (theta2 * theta2)
                    + 1.0 / (4.0 * theta2 * sh * sh)
                    + cot_half / (2.0 * theta2 * theta),
            }
        }
    }
}

/// `x I + z φφᵀ` (symmetric).
#[inline(always)]
pub(crate) fn identity_plus_outer(phi: &Vector3<f64>, x: f64, z: f64) -> Matrix3<f64> {
    let (p, q, r) = (phi.x, phi.y, phi.z);
    let (zp, zq) = (z * p, z * q);
    let (pq, pr, qr) = (zp * q, zp * r, zq * r);
    Matrix3::new(x + zp * p, pq, pr, pq, x + zq * q, qr, pr, qr, x + z * r * r)
}

/// `x I + y φ^ + z φφᵀ`: the shape of `Exp`, `J_r`, `J_r⁻¹` with `(φ^)² = φφᵀ − θ²I`.
#[inline(always)]
pub(crate) fn rodrigues_like(phi: &Vector3<f64>, x: f64, y: f64, z: f64) -> Matrix3<f64> {
    let (p, q, r) = (phi.x, phi.y, phi.z);
    let (zp, zq, zr) = (z * p, z * q, z * r);
    let (yp, yq, yr) = (y * p, y * q, y * r);
    Matrix3::new(
        x + zp * p,
        zp * q - yr,
        zp * r + yq,
        zq * p + yr,
        x + zq * q,
        zq * r - yp,
        zr * p - yq,
        zr * q + yp,
        x + zr * r,
    )
}

/// `Exp(φ) = I + A φ^ + B (φ^)²`.
#[inline(always)]
pub(crate) fn exp_with(phi: &Vector3<f64>, theta2: f64, a: f64, b: f64) -> Matrix3<f64> {
    rodrigues_like(phi, 1.0 - b * theta2, a, b)
}

/// `J_r(φ) = I − B φ^ + C (φ^)²`.
#[inline(always)]
pub(crate) fn right_jacobian_with(phi: &Vector3<f64>, theta2: f64, b: f64, c: f64) -> Matrix3<f64> {
    rodrigues_like(phi, 1.0 - c * theta2, -b, c)
}

/// `J_r⁻¹(φ) = I + ½ φ^ + D (φ^)²`.
#[inline(always)]
pub(crate) fn right_jacobian_inverse_with(phi: &Vector3<f64>, theta2: f64, d: f64) -> Matrix3<f64> {
    rodrigues_like(phi, 1.0 - d * theta2, 0.5, d)
}

/// `∂(J_r⁻¹(θ) ω)/∂θ = −½ ω^ + D [(θ·ω) I + θωᵀ − 2ωθᵀ] + (D′/θ) (θ × (θ × ω)) θᵀ`,
/// gathered as `−½ ω^ + D(θ·ω) I + (Dθ) ωᵀ + z θᵀ` with `z = (D′/θ) θ×(θ×ω) − 2D ω`.
#[inline(always)]
pub(crate) fn d_right_jacobian_inverse_times(
    theta: &Vector3<f64>,
    omega: &Vector3<f64>,
    d: f64,
    dd: f64,
) -> Matrix3<f64> {
    let tw = theta.dot(omega);
    // θ × (θ × ω) = θ (θ·ω) − ω θ²
    let q = theta * tw - omega * theta.norm_squared();
    let z = q * dd - omega * (2.0 * d);
    let y = theta * d;
    let diag = d * tw;
    let (hx, hy, hz) = (0.5 * omega.x, 0.5 * omega.y, 0.5 * omega.z);
    let e = |r: usize, c: usize| y[r] * omega[c] + z[r] * theta[c];
    Matrix3::new(
        e(0, 0) + diag,
        e(0, 1) + hz,
        e(0, 2) - hy,
        e(1, 0) - hz,
        e(1, 1) + diag,
        e(1, 2) + hx,
        e(2, 0) + hy,
        e(2, 1) - hx,
        e(2, 2) + diag,
    )
}

/// `A`, `B` and `D`: what the tangent scheme's mean needs.
#[inline(always)]
pub(crate) fn mean_coefficients(theta2: f64) -> (f64, f64, f64) {
    if theta2 < SERIES_THETA2 {
        let x = Powers::new(theta2);
        (x.eval(&A_SERIES), x.eval(&B_SERIES), x.eval(&D_SERIES))
    } else {
        let k = Coefficients::new(theta2);
        (k.a, k.b, k.d)
    }
}

/// `a^ M` (the cross product of `a` with every column of `M`).
#[inline(always)]
pub(crate) fn hat_mul(a: &Vector3<f64>, m: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::from_columns(&[
        a.cross(&m.column(0).into_owned()),
        a.cross(&m.column(1).into_owned()),
        a.cross(&m.column(2).into_owned()),
    ])
}

/// `(M + Mᵀ)/2`.
#[inline(always)]
pub(crate) fn symmetrized(m: &Matrix3<f64>) -> Matrix3<f64> {
    (m + m.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use slam_core::lie::hat;
    use slam_core::{LieGroup, So3};

    fn angles() -> Vec<f64> {
        let mut v = vec![0.0, 1e-9, 1e-6, 1e-3, 0.1, 0.3, 0.5, 0.99, 1.0, 1.01, 2.0, 3.0];
        v.push(core::f64::consts::PI - 1e-6);
        v
    }

    fn axis() -> Vector3<f64> {
        Vector3::new(0.3, -0.5, 0.8).normalize()
    }

    #[test]
    fn maps_agree_with_slam_core() {
        for theta in angles() {
            let phi = axis() * theta;
            let t2 = phi.norm_squared();
            let k = Coefficients::new(t2);
            let (a, b) = exp_coefficients(t2);
            let (a2, b2, c2) = exp_jacobian_coefficients(t2);
            assert_eq!((a, b), (k.a, k.b));
            assert_eq!((a2, b2, c2), (k.a, k.b, k.c));
            let tol = 4e-16;
            assert!((exp_with(&phi, t2, k.a, k.b) - So3::exp(&phi).matrix()).amax() < tol);
            assert!(
                (right_jacobian_with(&phi, t2, k.b, k.c) - So3::right_jacobian(&phi)).amax() < tol
            );
            let rel = (right_jacobian_inverse_with(&phi, t2, k.d)
                - So3::right_jacobian_inverse(&phi))
            .amax()
                / So3::right_jacobian_inverse(&phi).amax();
            assert!(rel < 1e-14, "θ = {theta}: {rel}");
        }
    }

    #[test]
    fn derivative_of_inverse_jacobian_product_matches_central_differences() {
        let omega = Vector3::new(0.7, -0.2, 0.4);
        for theta in angles() {
            if theta > 3.0 {
                continue;
            }
            let th = axis() * theta + Vector3::new(0.0, 0.0, 1e-3);
            let k = Coefficients::new(th.norm_squared());
            let analytic = d_right_jacobian_inverse_times(&th, &omega, k.d, k.dd);
            let h = 1e-6;
            let mut numeric = Matrix3::zeros();
            for i in 0..3 {
                let mut p = th;
                let mut m = th;
                p[i] += h;
                m[i] -= h;
                let fp = So3::right_jacobian_inverse(&p) * omega;
                let fm = So3::right_jacobian_inverse(&m) * omega;
                numeric.set_column(i, &((fp - fm) / (2.0 * h)));
            }
            assert!((analytic - numeric).amax() < 1e-8, "θ = {theta}\n{analytic}{numeric}");
        }
    }

    #[test]
    fn series_and_closed_forms_meet_at_the_switch() {
        for t2 in [SERIES_THETA2 * (1.0 - 1e-12), SERIES_THETA2] {
            let k = Coefficients::new(t2);
            let theta: f64 = t2.sqrt();
            let (s, c) = theta.sin_cos();
            assert!((k.a - s / theta).abs() < 1e-15);
            assert!((k.b - (1.0 - c) / t2).abs() < 1e-15);
            assert!((k.c - (theta - s) / (t2 * theta)).abs() < 1e-14);
            assert!((k.d - (1.0 / t2 - (1.0 + c) / (2.0 * theta * s))).abs() < 1e-14);
        }
        let below = Coefficients::new(SERIES_THETA2 * (1.0 - 1e-15));
        let above = Coefficients::new(SERIES_THETA2);
        assert!((below.dd - above.dd).abs() < 1e-12 * above.dd.abs());
    }

    #[test]
    fn hat_products() {
        let a = Vector3::new(0.3, -1.0, 2.0);
        let m = Matrix3::new(1.0, 2.0, 3.0, -4.0, 5.0, 6.0, 7.0, -8.0, 9.0);
        assert!((hat_mul(&a, &m) - hat(&a) * m).amax() < 1e-14);
    }
}
