//! Information matrices: the SE(3) block conventions and the positive-definiteness check.

use nalgebra::{Matrix2, Matrix3, Matrix6};

/// How the quaternion block of an `EDGE_SE3:QUAT` information matrix is interpreted.
///
/// The file holds the 21 upper-triangle values of a 6×6 matrix `M` in the order
/// `(x, y, z, q_x, q_y, q_z)`, i.e. `M = [[M_tt, M_tq], [M_qt, M_qq]]`. The graph stores the
/// information `Ω` in our tangent order `[φ; t]` (rotation vector first), as the residual
/// `Log(Z⁻¹ Xᵢ⁻¹ Xⱼ)` of a between factor needs it.
///
/// Both conversions only permute and scale by powers of two, so they are exact in floating
/// point and [`se3_information_to_file`](Self::se3_information_to_file) inverts
/// [`se3_information_from_file`](Self::se3_information_from_file) bit for bit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum QuaternionSemantics {
    /// GTSAM 4.3's `readG2o`: the blocks are re-ordered from `(t, q)` to `(φ, t)` and **not**
    /// rescaled, i.e. `M_qq` is taken to weight the rotation vector:
    /// `Ω_φφ = M_qq`, `Ω_φt = M_qt`, `Ω_tφ = M_tq`, `Ω_tt = M_tt`.
    /// This is the project's default (architecture.md §4), so that costs can be compared with
    /// GTSAM digit by digit.
    #[default]
    Gtsam,
    /// g2o's own meaning: `EdgeSE3`'s error is `[t; q_xyz]` of `Z⁻¹ Xᵢ⁻¹ Xⱼ` (with `q_w ≥ 0`),
    /// whose vector part is `q_xyz = sin(‖φ‖/2) φ/‖φ‖ ≈ φ/2`. The matrix weighting the rotation
    /// vector to first order (at zero error) is then
    /// `Ω_φφ = M_qq / 4`, `Ω_φt = M_qt / 2`, `Ω_tφ = M_tq / 2`, `Ω_tt = M_tt`,
    /// so that `[φ; t]ᵀ Ω [φ; t] = [t; φ/2]ᵀ M [t; φ/2]`. For g2o's cost itself (its error,
    /// with `M` as it stands) see [`Se3EdgeError::G2o`](crate::Se3EdgeError::G2o).
    G2o,
}

impl QuaternionSemantics {
    /// The scale of rotation rows/columns: `q ≈ s·φ` with `s = 1` (GTSAM) or `1/2` (g2o).
    fn rotation_scale(self) -> f64 {
        match self {
            Self::Gtsam => 1.0,
            Self::G2o => 0.5,
        }
    }

    /// Converts a file information matrix `M` in `(x, y, z, q_x, q_y, q_z)` order to our
    /// `[φ; t]` order under these semantics (see the variants for the formulas).
    pub fn se3_information_from_file(self, file: &Matrix6<f64>) -> Matrix6<f64> {
        let s = self.rotation_scale();
        // Our index a ↦ (file index, scale).
        let map = |a: usize| if a < 3 { (a + 3, s) } else { (a - 3, 1.0) };
        Matrix6::from_fn(|a, b| {
            let (fa, sa) = map(a);
            let (fb, sb) = map(b);
            file[(fa, fb)] * (sa * sb)
        })
    }

    /// The inverse of [`se3_information_from_file`](Self::se3_information_from_file): our
    /// `[φ; t]` information to the file's `(x, y, z, q_x, q_y, q_z)` order.
    pub fn se3_information_to_file(self, ours: &Matrix6<f64>) -> Matrix6<f64> {
        let inv = 1.0 / self.rotation_scale();
        // File index f ↦ (our index, scale).
        let map = |f: usize| if f < 3 { (f + 3, 1.0) } else { (f - 3, inv) };
        Matrix6::from_fn(|fa, fb| {
            let (a, sa) = map(fa);
            let (b, sb) = map(fb);
            ours[(a, b)] * (sa * sb)
        })
    }
}

/// An information matrix is accepted as positive definite when its smallest eigenvalue exceeds
/// `PD_RELATIVE_EPSILON` times its largest (`λ_min > 10⁻¹² · λ_max`, and `λ_max > 0`).
///
/// The threshold is relative so that a singular matrix is rejected whatever the round-off in
/// its computed eigenvalues (about `10⁻¹⁶ · λ_max`), and small so that genuinely weak but
/// positive-definite information is kept: `parking-garage.g2o` (line 3594) has an edge with
/// `λ_min / λ_max ≈ 3.7 · 10⁻¹⁰`, which GTSAM accepts.
pub const PD_RELATIVE_EPSILON: f64 = 1e-12;

/// The repair of a non-positive-definite information matrix `Ω = V Λ Vᵀ` (opt-in, with
/// [`ReadOptions::repair_non_pd`](super::ReadOptions::repair_non_pd)) replaces each eigenvalue
/// by `max(λᵢ, PD_REPAIR_RELATIVE_FLOOR · λ_max)`: the nearest matrix in the Frobenius norm whose
/// eigenvalues are at least that floor (`10⁻⁹`, a thousand times [`PD_RELATIVE_EPSILON`], so a
/// repaired matrix passes the check again after rounding, when written and read back), then
/// symmetrised. A matrix with `λ_max ≤ 0` (e.g. all zeros) cannot be repaired.
pub const PD_REPAIR_RELATIVE_FLOOR: f64 = 1e-9;

