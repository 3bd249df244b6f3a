//! Absolute and relative pose errors (theory.md §F.2–F.3), evo 1.38's `APE` and `RPE`.
//!
//! **APE.** After association and alignment, per pose: `translation_part` is
//! `‖p_est − p_ref‖`; the other relations use `E = P⁻¹ Q` (estimate `P`, reference `Q`, evo's
//! Kümmerle-style `ape_base`): `rotation_part` `‖R(E) − I‖_F`, `full_transformation`
//! `‖E − I₄‖_F`, `rotation_angle` `|Log R(E)|` in radians or degrees.
//!
//! **RPE.** For pose pairs `(i, j)`: `E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j)` and the same relations on
//! `E` (`translation_part` is then `‖t(E)‖`); `point_distance` compares only the lengths
//! `| ‖q_i − q_j‖ − ‖p_i − p_j‖ |`. Pairs ([`RpeDelta`]) are chosen on the (aligned) estimate,
//! or on the reference with `pairs_from_reference`, as evo's `id_pairs_from_delta`:
//! * frames: consecutive `(0, Δ), (Δ, 2Δ), …`, or with `all_pairs` every `(i, i + Δ)`;
//! * metres: consecutive — the path length is summed from the last pair end and a pair closes at
//!   the first pose where it reaches `Δ`; all pairs — from every `i`, the later pose whose path
//!   length from `i` is nearest `Δ`, kept if within `rel_delta_tol · Δ` (evo's default 10 %);
//! * degrees/radians: consecutive — the same with the summed angle between consecutive poses;
//!   all pairs — every `(i, j > i)` whose relative rotation angle is within `Δ ± rel_delta_tol · Δ`.
//!
//! RPE is invariant to a rigid alignment (up to round-off) but not to a Sim(3) one.

use serde::Serialize;
use slam_core::nalgebra::{Matrix3, Matrix4};
use slam_core::{LieGroup, Se3, Timestamp, Trajectory};

use crate::align::{AlignOptions, Similarity, alignment};
use crate::associate::{AssociatedPoses, AssociationOptions, associate};
use crate::error::EvalError;
use crate::stats::Statistics;

/// What part of the pose error is measured (evo's `PoseRelation`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseRelation {
    /// Translation error, m (evo's default).
    TranslationPart,
    /// `‖R(E) − I‖_F` (dimensionless).
    RotationPart,
    /// `‖E − I₄‖_F` (dimensionless, mixes metres and rotation).
    FullTransformation,
    /// Rotation angle, rad.
    RotationAngleRad,
    /// Rotation angle, degrees.
    RotationAngleDeg,
    /// Difference of distances, m (for APE the same as the translation part).
    PointDistance,
}

impl PoseRelation {
    /// The unit of the errors.
    pub fn unit(self) -> &'static str {
        match self {
            Self::TranslationPart | Self::PointDistance => "m",
            Self::RotationAngleRad => "rad",
            Self::RotationAngleDeg => "deg",
            Self::RotationPart | Self::FullTransformation => "",
        }
    }
    /// evo's name (`trans_part`, ...).
    pub fn evo_name(self) -> &'static str {
        match self {
            Self::TranslationPart => "trans_part",
            Self::RotationPart => "rot_part",
            Self::FullTransformation => "full",
            Self::RotationAngleRad => "angle_rad",
            Self::RotationAngleDeg => "angle_deg",
            Self::PointDistance => "point_distance",
        }
    }
}

/// The error of the pose-error matrix `e` (a rigid motion) under `relation` (not used for the
/// APE translation part, which is a distance of positions).
fn error_of(e: &Se3, relation: PoseRelation) -> f64 {
    match relation {
        PoseRelation::TranslationPart | PoseRelation::PointDistance => e.translation().norm(),
        PoseRelation::RotationPart => (e.rotation().matrix() - Matrix3::identity()).norm(),
        PoseRelation::FullTransformation => (e.to_matrix() - Matrix4::identity()).norm(),
        PoseRelation::RotationAngleRad => e.rotation().angle_rad(),
        PoseRelation::RotationAngleDeg => e.rotation().angle_rad().to_degrees(),
    }
}

