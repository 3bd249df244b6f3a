//! The motion guess between scans from wheel odometry.
//!
//! The guess for scan `k` is `previous_sensor_from_sensor = S⁻¹ · O_{k−1}⁻¹ · O_k · S`, where
//! `O_k` is the odometry pose of the base at the scan's stamp and `S` the sensor's planar
//! mounting pose (`base_from_sensor`). `O_k` is the scan's embedded pose
//! ([`ScanEvent::odom_from_base`](slam_core::ScanEvent::odom_from_base)) when it has one, else
//! the `Odometry` events interpolated (geodesically on SE(2)) to the stamp between the
//! readings that bracket it, if those are at most `max_odometry_gap_s` apart. Without either,
//! there is no guess and the front end predicts by itself.

use slam_core::{LieGroup, Se2, Timestamp};

/// A short history of wheel-odometry readings, for interpolation to scan stamps.
#[derive(Clone, Debug, Default)]
pub struct OdometryTrack {
    readings: std::collections::VecDeque<(Timestamp, Se2)>,
    max_gap_s: f64,
}

impl OdometryTrack {
    /// An empty track that interpolates between readings at most `max_gap_s` apart.
    pub fn new(max_gap_s: f64) -> Self {
        Self { readings: Default::default(), max_gap_s }
    }
    /// Appends a reading (in time order; a reading of the same time replaces the last one).
    pub fn push(&mut self, t: Timestamp, odom_from_base: Se2) {
        if let Some(last) = self.readings.back_mut()
            && last.0 == t
        {
            last.1 = odom_from_base;
            return;
        }
        self.readings.push_back((t, odom_from_base));
    }
    /// Whether any reading was ever pushed and kept.
    pub fn is_empty(&self) -> bool {
        self.readings.is_empty()
    }
    /// The latest reading's time.
    pub fn latest(&self) -> Option<Timestamp> {
        self.readings.back().map(|r| r.0)
    }
    /// Forgets readings that can no longer bracket a stamp at or after `t` (keeps the last one
    /// at or before `t`).
    pub fn forget_before(&mut self, t: Timestamp) {
        while self.readings.len() >= 2 && self.readings[1].0 <= t {
            self.readings.pop_front();
        }
    }
    /// The readings strictly between `a` and `b`, in time order.
    pub fn readings_between(
        &self,
        a: Timestamp,
        b: Timestamp,
    ) -> impl Iterator<Item = (Timestamp, Se2)> + '_ {
        let from = self.readings.partition_point(|r| r.0 <= a);
        self.readings.range(from..).take_while(move |r| r.0 < b).copied()
    }
    /// The odometry pose at `t`, interpolated between the readings that bracket it; `None` if
    /// `t` is outside the readings or the bracketing readings are too far apart.
    pub fn pose_at(&self, t: Timestamp) -> Option<Se2> {
        let after = self.readings.partition_point(|r| r.0 < t);
        let (t1, p1) = *self.readings.get(after)?;
        if t1 == t {
            return Some(p1);
        }
        let (t0, p0) = *self.readings.get(after.checked_sub(1)?)?;
        let gap = t1.seconds_since(t0);
        if !(gap > 0.0 && gap <= self.max_gap_s) {
            return None;
        }
        Some(p0.interpolate(&p1, t.seconds_since(t0) / gap))
    }
}

/// `previous_sensor_from_sensor` from the odometry poses of the base at two scans and the
/// sensor's mounting pose.
pub fn sensor_motion(
    odom_from_base_prev: &Se2,
    odom_from_base: &Se2,
    base_from_sensor: &Se2,
) -> Se2 {
    base_from_sensor
        .inverse()
        .compose(&odom_from_base_prev.between(odom_from_base))
        .compose(base_from_sensor)
}
