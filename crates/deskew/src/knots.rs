//! Motion given as sensor poses at knot times, and the pipeline's deskew stage.
//!
//! [`PoseKnots`] is the [`MotionModel`] of slam-core's [`SweepDeskewer`] contract: sensor
//! poses `Tₖ` in one fixed frame at strictly increasing times `tₖ`, the pose between two knots
//! their geodesic interpolation `Tₖ · Exp(s · Log(Tₖ⁻¹ Tₖ₊₁))`, `s = (t − tₖ)/(tₖ₊₁ − tₖ)`
//! ([`Interpolation::Geodesic`](crate::Interpolation)). Two knots are a constant body twist
//! (KISS-ICP's prior); wheel-odometry readings or IMU-propagated poses at every sample make the
//! motion follow the data. [`KnotDeskewer`] runs this crate's [`Deskewer`] with it.

use nalgebra::Point3;
use slam_core::{LieGroup, MotionModel, Se3, StampedPose, SweepDeskewer, TimedScan, Timestamp};

use crate::deskewer::{DeskewConfig, Deskewer, Reference, Sampling, Span};
use crate::error::DeskewError;
use crate::times::PointTimes;

/// Why knots do not make a motion.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KnotError {
    /// Fewer than two knots.
    #[error("a motion needs at least two knots, got {n}")]
    TooFew {
        /// Knots given.
        n: usize,
    },
    /// Knot times not strictly increasing.
    #[error("knot {index} at {t} does not come after the knot before it at {prev}")]
    NotIncreasing {
        /// Index of the offending knot.
        index: usize,
        /// Its time.
        t: Timestamp,
        /// The time of the knot before it.
        prev: Timestamp,
    },
    /// A knot pose with a NaN or infinite entry.
    #[error("knot {index} at {t} has a non-finite pose")]
    NonFinite {
        /// Index of the offending knot.
        index: usize,
        /// Its time.
        t: Timestamp,
    },
    /// A time outside the knots' span.
    #[error("{t} is outside the knots' span [{start}, {end}]")]
    Outside {
        /// The time asked for.
        t: Timestamp,
        /// First knot time.
        start: Timestamp,
        /// Last knot time.
        end: Timestamp,
    },
}

/// A motion through sensor poses at knot times ([module docs](self)).
#[derive(Clone, Copy, Debug)]
pub struct PoseKnots<'a> {
    knots: &'a [StampedPose<Se3>],
}

impl<'a> PoseKnots<'a> {
    /// The motion through `knots`, after checking that there are at least two, that their
    /// times strictly increase and that their poses are finite.
    pub fn new(knots: &'a [StampedPose<Se3>]) -> Result<Self, KnotError> {
        if knots.len() < 2 {
            return Err(KnotError::TooFew { n: knots.len() });
        }
        for (index, k) in knots.iter().enumerate() {
            let finite = k.pose.rotation().matrix().iter().all(|v| v.is_finite())
                && k.pose.translation().iter().all(|v| v.is_finite());
            if !finite {
                return Err(KnotError::NonFinite { index, t: k.t });
            }
            if index > 0 && k.t <= knots[index - 1].t {
                return Err(KnotError::NotIncreasing { index, t: k.t, prev: knots[index - 1].t });
            }
        }
        Ok(Self { knots })
    }
}

impl MotionModel for PoseKnots<'_> {
    type Error = KnotError;
    fn interval(&self) -> (Timestamp, Timestamp) {
        (self.knots[0].t, self.knots[self.knots.len() - 1].t)
    }
    fn fixed_from_sensor(&self, t: Timestamp) -> Result<Se3, KnotError> {
        let (start, end) = self.interval();
        if t < start || t > end {
            return Err(KnotError::Outside { t, start, end });
        }
        let i = self.knots.partition_point(|k| k.t < t);
        let b = &self.knots[i];
        if b.t == t {
            return Ok(b.pose);
        }
        let a = &self.knots[i - 1];
        let s = t.seconds_since(a.t) / b.t.seconds_since(a.t);
        Ok(a.pose.interpolate(&b.pose, s))
    }
}

/// slam-core's [`SweepDeskewer`] with this crate's [`Deskewer`] over [`PoseKnots`]: the span
/// from the points, the reference the caller's, the poses from a pose table
/// ([`Sampling::Table`], 1 ms segments by default) or exact per point.
#[derive(Clone, Debug, Default)]
pub struct KnotDeskewer {
    sampling: Sampling,
    times: Vec<Timestamp>,
}

impl KnotDeskewer {
    /// A deskewer sampling the motion as `sampling` says.
    pub fn new(sampling: Sampling) -> Self {
        Self { sampling, times: Vec::new() }
    }
    /// How the motion is sampled.
    pub fn sampling(&self) -> Sampling {
        self.sampling
    }
}

