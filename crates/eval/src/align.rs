//! Alignment of an estimate to a reference: Umeyama's least-squares similarity (IEEE PAMI
//! 13(4), 1991) exactly as evo 1.38 implements it (`evo.core.geometry.umeyama_alignment`,
//! theory.md §F.1), and origin alignment.
//!
//! For positions `x_i` (estimate) and `y_i` (reference), `i = 1..n`, in dimension `m`:
//! `μ_x, μ_y` the means, `σ_x² = (1/n) Σ ‖x_i − μ_x‖²`,
//! `Σ_xy = (1/n) Σ (y_i − μ_y)(x_i − μ_x)ᵀ = U D Vᵀ` (singular values descending),
//! `S = I`, or `diag(1, …, 1, −1)` if `det U · det V < 0`; `R = U S Vᵀ`;
//! `c = tr(D S) / σ_x²` for Sim(m), `c = 1` for SE(m); `t = μ_y − c R μ_x`.
//! The aligned pose of `(R_p, p)` is `(R R_p, c R p + t)` (evo scales the translations, then
//! applies the rigid part).
//!
//! **Degenerate input** is an error where evo needs fewer than `m − 1` singular values above
//! machine epsilon: here a singular value counts only if it also exceeds `10⁻¹²` times the largest,
//! so that collinear positions far from the origin, whose cross-covariance has round-off singular
//! values well above epsilon, are caught too (evo would return an arbitrary rotation about the
//! line). Planar data in 3-D (rank 2) is fine, as in evo.
//!
//! SE(2) alignment is Umeyama with `m = 2` on `(x, y)`: a rotation about `z` and a translation in
//! the plane; heights are left alone.

use slam_core::nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use slam_core::{LieGroup, Se3, So3};

use crate::error::EvalError;

/// Which alignment to apply to the estimate before comparing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Alignment {
    /// None.
    None,
    /// The first estimated pose onto the first reference pose (evo's `--align_origin`).
    Origin,
    /// Only the Umeyama scale (evo's `-s` without `-a`).
    ScaleOnly,
    /// Planar rigid: rotation about z, translation in x and y (Umeyama on `(x, y)`).
    Se2,
    /// Rigid (evo's `-a`).
    Se3,
    /// Similarity (evo's `-a -s`): for scale-ambiguous, e.g. monocular, estimates only.
    Sim3,
}

impl Alignment {
    /// The name used in reports and errors.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Origin => "origin",
            Self::ScaleOnly => "scale",
            Self::Se2 => "SE(2)",
            Self::Se3 => "SE(3)",
            Self::Sim3 => "Sim(3)",
        }
    }
}

/// The alignment and the poses it is estimated from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AlignOptions {
    /// Which alignment.
    pub kind: Alignment,
    /// Estimate it from the first `n` associated poses only (evo's `--n_to_align`); `None` for
    /// all. More than there are means all, as in evo.
    pub n_to_align: Option<usize>,
}

impl AlignOptions {
    /// No alignment.
    pub const NONE: Self = Self { kind: Alignment::None, n_to_align: None };
    /// `kind` from all poses.
    pub fn new(kind: Alignment) -> Self {
        Self { kind, n_to_align: None }
    }
}

/// A similarity `p ↦ c R p + t` applied to poses as `(R_p, p) ↦ (R R_p, c R p + t)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    /// `R`.
    pub rotation: So3,
    /// `t`.
    pub translation: Vector3<f64>,
    /// `c`.
    pub scale: f64,
}

impl Similarity {
    /// The identity.
    pub fn identity() -> Self {
        Self { rotation: So3::identity(), translation: Vector3::zeros(), scale: 1.0 }
    }
    /// The aligned pose.
    pub fn apply(&self, pose: &Se3) -> Se3 {
        let r = self.rotation.matrix();
        Se3::new(
            So3::from_matrix_unchecked(r * pose.rotation().matrix()),
            r * (pose.translation() * self.scale) + self.translation,
        )
    }
    /// The 4×4 matrix `[[c R, t], [0, 1]]` (evo's `alignment_transformation_sim3`).
    pub fn to_matrix(&self) -> slam_core::nalgebra::Matrix4<f64> {
        let mut m = slam_core::nalgebra::Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(self.rotation.matrix() * self.scale));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }
}

