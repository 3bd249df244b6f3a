//! Association of two stamped trajectories by time, exactly as evo 1.38 does it
//! (`evo.core.sync.matching_time_indices` and `associate_trajectories`, `nearest_time`).
//!
//! The trajectory with **fewer** poses is walked (the estimate when both have as many), so none
//! of its poses is lost; each of its stamps `s` is matched to the nearest stamp of the other
//! trajectory (whose stamps are first shifted by the offset: `+offset` if the other one is the
//! estimate, `−offset` if it is the reference) if that lies within `max_diff`. Ties between the
//! stamp before and the stamp after go to the one **before**. A stamp of the longer trajectory
//! may be matched twice. Times are integer nanoseconds, so there is no rounding in the
//! comparison (evo compares `f64` seconds).

use slam_core::{Se3, TimeDelta, Timestamp, Trajectory};

use crate::error::EvalError;

/// How to associate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AssociationOptions {
    /// Largest accepted time difference (evo's `--t_max_diff`, default 0.01 s).
    pub max_diff: TimeDelta,
    /// Added to the estimate's stamps before matching (evo's `--t_offset`, default 0).
    pub offset: TimeDelta,
}

impl Default for AssociationOptions {
    fn default() -> Self {
        Self { max_diff: TimeDelta::from_nanos(10_000_000), offset: TimeDelta::ZERO }
    }
}

/// The associated pose pairs.
#[derive(Clone, Debug, PartialEq)]
pub struct Association {
    /// `(reference index, estimate index)`, in the time order of the shorter trajectory.
    pub pairs: Vec<(usize, usize)>,
    /// Poses of the reference.
    pub n_reference: usize,
    /// Poses of the estimate.
    pub n_estimate: usize,
}

/// Associated poses, ready for the metrics.
#[derive(Clone, Debug, PartialEq)]
pub struct AssociatedPoses {
    /// Reference poses, one per pair.
    pub reference: Vec<Se3>,
    /// Estimated poses, one per pair.
    pub estimate: Vec<Se3>,
    /// The estimate's stamps, one per pair.
    pub stamps: Vec<Timestamp>,
}

impl Association {
    /// The poses of the pairs.
    pub fn poses(
        &self,
        reference: &Trajectory<Se3>,
        estimate: &Trajectory<Se3>,
    ) -> AssociatedPoses {
        let r = reference.as_slice();
        let e = estimate.as_slice();
        AssociatedPoses {
            reference: self.pairs.iter().map(|&(i, _)| r[i].pose).collect(),
            estimate: self.pairs.iter().map(|&(_, j)| e[j].pose).collect(),
            stamps: self.pairs.iter().map(|&(_, j)| e[j].t).collect(),
        }
    }
}

/// evo's `matching_time_indices` on sorted stamps; `long` already shifted by `shift_ns`.
fn matching_indices(short: &[i128], long: &[i128], max_diff: i128) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let (Some(&first), Some(&last)) = (long.first(), long.last()) else {
        return out;
    };
    for (i, &s) in short.iter().enumerate() {
        if s < first - max_diff || s > last + max_diff {
            continue;
        }
        // numpy searchsorted(side="right"): the first index whose stamp is > s, clamped.
        let idx = long.partition_point(|&l| l <= s).min(long.len() - 1);
        let diff_ub = long[idx] - s;
        let diff_lb = if idx > 0 { Some(s - long[idx - 1]) } else { None };
        let best = if diff_ub <= max_diff && diff_lb.is_none_or(|lb| diff_ub < lb) {
            idx
        } else if let Some(lb) = diff_lb
            && lb <= max_diff
            && lb <= diff_ub
        {
            idx - 1
        } else {
            continue;
        };
        out.push((i, best));
    }
    out
}

/// Associates `reference` and `estimate` by time (module docs). Errors when no pair is found.
pub fn associate(
    reference: &Trajectory<Se3>,
    estimate: &Trajectory<Se3>,
    options: &AssociationOptions,
) -> Result<Association, EvalError> {
    if options.max_diff.as_nanos() < 0 {
        return Err(EvalError::InvalidOption {
            what: "max time difference",
            value: options.max_diff.to_string(),
            expected: "zero or positive",
        });
    }
    let stamps = |t: &Trajectory<Se3>, shift: i128| -> Vec<i128> {
        t.iter().map(|p| i128::from(p.t.as_nanos()) + shift).collect()
    };
    let offset = i128::from(options.offset.as_nanos());
    let max_diff = i128::from(options.max_diff.as_nanos());
    let estimate_longer = estimate.len() > reference.len();
    let pairs: Vec<(usize, usize)> = if estimate_longer {
        matching_indices(&stamps(reference, 0), &stamps(estimate, offset), max_diff)
    } else {
        matching_indices(&stamps(estimate, 0), &stamps(reference, -offset), max_diff)
            .into_iter()
            .map(|(e, r)| (r, e))
            .collect()
    };
    if pairs.is_empty() {
        return Err(EvalError::NoCommonStamps {
            n_short: reference.len().min(estimate.len()),
            n_long: reference.len().max(estimate.len()),
            max_diff: options.max_diff,
            offset: options.offset,
        });
    }
    Ok(Association { pairs, n_reference: reference.len(), n_estimate: estimate.len() })
}