/// Options of [`ape`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ApeOptions {
    /// What is measured.
    pub relation: PoseRelation,
    /// Alignment before measuring.
    pub align: AlignOptions,
    /// Association by time.
    pub association: AssociationOptions,
}

impl Default for ApeOptions {
    fn default() -> Self {
        Self {
            relation: PoseRelation::TranslationPart,
            align: AlignOptions::NONE,
            association: AssociationOptions::default(),
        }
    }
}

/// The result of [`ape`] or [`rpe`].
#[derive(Clone, Debug, PartialEq)]
pub struct PoseErrorResult {
    /// Statistics of [`PoseErrorResult::errors`].
    pub stats: Statistics,
    /// One error per associated pose (APE) or pair (RPE).
    pub errors: Vec<f64>,
    /// The estimate's stamp of each error (for RPE the pair's second pose).
    pub stamps: Vec<Timestamp>,
    /// The associated reference poses.
    pub reference: Vec<Se3>,
    /// The associated estimate after alignment.
    pub estimate_aligned: Vec<Se3>,
    /// The alignment applied to the estimate.
    pub alignment: Similarity,
    /// RPE only: the index pairs into the associated poses.
    pub pairs: Vec<(usize, usize)>,
    /// Poses of the reference file.
    pub n_reference_poses: usize,
    /// Poses of the estimate file.
    pub n_estimate_poses: usize,
}

/// Associates, aligns, and returns the associated poses (the estimate aligned) and the
/// alignment.
fn prepare(
    reference: &Trajectory<Se3>,
    estimate: &Trajectory<Se3>,
    association: &AssociationOptions,
    align: &AlignOptions,
) -> Result<(AssociatedPoses, Similarity), EvalError> {
    let assoc = associate(reference, estimate, association)?;
    let mut poses = assoc.poses(reference, estimate);
    let sim = alignment(&poses.reference, &poses.estimate, align)?;
    for p in &mut poses.estimate {
        *p = sim.apply(p);
    }
    Ok((poses, sim))
}

/// APE errors of associated, aligned poses.
pub fn ape_errors(reference: &[Se3], estimate: &[Se3], relation: PoseRelation) -> Vec<f64> {
    reference
        .iter()
        .zip(estimate)
        .map(|(q, p)| match relation {
            PoseRelation::TranslationPart | PoseRelation::PointDistance => {
                (p.translation() - q.translation()).norm()
            }
            _ => error_of(&p.inverse().compose(q), relation),
        })
        .collect()
}

/// The absolute pose error of `estimate` against `reference` (module docs).
pub fn ape(
    reference: &Trajectory<Se3>,
    estimate: &Trajectory<Se3>,
    options: &ApeOptions,
) -> Result<PoseErrorResult, EvalError> {
    let (AssociatedPoses { reference: reference_poses, estimate: aligned, stamps }, sim) =
        prepare(reference, estimate, &options.association, &options.align)?;
    let errors = ape_errors(&reference_poses, &aligned, options.relation);
    Ok(PoseErrorResult {
        stats: Statistics::from_errors(&errors)?,
        errors,
        stamps,
        reference: reference_poses,
        estimate_aligned: aligned,
        alignment: sim,
        pairs: Vec::new(),
        n_reference_poses: reference.len(),
        n_estimate_poses: estimate.len(),
    })
}

/// The spacing of RPE pairs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RpeDelta {
    /// Frames (evo `-u f`; the default, Δ = 1).
    Frames(usize),
    /// Metres of path (evo `-u m`).
    Meters(f64),
    /// Degrees of rotation (evo `-u d`).
    Degrees(f64),
    /// Radians of rotation (evo `-u r`).
    Radians(f64),
}

impl std::fmt::Display for RpeDelta {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Frames(n) => write!(f, "{n} frames"),
            Self::Meters(m) => write!(f, "{m} m"),
            Self::Degrees(d) => write!(f, "{d} deg"),
            Self::Radians(r) => write!(f, "{r} rad"),
        }
    }
}

