//! Per-point times for sweeps whose driver gives none (theory.md §B.6), by one of two
//! documented rules. Both write offsets in seconds from a base time, for
//! [`PointTimes::OffsetsF64`](crate::PointTimes).
//!
//! * [`TimeSynthesis::BeamIndex`]: the points are in firing order, `beams_per_firing` at a
//!   time (1 for a planar scanner, the ring count `H` for a column-major organised cloud):
//!   point `n` is at `first + ⌊n / H⌋ · interval`. A ROS `LaserScan` is `H = 1`,
//!   `interval = time_increment`; an Ouster `H × W` frame is `interval = period / W`
//!   (KISS-ICP's MulRan rule). Wrap-around does not arise: the index, not the angle, sets the
//!   time.
//! * [`TimeSynthesis::Azimuth`]: the points are in firing order over one revolution; the time
//!   is the fraction of the revolution swept since the first point, unwrapped across the ±180°
//!   seam as LOAM's `scanRegistration` does. With `α = −atan2(y, x)` for a clockwise spin
//!   (seen from +z; `+atan2` counter-clockwise), `α_s` the first point's angle and `α_e` the
//!   last point's plus 2π, brought into `(α_s + π, α_s + 3π)`: each point's angle is unwrapped
//!   next to `α_s` until the sweep is half passed (more than π beyond `α_s`), next to `α_e`
//!   after, and `s = (α − α_s)/(α_e − α_s)`, clamped to `[0, 1]`, gives `start + s · period`.
//!   A sweep that starts anywhere — at the seam included — gets monotone times. A sweep of
//!   more than one turn (overlap at the seam) is stretched to its last point's angle, which
//!   compresses its times: cut the overlap or use real stamps.

use slam_core::{TimeDelta, Timestamp};

use crate::error::SynthesisError;
use crate::point::DeskewPoint;
use crate::scalar::Scalar;

/// The direction a spinning scanner turns, seen from `+z`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Spin {
    /// Clockwise (Velodyne, Ouster, Hesai): the azimuth `atan2(y, x)` decreases with time.
    #[default]
    Clockwise,
    /// Counter-clockwise: `atan2(y, x)` increases with time (ROS `LaserScan` with a positive
    /// `angle_increment`).
    CounterClockwise,
}

/// A rule that gives each point a time from its index or its azimuth ([module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeSynthesis {
    /// `first + ⌊n / beams_per_firing⌋ · interval`.
    BeamIndex {
        /// Time of the first firing.
        first: Timestamp,
        /// Time between firings.
        interval: TimeDelta,
        /// Points per firing (1 for a planar scanner).
        beams_per_firing: usize,
    },
    /// LOAM's unwrapped azimuth over one revolution of length `period` starting at `start`.
    Azimuth {
        /// Time of the first point.
        start: Timestamp,
        /// Duration of one revolution.
        period: TimeDelta,
        /// Turning direction.
        spin: Spin,
    },
}

impl TimeSynthesis {
    /// Writes one offset (s) per point into `offsets_s` (cleared first) and returns the base
    /// time they count from.
    pub fn synthesize<P: DeskewPoint>(
        &self,
        points: &[P],
        offsets_s: &mut Vec<f64>,
    ) -> Result<Timestamp, SynthesisError> {
        offsets_s.clear();
        match *self {
            Self::BeamIndex { first, interval, beams_per_firing } => {
                if interval.as_nanos() <= 0 {
                    return Err(SynthesisError::NonPositive {
                        what: "firing interval",
                        value: interval,
                    });
                }
                if beams_per_firing == 0 {
                    return Err(SynthesisError::ZeroBeams);
                }
                if points.is_empty() {
                    return Err(SynthesisError::TooFewPoints { n_points: 0, needed: 1 });
                }
                let last_firing = (points.len() - 1) / beams_per_firing;
                let span = i128::from(interval.as_nanos()) * last_firing as i128;
                if i128::from(first.as_nanos()) + span > i128::from(i64::MAX) {
                    return Err(SynthesisError::Overflow { point_idx: points.len() - 1 });
                }
                let dt_s = interval.as_secs_f64();
                offsets_s.extend((0..points.len()).map(|n| (n / beams_per_firing) as f64 * dt_s));
                Ok(first)
            }
            Self::Azimuth { start, period, spin } => {
                if period.as_nanos() <= 0 {
                    return Err(SynthesisError::NonPositive { what: "period", value: period });
                }
                if points.len() < 2 {
                    return Err(SynthesisError::TooFewPoints { n_points: points.len(), needed: 2 });
                }
                if start.checked_add(period).is_none() {
                    return Err(SynthesisError::Overflow { point_idx: points.len() - 1 });
                }
                let sign = match spin {
                    Spin::Clockwise => -1.0,
                    Spin::CounterClockwise => 1.0,
                };
                let mut angles = Vec::with_capacity(points.len());
                for (point_idx, p) in points.iter().enumerate() {
                    let [x, y, _] = p.xyz();
                    let (x, y) = (x.to_f64(), y.to_f64());
                    if let Some(value) = [x, y].into_iter().find(|v| !v.is_finite()) {
                        return Err(SynthesisError::NonFiniteCoordinate { point_idx, value });
                    }
                    angles.push(sign * y.atan2(x));
                }
                let period_s = period.as_secs_f64();
                offsets_s.extend(unwrap_fractions(&angles).map(|s| s * period_s));
                Ok(start)
            }
        }
    }
}

/// LOAM's unwrap: the fraction of the revolution of each angle (already signed so that it
/// increases with time).
fn unwrap_fractions(angles: &[f64]) -> impl Iterator<Item = f64> + '_ {
    use core::f64::consts::PI;
    let a_s = angles[0];
    let mut a_e = angles[angles.len() - 1] + 2.0 * PI;
    if a_e - a_s > 3.0 * PI {
        a_e -= 2.0 * PI;
    } else if a_e - a_s < PI {
        a_e += 2.0 * PI;
    }
    let mut half_passed = false;
    angles.iter().map(move |&a| {
        let mut a = a;
        if !half_passed {
            if a < a_s - PI / 2.0 {
                a += 2.0 * PI;
            } else if a > a_s + 3.0 * PI / 2.0 {
                a -= 2.0 * PI;
            }
            if a - a_s > PI {
                half_passed = true;
            }
        } else {
            a += 2.0 * PI;
            if a < a_e - 3.0 * PI / 2.0 {
                a += 2.0 * PI;
            } else if a > a_e + PI / 2.0 {
                a -= 2.0 * PI;
            }
        }
        ((a - a_s) / (a_e - a_s)).clamp(0.0, 1.0)
    })
}
