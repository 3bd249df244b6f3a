//! Stamped trajectories: poses at strictly increasing times.

use crate::error::DataError;
use crate::lie::{LieGroup, Se3};
use crate::time::Timestamp;

/// A pose at a time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StampedPose<P> {
    /// Time of the pose.
    pub t: Timestamp,
    /// The pose, `world_from_body` by convention.
    pub pose: P,
}

/// A sequence of poses at strictly increasing times (3-D by default; `Trajectory<Se2>` for
/// planar ones).
///
/// **Invariant**: times strictly increase, so lookups by time are binary searches and
/// interpolation is well defined.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory<P = Se3> {
    poses: Vec<StampedPose<P>>,
}

impl<P> Default for Trajectory<P> {
    fn default() -> Self {
        Self { poses: Vec::new() }
    }
}

impl<P> Trajectory<P> {
    /// An empty trajectory.
    pub fn new() -> Self {
        Self::default()
    }
    /// From stamped poses; errors naming the first time that does not increase.
    pub fn from_poses(poses: Vec<StampedPose<P>>) -> Result<Self, DataError> {
        for i in 1..poses.len() {
            if poses[i].t <= poses[i - 1].t {
                return Err(DataError::NonMonotonicTime {
                    what: "trajectory",
                    index: i,
                    prev: poses[i - 1].t,
                    got: poses[i].t,
                });
            }
        }
        Ok(Self { poses })
    }
    /// Appends a pose later than the last one.
    pub fn push(&mut self, t: Timestamp, pose: P) -> Result<(), DataError> {
        if let Some(last) = self.poses.last()
            && t <= last.t
        {
            return Err(DataError::NonMonotonicTime {
                what: "trajectory",
                index: self.poses.len(),
                prev: last.t,
                got: t,
            });
        }
        self.poses.push(StampedPose { t, pose });
        Ok(())
    }
    /// Number of poses.
    pub fn len(&self) -> usize {
        self.poses.len()
    }
    /// Whether there are no poses.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }
    /// The stamped poses in time order.
    pub fn as_slice(&self) -> &[StampedPose<P>] {
        &self.poses
    }
    /// Iterates in time order.
    pub fn iter(&self) -> core::slice::Iter<'_, StampedPose<P>> {
        self.poses.iter()
    }
    /// First and last time, or an error when empty.
    pub fn time_span(&self) -> Result<(Timestamp, Timestamp), DataError> {
        match (self.poses.first(), self.poses.last()) {
            (Some(a), Some(b)) => Ok((a.t, b.t)),
            _ => Err(DataError::Empty { what: "trajectory" }),
        }
    }
    /// Index of the pose nearest in time to `t` if it lies within `tolerance_ns` (ties go to
    /// the earlier pose); `None` when there is none that close.
    pub fn nearest_index(&self, t: Timestamp, tolerance_ns: i64) -> Option<usize> {
        let i = self.poses.partition_point(|p| p.t < t);
        let dist =
            |k: usize| (i128::from(self.poses[k].t.as_nanos()) - i128::from(t.as_nanos())).abs();
        let best = match (i.checked_sub(1), (i < self.poses.len()).then_some(i)) {
            (Some(a), Some(b)) => {
                if dist(a) <= dist(b) {
                    a
                } else {
                    b
                }
            }
            (Some(a), None) => a,
            (None, Some(b)) => b,
            (None, None) => return None,
        };
        (dist(best) <= i128::from(tolerance_ns)).then_some(best)
    }

    /// The pose at `t` by geodesic interpolation between the two poses that bracket it (exact
    /// at the stamps). Errors when `t` is outside the trajectory's span.
    pub fn interpolate<const N: usize>(&self, t: Timestamp) -> Result<P, DataError>
    where
        P: LieGroup<N>,
    {
        let (start, end) = self.time_span()?;
        if t < start || t > end {
            return Err(DataError::OutOfSpan { what: "trajectory", t, start, end });
        }
        let i = self.poses.partition_point(|p| p.t < t);
        let b = &self.poses[i];
        if b.t == t || i == 0 {
            return Ok(b.pose.clone());
        }
        let a = &self.poses[i - 1];
        let s = t.seconds_since(a.t) / b.t.seconds_since(a.t);
        Ok(a.pose.interpolate(&b.pose, s))
    }
}

impl<'a, P> IntoIterator for &'a Trajectory<P> {
    type Item = &'a StampedPose<P>;
    type IntoIter = core::slice::Iter<'a, StampedPose<P>>;
    fn into_iter(self) -> Self::IntoIter {
        self.poses.iter()
    }
}