/// Options of [`rpe`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RpeOptions {
    /// What is measured.
    pub relation: PoseRelation,
    /// Pair spacing.
    pub delta: RpeDelta,
    /// Every pair instead of consecutive ones (the TUM benchmark's choice).
    pub all_pairs: bool,
    /// Relative tolerance of metre and angle deltas (evo's `--delta_tol`, 0.1).
    pub rel_delta_tol: f64,
    /// Choose the pairs on the reference instead of the estimate.
    pub pairs_from_reference: bool,
    /// Alignment before measuring.
    pub align: AlignOptions,
    /// Association by time.
    pub association: AssociationOptions,
}

impl Default for RpeOptions {
    fn default() -> Self {
        Self {
            relation: PoseRelation::TranslationPart,
            delta: RpeDelta::Frames(1),
            all_pairs: false,
            rel_delta_tol: 0.1,
            pairs_from_reference: false,
            align: AlignOptions::NONE,
            association: AssociationOptions::default(),
        }
    }
}

/// Cumulative path lengths, summed in order as numpy's `cumsum`.
fn accumulated_distances(poses: &[Se3]) -> Vec<f64> {
    let mut out = Vec::with_capacity(poses.len());
    let mut d = 0.0;
    out.push(0.0);
    for w in poses.windows(2) {
        d += (w[0].translation() - w[1].translation()).norm();
        out.push(d);
    }
    out
}

/// The first `j > i` minimising `|(dist[j] − dist[i]) − d|` (numpy's `argmin` over
/// `dist[i+1..]`) and that minimum. `dist` never decreases, so the minimiser is next to the
/// point where `dist[j] − dist[i]` crosses `d`: O(log n) instead of evo's O(n).
fn nearest_path_index(dist: &[f64], i: usize, d: f64) -> (usize, f64) {
    let tail = &dist[i + 1..];
    let err = |j: usize| ((tail[j] - dist[i]) - d).abs();
    let p = tail.partition_point(|&x| (x - dist[i]) - d < 0.0);
    let mut best = if p < tail.len() { p } else { tail.len() - 1 };
    if p > 0 && err(p - 1) <= err(best) {
        best = p - 1;
    }
    // Equal distances (a standing robot): argmin takes the first of them.
    let first = tail.partition_point(|&x| x < tail[best]);
    if err(first) == err(best) {
        best = first;
    }
    (i + 1 + best, err(best))
}

/// evo's `id_pairs_from_delta` (module docs).
pub fn rpe_pairs(
    poses: &[Se3],
    delta: RpeDelta,
    all_pairs: bool,
    rel_tol: f64,
) -> Result<Vec<(usize, usize)>, EvalError> {
    let invalid = |expected| EvalError::InvalidOption {
        what: "RPE delta",
        value: delta.to_string(),
        expected,
    };
    let n = poses.len();
    let mut pairs = Vec::new();
    match delta {
        RpeDelta::Frames(0) => return Err(invalid("at least 1 frame")),
        RpeDelta::Frames(d) => {
            if all_pairs {
                pairs.extend((0..n).filter(|i| i + d < n).map(|i| (i, i + d)));
            } else {
                let ids: Vec<usize> = (0..n).step_by(d).collect();
                pairs.extend(ids.windows(2).map(|w| (w[0], w[1])));
            }
        }
        RpeDelta::Meters(d) => {
            if !(d.is_finite() && d > 0.0) {
                return Err(invalid("a positive, finite number of metres"));
            }
            let tol = d * rel_tol;
            if all_pairs {
                let dist = accumulated_distances(poses);
                for i in 0..n.saturating_sub(1) {
                    let (best, best_err) = nearest_path_index(&dist, i, d);
                    if best_err <= tol {
                        pairs.push((i, best));
                    }
                }
            } else {
                let mut ids = vec![0];
                let mut path = 0.0;
                for i in 1..n {
                    path += (poses[i].translation() - poses[i - 1].translation()).norm();
                    if path >= d {
                        ids.push(i);
                        path = 0.0;
                    }
                }
                pairs.extend(ids.windows(2).map(|w| (w[0], w[1])));
            }
        }
        RpeDelta::Degrees(a) | RpeDelta::Radians(a) => {
            let (bound, to_rad) = match delta {
                RpeDelta::Degrees(_) => (180.0, std::f64::consts::PI / 180.0),
                _ => (std::f64::consts::PI, 1.0),
            };
            if !(a.is_finite() && (0.0..=bound).contains(&a)) {
                return Err(invalid("an angle within [0, 180] degrees ([0, π] rad)"));
            }
            let (d, tol) = (a * to_rad, a * rel_tol * to_rad);
            let angle =
                |i: usize, j: usize| poses[i].rotation().between(poses[j].rotation()).angle_rad();
            if all_pairs {
                for i in 0..n.saturating_sub(1) {
                    for j in i + 1..n {
                        let x = angle(i, j);
                        if d - tol <= x && x <= d + tol {
                            pairs.push((i, j));
                        }
                    }
                }
            } else {
                let mut acc = 0.0;
                let mut start = 0;
                for i in 0..n.saturating_sub(1) {
                    acc += angle(i, i + 1);
                    if acc >= d {
                        pairs.push((start, i + 1));
                        acc = 0.0;
                        start = i + 1;
                    }
                }
            }
        }
    }
    if pairs.is_empty() {
        return Err(EvalError::NoPairs { delta: delta.to_string(), n_poses: n });
    }
    Ok(pairs)
}