/// The outcome of checking one information matrix.
#[derive(Debug)]
pub(crate) enum PdCheck<M> {
    /// Positive definite: keep it.
    Ok,
    /// Not positive definite: the extreme eigenvalues, and the repaired matrix when
    /// `λ_max > 0`.
    NotPd { smallest: f64, largest: f64, repaired: Option<M> },
}

/// The largest power of two not above `x` (finite, `> 0`): scaling by it is exact.
fn power_of_two_below(x: f64) -> f64 {
    2f64.powi(x.log2().floor() as i32)
}

/// The iteration limit of the symmetric eigen-decomposition (it converges in a few dozen
/// sweeps for these sizes; the limit only guards against pathological input).
const MAX_EIGEN_ITERATIONS: usize = 10_000;

macro_rules! pd_check {
    ($name:ident, $matrix:ty) => {
        /// Checks (and computes the repair of) a symmetric information matrix with finite
        /// entries.
        pub(crate) fn $name(m: &$matrix) -> PdCheck<$matrix> {
            let amax = m.amax();
            if !(amax > 0.0 && amax.is_finite()) {
                return PdCheck::NotPd { smallest: 0.0, largest: 0.0, repaired: None };
            }
            // Work on m / 2ᵏ, whose largest entry is in [1, 2): exact, and nothing overflows.
            let scale = power_of_two_below(amax);
            let n = m / scale;
            // Fast path: Cholesky of N − ε·tr(N)·I succeeding proves
            // λ_min > ε·tr(N) ≥ ε·λ_max (every eigenvalue of a PSD matrix is below its trace).
            let trace = n.trace();
            if trace > 0.0 {
                let shifted = n - <$matrix>::identity() * (PD_RELATIVE_EPSILON * trace);
                if shifted.cholesky().is_some() {
                    return PdCheck::Ok;
                }
            }
            let Some(eigen) =
                nalgebra::SymmetricEigen::try_new(n, f64::EPSILON, MAX_EIGEN_ITERATIONS)
            else {
                return PdCheck::NotPd { smallest: f64::NAN, largest: f64::NAN, repaired: None };
            };
            let smallest = eigen.eigenvalues.min();
            let largest = eigen.eigenvalues.max();
            if largest > 0.0 && smallest > PD_RELATIVE_EPSILON * largest {
                return PdCheck::Ok;
            }
            let repaired = (largest > 0.0).then(|| {
                let floor = PD_REPAIR_RELATIVE_FLOOR * largest;
                let clamped = eigen.eigenvalues.map(|l| l.max(floor));
                let v = &eigen.eigenvectors;
                let r = v * <$matrix>::from_diagonal(&clamped) * v.transpose();
                (r + r.transpose()) * (0.5 * scale)
            });
            PdCheck::NotPd { smallest: smallest * scale, largest: largest * scale, repaired }
        }
    };
}

pd_check!(check_pd2, Matrix2<f64>);
pd_check!(check_pd3, Matrix3<f64>);
pd_check!(check_pd6, Matrix6<f64>);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn semantics_round_trip_exactly() {
        let file = Matrix6::from_fn(|i, j| {
            let (a, b) = (i.min(j) as f64, i.max(j) as f64);
            0.1 + a * 1.37 + b * 0.73 + if i == j { 10.0 } else { 0.0 }
        });
        for s in [QuaternionSemantics::Gtsam, QuaternionSemantics::G2o] {
            let ours = s.se3_information_from_file(&file);
            assert_eq!(s.se3_information_to_file(&ours), file);
            assert_eq!(ours, ours.transpose());
        }
    }

    #[test]
    fn pd_check_and_repair() {
        assert!(matches!(check_pd3(&Matrix3::identity()), PdCheck::Ok));
        let m = Matrix3::new(1.0, 0.0, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0, 4.0);
        let PdCheck::NotPd { smallest, largest, repaired: Some(r) } = check_pd3(&m) else {
            panic!("expected a repairable non-PD matrix");
        };
        assert_eq!(smallest, -2.0);
        assert_eq!(largest, 4.0);
        let expected = Matrix3::new(1.0, 0.0, 0.0, 0.0, 4e-9, 0.0, 0.0, 0.0, 4.0);
        assert!((r - expected).amax() < 1e-15);
        assert!(matches!(check_pd3(&r), PdCheck::Ok));
        assert!(matches!(check_pd2(&Matrix2::zeros()), PdCheck::NotPd { repaired: None, .. }));
        // Huge and tiny scales are handled without overflow.
        assert!(matches!(check_pd2(&Matrix2::new(1e300, 0.0, 0.0, 1e300)), PdCheck::Ok));
        assert!(matches!(check_pd2(&Matrix2::new(1e-300, 0.0, 0.0, 1e-300)), PdCheck::Ok));
        let PdCheck::NotPd { smallest, largest, repaired: Some(r) } =
            check_pd2(&Matrix2::new(1e300, 0.0, 0.0, -1e300))
        else {
            panic!("expected a repairable non-PD matrix");
        };
        assert_eq!((smallest, largest), (-1e300, 1e300));
        assert!((r - Matrix2::new(1e300, 0.0, 0.0, 1e291)).amax() < 1e285);
        // Positive but below the relative threshold.
        let thin = Matrix2::new(1.0, 0.0, 0.0, 1e-13);
        assert!(matches!(check_pd2(&Matrix2::new(1.0, 0.0, 0.0, 1e-11)), PdCheck::Ok));
        assert!(matches!(check_pd2(&thin), PdCheck::NotPd { repaired: Some(_), .. }));
    }
}