impl SweepDeskewer for KnotDeskewer {
    type Error = DeskewError<KnotError>;
    fn deskew(
        &mut self,
        scan: &TimedScan,
        reference: Timestamp,
        motion: &[StampedPose<Se3>],
        out: &mut Vec<Point3<f64>>,
    ) -> Result<(), Self::Error> {
        out.clear();
        out.extend(scan.points.iter().map(|p| p.p_in_sensor));
        let Some(first) = scan.points.first() else {
            return Err(DeskewError::EmptySweep);
        };
        if scan.points.iter().all(|p| p.t == first.t) {
            return Ok(());
        }
        let model =
            PoseKnots::new(motion).map_err(|source| DeskewError::Model { t: reference, source })?;
        self.times.clear();
        self.times.extend(scan.points.iter().map(|p| p.t));
        let config = DeskewConfig {
            reference: Reference::At(reference),
            span: Span::FromPoints,
            sampling: self.sampling,
        };
        Deskewer::new(model, config).deskew_in_place(out, PointTimes::Absolute(&self.times))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ConstantVelocity;
    use crate::Interpolation;
    use nalgebra::Vector6;
    use slam_core::{TimeDelta, TimedPoint};

    /// One millisecond (the default table segment).
    const MS: TimeDelta = TimeDelta::from_nanos(1_000_000);

    fn t(ms: i64) -> Timestamp {
        Timestamp::from_nanos(ms * 1_000_000)
    }

    fn sweep() -> TimedScan {
        let points = (0..100)
            .map(|k| {
                let a = k as f64 * 0.06;
                TimedPoint {
                    t: t(1000 + k / 2),
                    p_in_sensor: Point3::new(4.0 * a.cos(), 4.0 * a.sin(), 0.1 * a),
                }
            })
            .collect();
        TimedScan::new(t(1000), points).expect("finite")
    }

    #[test]
    fn two_knots_are_a_constant_velocity() {
        let twist = Vector6::new(0.1, -0.2, 2.5, 1.5, 0.3, -0.1);
        let cv = ConstantVelocity::from_body_twist(&twist, t(1000), Interpolation::Geodesic)
            .expect("finite");
        let knots = [
            StampedPose { t: t(990), pose: cv.anchor_from_sensor(-0.01) },
            StampedPose { t: t(1060), pose: cv.anchor_from_sensor(0.06) },
        ];
        let scan = sweep();
        let reference = t(1000);
        let mut out = Vec::new();
        KnotDeskewer::new(Sampling::PerPoint)
            .deskew(&scan, reference, &knots, &mut out)
            .expect("covered");
        let expected = Deskewer::new(
            cv,
            DeskewConfig {
                reference: Reference::At(reference),
                span: Span::FromPoints,
                sampling: Sampling::PerPoint,
            },
        )
        .deskew_scan(&scan)
        .expect("covered");
        assert_eq!(out.len(), scan.len());
        for (a, b) in out.iter().zip(&expected.points) {
            assert!((a - b).norm() < 1e-12, "{a} vs {b}");
        }
        // the table agrees to its bound (12.5 µm at 100 m and 1 rad/s; far less here)
        let mut tabled = Vec::new();
        KnotDeskewer::new(Sampling::Table { segment: MS })
            .deskew(&scan, reference, &knots, &mut tabled)
            .expect("covered");
        for (a, b) in tabled.iter().zip(&out) {
            assert!((a - b).norm() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn knots_interpolate_piecewise_and_are_exact_at_knots() {
        let poses: Vec<StampedPose<Se3>> = (0..4)
            .map(|k| StampedPose {
                t: t(1000 + 20 * k),
                pose: Se3::exp(&Vector6::new(
                    0.0,
                    0.0,
                    0.3 * k as f64,
                    0.1 * (k * k) as f64,
                    0.0,
                    0.0,
                )),
            })
            .collect();
        let m = PoseKnots::new(&poses).expect("valid");
        for p in &poses {
            let got = m.fixed_from_sensor(p.t).expect("inside");
            assert!((got.log() - p.pose.log()).norm() < 1e-15);
        }
        let mid = m.fixed_from_sensor(t(1030)).expect("inside");
        let expected = poses[1].pose.interpolate(&poses[2].pose, 0.5);
        assert!((mid.log() - expected.log()).norm() < 1e-15);
        assert_eq!(m.interval(), (t(1000), t(1060)));
        assert!(matches!(m.fixed_from_sensor(t(1061)), Err(KnotError::Outside { .. })));
    }

    #[test]
    fn bad_knots_and_uncovered_sweeps_are_errors() {
        let id = Se3::identity();
        let one = [StampedPose { t: t(0), pose: id }];
        assert_eq!(PoseKnots::new(&one).err(), Some(KnotError::TooFew { n: 1 }));
        let back = [StampedPose { t: t(5), pose: id }, StampedPose { t: t(5), pose: id }];
        assert!(matches!(PoseKnots::new(&back), Err(KnotError::NotIncreasing { index: 1, .. })));
        let short = [StampedPose { t: t(1000), pose: id }, StampedPose { t: t(1020), pose: id }];
        let mut out = Vec::new();
        let err = KnotDeskewer::default()
            .deskew(&sweep(), t(1000), &short, &mut out)
            .expect_err("the sweep runs to 1049 ms");
        assert!(err.to_string().contains("sweep end"), "{err}");
    }

    #[test]
    fn a_sweep_without_per_point_times_is_returned_unchanged() {
        let points = (0..5)
            .map(|k| TimedPoint { t: t(7), p_in_sensor: Point3::new(k as f64, 1.0, 0.0) })
            .collect();
        let scan = TimedScan::new(t(7), points).expect("finite");
        let mut out = vec![Point3::origin(); 3];
        KnotDeskewer::default().deskew(&scan, t(7), &[], &mut out).expect("nothing to do");
        assert_eq!(out, scan.points.iter().map(|p| p.p_in_sensor).collect::<Vec<_>>());
    }
}
