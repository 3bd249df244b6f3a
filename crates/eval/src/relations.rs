//! The relations error of Kümmerle et al., "On measuring the accuracy of SLAM algorithms",
//! Autonomous Robots 27(4), 2009 (theory.md §F.4).
//!
//! A relation `δ*_ij = x_i⁻¹ x_j` is a trusted relative pose between the poses at two times
//! (for the CARMEN logs, manually verified scan matches). The estimate's relation is
//! `δ_ij = x̂_i⁻¹ x̂_j` and its error `ε_ij = δ_ij ⊖ δ*_ij = δ*_ij⁻¹ δ_ij`; reported are the mean
//! and population standard deviation of `|trans(ε)|` (m) and `|rot(ε)|` (the rotation angle,
//! degrees), and of their squares (the paper's `ε(δ)` sums the squares).
//!
//! Matching the relation's stamps to the estimate: [`RelationMatching::Exact`] takes the
//! estimate's pose nearest in time within a tolerance; [`RelationMatching::Interpolate`] does the
//! same, and otherwise interpolates geodesically between the two estimate poses around the stamp.
//! How each relation was matched is counted in the result; relations that cannot be matched are
//! counted and left out (an error only if none is left).

use slam_core::{LieGroup, Se3, TimeDelta, Timestamp, Trajectory};

use crate::error::EvalError;
use crate::stats::mean_std;

/// One relation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Relation {
    /// Time of the pose whose frame the relation is in.
    pub t_from: Timestamp,
    /// Time of the other pose.
    pub t_to: Timestamp,
    /// The pose at `t_to` in the frame of the pose at `t_from`.
    pub from_from_to: Se3,
}

/// How relation stamps are matched to the estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RelationMatching {
    /// The nearest estimate pose within `tolerance`.
    Exact {
        /// Largest accepted time difference.
        tolerance: TimeDelta,
    },
    /// As `Exact`, else geodesic interpolation between the two bracketing estimate poses.
    Interpolate {
        /// Largest time difference still taken as an exact match.
        tolerance: TimeDelta,
    },
}

impl Default for RelationMatching {
    /// Exact within 1 µs (the CARMEN stamps have six decimals).
    fn default() -> Self {
        Self::Exact { tolerance: TimeDelta::from_nanos(1_000) }
    }
}

impl std::fmt::Display for RelationMatching {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Exact { tolerance } => write!(f, "exact within {tolerance}"),
            Self::Interpolate { tolerance } => {
                write!(f, "exact within {tolerance}, else interpolated")
            }
        }
    }
}

/// The error of one matched relation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelationError {
    /// Index of the relation in the input.
    pub index: usize,
    /// `|trans(ε)|`, m.
    pub trans_m: f64,
    /// `|rot(ε)|`, rad.
    pub rot_rad: f64,
    /// Whether either end was interpolated.
    pub interpolated: bool,
}

/// The result of [`relations_error`].
#[derive(Clone, Debug, PartialEq)]
pub struct RelationsResult {
    /// Matched relations (those the statistics are over).
    pub n: usize,
    /// Relations in the input.
    pub n_relations: usize,
    /// Matched with both ends exact.
    pub n_exact: usize,
    /// Matched with at least one end interpolated.
    pub n_interpolated: usize,
    /// Not matched (left out).
    pub n_unmatched: usize,
    /// Mean of `|trans(ε)|`, m.
    pub trans_mean: f64,
    /// Population standard deviation of `|trans(ε)|`, m.
    pub trans_std: f64,
    /// Mean of `|rot(ε)|`, degrees.
    pub rot_mean_deg: f64,
    /// Population standard deviation of `|rot(ε)|`, degrees.
    pub rot_std_deg: f64,
    /// Mean of `|trans(ε)|²`, m².
    pub trans2_mean: f64,
    /// Population standard deviation of `|trans(ε)|²`, m².
    pub trans2_std: f64,
    /// Mean of `|rot(ε)|²`, deg².
    pub rot2_mean_deg2: f64,
    /// Population standard deviation of `|rot(ε)|²`, deg².
    pub rot2_std_deg2: f64,
    /// Every matched relation's error.
    pub errors: Vec<RelationError>,
}

/// The estimate's pose at `t`, and whether it was interpolated.
fn pose_at(
    estimate: &Trajectory<Se3>,
    t: Timestamp,
    matching: RelationMatching,
) -> Option<(Se3, bool)> {
    let (RelationMatching::Exact { tolerance } | RelationMatching::Interpolate { tolerance }) =
        matching;
    if let Some(i) = estimate.nearest_index(t, tolerance.as_nanos()) {
        return Some((estimate.as_slice()[i].pose, false));
    }
    match matching {
        RelationMatching::Exact { .. } => None,
        RelationMatching::Interpolate { .. } => estimate.interpolate(t).ok().map(|p| (p, true)),
    }
}

/// The relations error of `estimate` (module docs).
pub fn relations_error(
    relations: &[Relation],
    estimate: &Trajectory<Se3>,
    matching: RelationMatching,
) -> Result<RelationsResult, EvalError> {
    let (RelationMatching::Exact { tolerance } | RelationMatching::Interpolate { tolerance }) =
        matching;
    if tolerance.as_nanos() < 0 {
        return Err(EvalError::InvalidOption {
            what: "relation stamp tolerance",
            value: tolerance.to_string(),
            expected: "zero or positive",
        });
    }
    let mut errors = Vec::new();
    for (index, r) in relations.iter().enumerate() {
        let (Some((a, ia)), Some((b, ib))) =
            (pose_at(estimate, r.t_from, matching), pose_at(estimate, r.t_to, matching))
        else {
            continue;
        };
        let eps = r.from_from_to.between(&a.between(&b));
        let (trans_m, rot_rad) = (eps.translation().norm(), eps.rotation().angle_rad());
        if !(trans_m.is_finite() && rot_rad.is_finite()) {
            return Err(EvalError::NonFinite { what: "relation error", index });
        }
        errors.push(RelationError { index, trans_m, rot_rad, interpolated: ia || ib });
    }
    if errors.is_empty() {
        return Err(EvalError::NoRelationsMatched {
            n_relations: relations.len(),
            matching: matching.to_string(),
        });
    }
    let trans: Vec<f64> = errors.iter().map(|e| e.trans_m).collect();
    let rot: Vec<f64> = errors.iter().map(|e| e.rot_rad.to_degrees()).collect();
    let sq = |v: &[f64]| v.iter().map(|x| x * x).collect::<Vec<f64>>();
    let (trans_mean, trans_std) = mean_std(&trans);
    let (rot_mean_deg, rot_std_deg) = mean_std(&rot);
    let (trans2_mean, trans2_std) = mean_std(&sq(&trans));
    let (rot2_mean_deg2, rot2_std_deg2) = mean_std(&sq(&rot));
    let n_interpolated = errors.iter().filter(|e| e.interpolated).count();
    Ok(RelationsResult {
        n: errors.len(),
        n_relations: relations.len(),
        n_exact: errors.len() - n_interpolated,
        n_interpolated,
        n_unmatched: relations.len() - errors.len(),
        trans_mean,
        trans_std,
        rot_mean_deg,
        rot_std_deg,
        trans2_mean,
        trans2_std,
        rot2_mean_deg2,
        rot2_std_deg2,
        errors,
    })
}