/// Umeyama's alignment of `estimate` positions onto `reference` positions in dimension `dim`
/// (2: the `(x, y)` components; 3: all), with or without scale. Errors on different lengths,
/// non-finite input and degenerate configurations (module docs).
pub fn umeyama(
    estimate: &[Vector3<f64>],
    reference: &[Vector3<f64>],
    dim: usize,
    with_scale: bool,
) -> Result<Similarity, EvalError> {
    let kind = match (dim, with_scale) {
        (2, false) => "SE(2)",
        (2, true) => "Sim(2)",
        (3, false) => "SE(3)",
        _ => "Sim(3)",
    };
    if !(2..=3).contains(&dim) {
        return Err(EvalError::InvalidOption {
            what: "alignment dimension",
            value: dim.to_string(),
            expected: "2 or 3",
        });
    }
    if estimate.len() != reference.len() {
        return Err(EvalError::LengthMismatch {
            what: "positions to align",
            left: estimate.len(),
            right: reference.len(),
        });
    }
    for (what, pts) in [("estimate positions", estimate), ("reference positions", reference)] {
        if let Some(index) = pts.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(EvalError::NonFinite { what, index });
        }
    }
    let n = estimate.len();
    if n == 0 {
        return Err(EvalError::TooFewPoses { what: "alignment", required: 2, found: 0 });
    }
    let column = |p: &Vector3<f64>| DVector::from_iterator(dim, p.iter().take(dim).copied());
    let nf = n as f64;
    let mean =
        |pts: &[Vector3<f64>]| pts.iter().fold(DVector::zeros(dim), |acc, p| acc + column(p)) / nf;
    let mean_x = mean(estimate);
    let mean_y = mean(reference);
    let sigma_x = estimate.iter().map(|p| (column(p) - &mean_x).norm_squared()).sum::<f64>() / nf;
    let mut cov = DMatrix::<f64>::zeros(dim, dim);
    for (x, y) in estimate.iter().zip(reference) {
        cov += (column(y) - &mean_y) * (column(x) - &mean_x).transpose();
    }
    cov /= nf;
    let svd = cov.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(EvalError::NonFinite { what: "cross-covariance SVD", index: 0 });
    };
    // Sort descending (nalgebra does, but the rank test and S depend on it).
    let mut order: Vec<usize> = (0..dim).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let d: Vec<f64> = order.iter().map(|&k| svd.singular_values[k]).collect();
    let u = DMatrix::from_fn(dim, dim, |r, c| u[(r, order[c])]);
    let v_t = DMatrix::from_fn(dim, dim, |r, c| v_t[(order[r], c)]);
    let threshold = f64::EPSILON.max(d[0] * 1e-12);
    let rank = d.iter().filter(|&&s| s > threshold).count();
    if rank < dim - 1 {
        return Err(EvalError::DegenerateAlignment {
            kind,
            n_points: n,
            needed: dim - 1,
            singular_values: d,
        });
    }
    let mut s = DVector::from_element(dim, 1.0);
    if u.determinant() * v_t.determinant() < 0.0 {
        s[dim - 1] = -1.0;
    }
    let r = &u * DMatrix::from_diagonal(&s) * &v_t;
    let c = if with_scale {
        d.iter().zip(s.iter()).map(|(a, b)| a * b).sum::<f64>() / sigma_x
    } else {
        1.0
    };
    let t = &mean_y - (&r * &mean_x) * c;
    let mut rotation = Matrix3::identity();
    rotation.view_mut((0, 0), (dim, dim)).copy_from(&r);
    let mut translation = Vector3::zeros();
    translation.rows_mut(0, dim).copy_from(&t);
    Ok(Similarity { rotation: So3::from_matrix_unchecked(rotation), translation, scale: c })
}

/// The alignment of `estimate` onto `reference` (associated pose lists of equal length).
pub fn alignment(
    reference: &[Se3],
    estimate: &[Se3],
    options: &AlignOptions,
) -> Result<Similarity, EvalError> {
    if reference.len() != estimate.len() {
        return Err(EvalError::LengthMismatch {
            what: "poses to align",
            left: reference.len(),
            right: estimate.len(),
        });
    }
    if options.n_to_align == Some(0) {
        return Err(EvalError::InvalidOption {
            what: "n_to_align",
            value: "0".into(),
            expected: "at least 1 (or all poses)",
        });
    }
    let n = options.n_to_align.unwrap_or(usize::MAX).min(reference.len());
    let x: Vec<Vector3<f64>> = estimate[..n].iter().map(|p| *p.translation()).collect();
    let y: Vec<Vector3<f64>> = reference[..n].iter().map(|p| *p.translation()).collect();
    match options.kind {
        Alignment::None => Ok(Similarity::identity()),
        Alignment::Origin => {
            let (Some(r0), Some(e0)) = (reference.first(), estimate.first()) else {
                return Err(EvalError::TooFewPoses {
                    what: "origin alignment",
                    required: 1,
                    found: 0,
                });
            };
            let m = r0.compose(&e0.inverse());
            Ok(Similarity { rotation: *m.rotation(), translation: *m.translation(), scale: 1.0 })
        }
        Alignment::ScaleOnly => {
            let full = umeyama(&x, &y, 3, true)?;
            Ok(Similarity { scale: full.scale, ..Similarity::identity() })
        }
        Alignment::Se2 => umeyama(&x, &y, 2, false),
        Alignment::Se3 => umeyama(&x, &y, 3, false),
        Alignment::Sim3 => umeyama(&x, &y, 3, true),
    }
}
