//! "Processing accuracy", defined so that it can be reproduced.
//!
//! The paper reports a "processing accuracy" of 97 % without a definition. Here it is **the
//! share of associated poses whose error after alignment is within both a translation tolerance
//! and a rotation tolerance**: pose `i` counts when `‖p_est,i − p_ref,i‖ ≤ trans_tol_m` and
//! `|Log R(P_i⁻¹ Q_i)| ≤ rot_tol_rad`. The tolerances and the alignment are part of the result
//! and must be stated with the number; the share depends on them entirely (it is 100 % for loose
//! enough tolerances), so it is not comparable with the paper's figure.

use slam_core::{LieGroup, Se3};

use crate::error::EvalError;

/// The result of [`processing_accuracy`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProcessingAccuracy {
    /// Poses within both tolerances.
    pub n_within: usize,
    /// Poses compared.
    pub n: usize,
    /// `n_within / n`.
    pub share: f64,
    /// The translation tolerance, m.
    pub trans_tol_m: f64,
    /// The rotation tolerance, rad.
    pub rot_tol_rad: f64,
}

/// The share of poses of `estimate_aligned` within the tolerances of `reference` (module docs).
pub fn processing_accuracy(
    reference: &[Se3],
    estimate_aligned: &[Se3],
    trans_tol_m: f64,
    rot_tol_rad: f64,
) -> Result<ProcessingAccuracy, EvalError> {
    if reference.len() != estimate_aligned.len() {
        return Err(EvalError::LengthMismatch {
            what: "poses for processing accuracy",
            left: reference.len(),
            right: estimate_aligned.len(),
        });
    }
    if reference.is_empty() {
        return Err(EvalError::TooFewPoses { what: "processing accuracy", required: 1, found: 0 });
    }
    for (what, v) in
        [("translation tolerance (m)", trans_tol_m), ("rotation tolerance (rad)", rot_tol_rad)]
    {
        if !(v.is_finite() && v >= 0.0) {
            return Err(EvalError::InvalidOption {
                what,
                value: v.to_string(),
                expected: "zero or positive and finite",
            });
        }
    }
    let n_within = reference
        .iter()
        .zip(estimate_aligned)
        .filter(|(q, p)| {
            (p.translation() - q.translation()).norm() <= trans_tol_m
                && p.inverse().compose(q).rotation().angle_rad() <= rot_tol_rad
        })
        .count();
    Ok(ProcessingAccuracy {
        n_within,
        n: reference.len(),
        share: n_within as f64 / reference.len() as f64,
        trans_tol_m,
        rot_tol_rad,
    })
}
