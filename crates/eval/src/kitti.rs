//! The KITTI odometry metric (Geiger et al. 2012; devkit `evaluate_odometry.cpp`, theory.md §F.5).
//!
//! Path length is accumulated on the **ground truth**: `d_0 = 0`,
//! `d_i = d_{i−1} + ‖t_i − t_{i−1}‖`. From every 10th frame `f` and for every segment length
//! `L ∈ {100, 200, …, 800}` m, the segment ends at the first frame `l` with `d_l > d_f + L`
//! (segments that run off the end are skipped). With `Δ_gt = G_f⁻¹ G_l`, `Δ_est = P_f⁻¹ P_l`
//! and `E = Δ_est⁻¹ Δ_gt`: `t_err = ‖t(E)‖ / L`, `r_err = acos(clip((tr R(E) − 1)/2)) / L`
//! (the devkit's formula, clipped to `[−1, 1]`). The score is the mean over **all segments**
//! pooled (not the mean of per-length means), shown as a percentage and in degrees per metre.
//!
//! The poses are compared frame by frame: both lists must have the same length (as the devkit
//! requires). KITTI ground truth is in the left camera frame; convert LiDAR poses first.

use slam_core::{LieGroup, Se3};

use crate::error::EvalError;

/// The devkit's segment lengths, m.
pub const KITTI_LENGTHS_M: [f64; 8] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0];
/// The devkit's start-frame step.
pub const KITTI_STEP_FRAMES: usize = 10;

/// One evaluated segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KittiSegment {
    /// First frame.
    pub first_frame: usize,
    /// Last frame.
    pub last_frame: usize,
    /// Nominal length `L`, m.
    pub length_m: f64,
    /// Translation error per metre (`t_err`, a ratio).
    pub t_err: f64,
    /// Rotation error per metre, rad/m.
    pub r_err_rad_per_m: f64,
}

/// The result of [`kitti_odometry`].
#[derive(Clone, Debug, PartialEq)]
pub struct KittiResult {
    /// Mean translation error over all segments, %.
    pub t_err_percent: f64,
    /// Mean rotation error over all segments, deg/m (multiply by 100 for deg/100 m).
    pub r_err_deg_per_m: f64,
    /// Per segment length: `(L, mean t_err %, mean r_err deg/m, segments)`.
    pub per_length: Vec<(f64, f64, f64, usize)>,
    /// Every segment.
    pub segments: Vec<KittiSegment>,
}

/// The devkit's rotation error of a rotation matrix.
fn rotation_error(e: &Se3) -> f64 {
    let r = e.rotation().matrix();
    let d = 0.5 * (r[(0, 0)] + r[(1, 1)] + r[(2, 2)] - 1.0);
    d.clamp(-1.0, 1.0).acos()
}

/// The KITTI odometry errors of `estimate` against `ground_truth` (module docs).
pub fn kitti_odometry(ground_truth: &[Se3], estimate: &[Se3]) -> Result<KittiResult, EvalError> {
    if ground_truth.len() != estimate.len() {
        return Err(EvalError::LengthMismatch {
            what: "KITTI poses (ground truth against estimate)",
            left: ground_truth.len(),
            right: estimate.len(),
        });
    }
    let mut dist = Vec::with_capacity(ground_truth.len());
    let mut d = 0.0;
    for (i, p) in ground_truth.iter().enumerate() {
        if i > 0 {
            d += (p.translation() - ground_truth[i - 1].translation()).norm();
        }
        dist.push(d);
    }
    if !d.is_finite() {
        return Err(EvalError::NonFinite { what: "ground-truth path length", index: 0 });
    }
    let mut segments = Vec::new();
    for first in (0..ground_truth.len()).step_by(KITTI_STEP_FRAMES) {
        for &len in &KITTI_LENGTHS_M {
            let Some(last) = (first..dist.len()).find(|&i| dist[i] > dist[first] + len) else {
                continue;
            };
            let delta_gt = ground_truth[first].between(&ground_truth[last]);
            let delta_est = estimate[first].between(&estimate[last]);
            let e = delta_est.between(&delta_gt);
            segments.push(KittiSegment {
                first_frame: first,
                last_frame: last,
                length_m: len,
                t_err: e.translation().norm() / len,
                r_err_rad_per_m: rotation_error(&e) / len,
            });
        }
    }
    if segments.is_empty() {
        return Err(EvalError::TooShortForKitti {
            path_length_m: d,
            shortest_m: KITTI_LENGTHS_M[0],
        });
    }
    let mean = |f: &dyn Fn(&KittiSegment) -> f64, s: &[&KittiSegment]| {
        s.iter().map(|x| f(x)).sum::<f64>() / s.len() as f64
    };
    let all: Vec<&KittiSegment> = segments.iter().collect();
    let per_length = KITTI_LENGTHS_M
        .iter()
        .filter_map(|&len| {
            let s: Vec<&KittiSegment> = segments.iter().filter(|x| x.length_m == len).collect();
            (!s.is_empty()).then(|| {
                (
                    len,
                    100.0 * mean(&|x| x.t_err, &s),
                    mean(&|x| x.r_err_rad_per_m, &s).to_degrees(),
                    s.len(),
                )
            })
        })
        .collect();
    Ok(KittiResult {
        t_err_percent: 100.0 * mean(&|x| x.t_err, &all),
        r_err_deg_per_m: mean(&|x| x.r_err_rad_per_m, &all).to_degrees(),
        per_length,
        segments,
    })
}