/// RPE errors for `pairs` of associated, aligned poses.
pub fn rpe_errors(
    reference: &[Se3],
    estimate: &[Se3],
    pairs: &[(usize, usize)],
    relation: PoseRelation,
) -> Vec<f64> {
    pairs
        .iter()
        .map(|&(i, j)| match relation {
            PoseRelation::PointDistance => {
                let dq = (reference[i].translation() - reference[j].translation()).norm();
                let dp = (estimate[i].translation() - estimate[j].translation()).norm();
                (dq - dp).abs()
            }
            _ => {
                let q_rel = reference[i].between(&reference[j]);
                let p_rel = estimate[i].between(&estimate[j]);
                error_of(&q_rel.between(&p_rel), relation)
            }
        })
        .collect()
}

/// The relative pose error of `estimate` against `reference` (module docs).
pub fn rpe(
    reference: &Trajectory<Se3>,
    estimate: &Trajectory<Se3>,
    options: &RpeOptions,
) -> Result<PoseErrorResult, EvalError> {
    let (AssociatedPoses { reference: reference_poses, estimate: aligned, stamps }, sim) =
        prepare(reference, estimate, &options.association, &options.align)?;
    if reference_poses.len() < 2 {
        return Err(EvalError::TooFewPoses {
            what: "RPE",
            required: 2,
            found: reference_poses.len(),
        });
    }
    let basis = if options.pairs_from_reference { &reference_poses } else { &aligned };
    let pairs = rpe_pairs(basis, options.delta, options.all_pairs, options.rel_delta_tol)?;
    let errors = rpe_errors(&reference_poses, &aligned, &pairs, options.relation);
    Ok(PoseErrorResult {
        stats: Statistics::from_errors(&errors)?,
        stamps: pairs.iter().map(|&(_, j)| stamps[j]).collect(),
        errors,
        reference: reference_poses,
        estimate_aligned: aligned,
        alignment: sim,
        pairs,
        n_reference_poses: reference.len(),
        n_estimate_poses: estimate.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::nearest_path_index;

    #[test]
    fn nearest_path_index_equals_a_linear_argmin() {
        // Distances with stands (repeats) and steps of several sizes.
        let steps = [0.0, 1.0, 0.0, 0.0, 2.5, 0.5, 0.0, 3.0, 1.0, 1.0, 0.0, 4.0, 0.25];
        let mut dist: Vec<f64> = vec![0.0];
        for s in steps {
            dist.push(dist.last().unwrap() + s);
        }
        for d in [0.1f64, 0.5, 1.0, 1.25, 2.0, 3.0, 5.0, 7.5, 100.0] {
            for i in 0..dist.len() - 1 {
                let mut best = i + 1;
                let mut best_err = f64::INFINITY;
                for j in i + 1..dist.len() {
                    let e = ((dist[j] - dist[i]) - d).abs();
                    if e < best_err {
                        best_err = e;
                        best = j;
                    }
                }
                assert_eq!(nearest_path_index(&dist, i, d), (best, best_err), "i {i} d {d}");
            }
        }
    }
}
