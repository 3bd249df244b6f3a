//! The deskewer: every point of a sweep expressed in the sensor frame at one reference time
//! (the paper's Eq. 4–5, theory.md §B.1),
//!
//! `p_ref = ref_from_sensor(tₙ) · pₙ`, `ref_from_sensor(t) = fixed_from_sensor(t_ref)⁻¹ · fixed_from_sensor(t)`,
//!
//! for any [`MotionModel`] (IMU propagation from `imu-preint`, [`ConstantVelocity`](crate::ConstantVelocity),
//! or a user's own). Re-skewing is the inverse, `pₙ = ref_from_sensor(tₙ)⁻¹ · p_ref` (what a
//! simulator needs to distort a static world).
//!
//! # Passes
//!
//! A call validates the sweep (one pass: finite coordinates and times, the time extent), checks
//! that the model covers the sweep and the reference time, builds the [`PoseTable`] (a few
//! dozen model queries) and runs the per-point kernel. Errors are found before any point is
//! written, except a model failing *inside* its own interval on the exact per-point path
//! ([`Sampling::PerPoint`]), which leaves the in-place buffer partly updated.
//!
//! # Parallelism and determinism
//!
//! The `par_*` methods split the points into fixed chunks of 8192 and run them on the current
//! rayon pool (install a pool to choose the thread count; none is created here). Each point's
//! result depends only on its own inputs and the table, computed by the same instructions, so
//! the output is bit-for-bit the serial one whatever the thread count (tested).

use nalgebra::Point3;
use rayon::prelude::*;
use slam_core::{LieGroup, MotionModel, Se3, TimeDelta, TimedScan, Timestamp};

use crate::error::DeskewError;
use crate::point::{DeskewPoint, Dim};
use crate::scalar::Scalar;
use crate::table::PoseTable;
use crate::times::{self, CHUNK, Column, PointTimes, Visitor};

/// The time whose sensor frame the deskewed points are expressed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Reference {
    /// The sweep's start (LOAM, LIO-SAM).
    Start,
    /// Half-way through the sweep (rounded down to the nanosecond; KISS-ICP before 2025).
    Mid,
    /// The sweep's end (FAST-LIO2, KISS-ICP since 2025): the default.
    #[default]
    End,
    /// A given time (for example the pose-graph node's), inside or outside the sweep.
    At(Timestamp),
}

/// What "the sweep" is for [`Reference`] and the pose table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Span {
    /// The earliest and latest point time (KISS-ICP's min/max normalisation; with dropped
    /// packets this is shorter than the frame period).
    #[default]
    FromPoints,
    /// A given interval (for example the frame period from the driver's stamps); every point
    /// must lie inside it.
    Given {
        /// Start.
        start: Timestamp,
        /// End.
        end: Timestamp,
    },
}

/// How the pose at each point's time is obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sampling {
    /// From a [`PoseTable`] with grid spacing `segment`: a few multiply-adds per point, error
    /// bounded by [`crate::bound`] (B1).
    Table {
        /// The grid spacing.
        segment: TimeDelta,
    },
    /// The model queried at every point's own time, in `f64`: exact, and as slow as the model
    /// (100–200 ns per point for the constant-velocity model).
    PerPoint,
}

impl Default for Sampling {
    /// A table with 1 ms segments: 101 nodes for a 10 Hz sweep, a 12.5 µm bound at 100 m and
    /// 1 rad/s.
    fn default() -> Self {
        Self::Table { segment: TimeDelta::from_nanos(1_000_000) }
    }
}

/// The deskewer's configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct DeskewConfig {
    /// The reference time.
    pub reference: Reference,
    /// The sweep's span.
    pub span: Span,
    /// Pose table or exact.
    pub sampling: Sampling,
}

/// What a deskew call did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DeskewReport {
    /// Points moved.
    pub n_points: usize,
    /// The time whose sensor frame they are now in.
    pub reference_time: Timestamp,
    /// The sweep's start.
    pub start: Timestamp,
    /// The sweep's end.
    pub end: Timestamp,
    /// Segments of the pose table (0 for [`Sampling::PerPoint`]).
    pub n_segments: usize,
}

/// A deskewed [`TimedScan`].
#[derive(Clone, Debug, PartialEq)]
pub struct DeskewedScan {
    /// The points in the sensor frame at the reference time, in the scan's order.
    pub points: Vec<Point3<f64>>,
    /// What the call did.
    pub report: DeskewReport,
}

/// Deskews sweeps with the motion model `M` ([module docs](self)).
#[derive(Clone, Debug)]
pub struct Deskewer<M> {
    model: M,
    config: DeskewConfig,
}

/// Deskew or re-skew.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Direction {
    Deskew,
    Reskew,
}

/// The validated sweep: its span and reference time.
struct Plan {
    start: Timestamp,
    end: Timestamp,
    reference_time: Timestamp,
}

impl<M: MotionModel> Deskewer<M> {
    /// A deskewer for `model` with `config`.
    pub fn new(model: M, config: DeskewConfig) -> Self {
        Self { model, config }
    }
    /// The motion model.
    pub fn model(&self) -> &M {
        &self.model
    }
    /// The configuration.
    pub fn config(&self) -> &DeskewConfig {
        &self.config
    }

    /// Deskews `points` (measured at `times`) in place, serially.
    pub fn deskew_in_place<P: DeskewPoint>(
        &self,
        points: &mut [P],
        times: PointTimes<'_>,
    ) -> Result<DeskewReport, DeskewError<M::Error>> {
        self.run::<P, Serial>(Direction::Deskew, Buffers::InPlace(points), times)
    }

    /// Deskews `points` into `out` (same length), serially; `points` is not changed.
    pub fn deskew_into<P: DeskewPoint>(
        &self,
        points: &[P],
        times: PointTimes<'_>,
        out: &mut [P],
    ) -> Result<DeskewReport, DeskewError<M::Error>> {
        self.run::<P, Serial>(Direction::Deskew, Buffers::Into(points, out), times)
    }

    /// Re-skews `points` (expressed at the reference time) in place: each back into the
    /// sensor frame at its own time. The inverse of [`Deskewer::deskew_in_place`] (exactly
    /// with [`Sampling::PerPoint`]; within [`crate::bound`] (B1) + (B2) with a table).
    pub fn reskew_in_place<P: DeskewPoint>(
        &self,
        points: &mut [P],
        times: PointTimes<'_>,
    ) -> Result<DeskewReport, DeskewError<M::Error>> {
        self.run::<P, Serial>(Direction::Reskew, Buffers::InPlace(points), times)
    }

    /// Re-skews `points` into `out` (same length), serially.
    pub fn reskew_into<P: DeskewPoint>(
        &self,
        points: &[P],
        times: PointTimes<'_>,
        out: &mut [P],
    ) -> Result<DeskewReport, DeskewError<M::Error>> {
        self.run::<P, Serial>(Direction::Reskew, Buffers::Into(points, out), times)
    }

    /// Deskews a [`TimedScan`] into new points (serially).
    pub fn deskew_scan(&self, scan: &TimedScan) -> Result<DeskewedScan, DeskewError<M::Error>> {
        let times: Vec<Timestamp> = scan.points.iter().map(|p| p.t).collect();
        let mut points: Vec<Point3<f64>> = scan.points.iter().map(|p| p.p_in_sensor).collect();
        let report = self.deskew_in_place(&mut points, PointTimes::Absolute(&times))?;
        Ok(DeskewedScan { points, report })
    }

    /// The pose table this deskewer would use for a sweep with `times` (serial validation).
    pub fn table<S: Scalar>(
        &self,
        times: PointTimes<'_>,
        segment: TimeDelta,
    ) -> Result<PoseTable<S>, DeskewError<M::Error>> {
        let n_points = times.len().ok_or(DeskewError::MissingTimestamps { n_points: 0 })?;
        let plan = self.plan(&times, n_points, false)?;
        PoseTable::build(&self.model, plan.start, plan.end, plan.reference_time, segment)
    }

    /// Checks the times and the model's coverage; the span and the reference time.
    fn plan(
        &self,
        times: &PointTimes<'_>,
        n_points: usize,
        parallel: bool,
    ) -> Result<Plan, DeskewError<M::Error>> {
        if n_points == 0 {
            return Err(DeskewError::EmptySweep);
        }
        let n_times = times.len().ok_or(DeskewError::MissingTimestamps { n_points })?;
        if n_times != n_points {
            return Err(DeskewError::LengthMismatch { n_points, n_times });
        }
        let extent = times::extent(times, parallel)?;
        let (start, end, from_points) = match self.config.span {
            Span::FromPoints => (extent.min, extent.max, true),
            Span::Given { start, end } => {
                if end < start {
                    return Err(DeskewError::BadSpan { start, end });
                }
                for t in [extent.min, extent.max] {
                    if t < start || t > end {
                        let point_idx = times::index_of(times, t).unwrap_or(0);
                        return Err(DeskewError::OutsideSpan { point_idx, t, start, end });
                    }
                }
                (start, end, false)
            }
        };
        let reference_time = match self.config.reference {
            Reference::Start => start,
            Reference::End => end,
            Reference::Mid => {
                let half = (i128::from(end.as_nanos()) - i128::from(start.as_nanos())) / 2;
                Timestamp::from_nanos((i128::from(start.as_nanos()) + half) as i64)
            }
            Reference::At(t) => t,
        };
        let (lo, hi) = self.model.interval();
        let outside = |what, t, point_idx| DeskewError::OutsideModelInterval {
            what,
            point_idx,
            t,
            start: lo,
            end: hi,
        };
        if reference_time < lo || reference_time > hi {
            return Err(outside("the reference time", reference_time, None));
        }
        let idx = |t| if from_points { times::index_of(times, t) } else { None };
        if start < lo {
            return Err(outside("the sweep start", start, idx(start)));
        }
        if end > hi {
            return Err(outside("the sweep end", end, idx(end)));
        }
        Ok(Plan { start, end, reference_time })
    }

    fn run<'b, P: DeskewPoint, X: Mode>(
        &self,
        direction: Direction,
        buffers: Buffers<'b, P>,
        times: PointTimes<'_>,
    ) -> Result<DeskewReport, DeskewError<M::Error>>
    where
        for<'a> ExactVisitor<'a, 'b, M, P, X>:
            Visitor<P::Scalar, Output = Result<(), DeskewError<M::Error>>>,
    {
        let parallel = X::PARALLEL;
        let (src, n_out) = match &buffers {
            Buffers::InPlace(p) => (&**p, p.len()),
            Buffers::Into(src, out) => (*src, out.len()),
        };
        let shared_src: Option<&'b [P]> = match &buffers {
            Buffers::InPlace(_) => None,
            Buffers::Into(src, _) => Some(*src),
        };
        let n_points = src.len();
        if n_points == 0 {
            return Err(DeskewError::EmptySweep);
        }
        if let PointTimes::Missing = times {
            return Err(DeskewError::MissingTimestamps { n_points });
        }
        if n_out != n_points {
            return Err(DeskewError::OutputLength { n_points, n_out });
        }
        // In place, every coordinate is checked before any is written. Into a new buffer, the
        // table kernel detects non-finite coordinates itself (its padding lane), for free.
        let checked_by_kernel =
            matches!((&buffers, self.config.sampling), (Buffers::Into(..), Sampling::Table { .. }));
        let non_finite = |(point_idx, value)| DeskewError::NonFiniteCoordinate { point_idx, value };
        if !checked_by_kernel {
            times::check_points(src, parallel).map_err(non_finite)?;
        }
        let plan = self.plan(&times, n_points, parallel)?;
        let mut report = DeskewReport {
            n_points,
            reference_time: plan.reference_time,
            start: plan.start,
            end: plan.end,
            n_segments: 0,
        };
        match self.config.sampling {
            Sampling::Table { segment } => {
                let mut table = PoseTable::<P::Scalar>::build(
                    &self.model,
                    plan.start,
                    plan.end,
                    plan.reference_time,
                    segment,
                )?;
                if direction == Direction::Reskew {
                    table = table.inverse();
                }
                report.n_segments = table.n_segments();
                let visitor = TableVisitor { table: &table, buffers, parallel };
                let finite = times::visit(&times, table.origin(), table.inv_h_ns(), visitor);
                if let (Some(false), Some(src)) = (finite, shared_src) {
                    times::check_points(src, false).map_err(non_finite)?;
                }
            }
            Sampling::PerPoint => {
                let ref_from_fixed = self
                    .model
                    .fixed_from_sensor(plan.reference_time)
                    .map_err(|source| DeskewError::Model { t: plan.reference_time, source })?
                    .inverse();
                let visitor = ExactVisitor {
                    model: &self.model,
                    ref_from_fixed,
                    direction,
                    buffers,
                    mode: std::marker::PhantomData::<X>,
                };
                if let Some(result) = times::visit(&times, Timestamp::from_nanos(0), 0.0, visitor) {
                    result?;
                }
            }
        }
        Ok(report)
    }
}

impl<M: MotionModel + Sync> Deskewer<M> {
    /// [`Deskewer::deskew_in_place`] over fixed chunks on the current rayon pool; the result
    /// is bit-for-bit the serial one.
    pub fn par_deskew_in_place<P: DeskewPoint>(
        &self,
        points: &mut [P],
        times: PointTimes<'_>,
    ) -> Result<DeskewReport, DeskewError<M::Error>> {
        self.run::<P, Parallel>(Direction::Deskew, Buffers::InPlace(points), times)
    }

    /// [`Deskewer::deskew_into`] over fixed chunks on the current rayon pool.
    pub fn par_deskew_into<P: DeskewPoint>(
        &self,
        points: &[P],
        times: PointTimes<'_>,
        out: &mut [P],
    ) -> Result<DeskewReport, DeskewError<M::Error>> {
        self.run::<P, Parallel>(Direction::Deskew, Buffers::Into(points, out), times)
    }
}

/// Where the points come from and go to.
enum Buffers<'a, P> {
    InPlace(&'a mut [P]),
    Into(&'a [P], &'a mut [P]),
}

/// Runs the table kernel over one time column.
struct TableVisitor<'a, 'b, P: DeskewPoint> {
    table: &'a PoseTable<P::Scalar>,
    buffers: Buffers<'b, P>,
    parallel: bool,
}

impl<P: DeskewPoint> Visitor<P::Scalar> for TableVisitor<'_, '_, P> {
    /// Whether every coordinate was finite (the kernel's padding lane stayed 0).
    type Output = bool;
    fn visit<C: Column<P::Scalar>>(self, items: &[C::Item], column: C) -> bool {
        let table = self.table;
        let finite = match (self.buffers, self.parallel) {
            (Buffers::InPlace(points), false) => table.run_in_place(points, items, column),
            (Buffers::InPlace(points), true) => points
                .par_chunks_mut(CHUNK)
                .zip(items.par_chunks(CHUNK))
                .map(|(p, t)| table.run_in_place(p, t, column))
                .reduce(|| P::Scalar::ZERO, |a, b| a + b),
            (Buffers::Into(src, dst), false) => table.run_into(src, items, dst, column),
            (Buffers::Into(src, dst), true) => dst
                .par_chunks_mut(CHUNK)
                .zip(src.par_chunks(CHUNK))
                .zip(items.par_chunks(CHUNK))
                .map(|((q, p), t)| table.run_into(p, t, q, column))
                .reduce(|| P::Scalar::ZERO, |a, b| a + b),
        };
        finite.is_finite()
    }
}

/// Runs the exact per-point path over one time column.
struct ExactVisitor<'a, 'b, M: MotionModel, P, X> {
    model: &'a M,
    ref_from_fixed: Se3,
    direction: Direction,
    buffers: Buffers<'b, P>,
    mode: std::marker::PhantomData<X>,
}

/// Serial or parallel execution, as a type so that only the parallel exact path asks the
/// model to be `Sync`.
trait Mode {
    const PARALLEL: bool;
}
/// Serial execution.
struct Serial;
/// Chunks on the current rayon pool.
struct Parallel;
impl Mode for Serial {
    const PARALLEL: bool = false;
}
impl Mode for Parallel {
    const PARALLEL: bool = true;
}

/// `m · p` in `f64`, stored back in `P`'s scalar (planar points keep `x, y`).
fn apply_pose<P: DeskewPoint>(m: &Se3, p: &P) -> P {
    let [x, y, z] = p.xyz();
    let q = m.transform_point(&Point3::new(x.to_f64(), y.to_f64(), z.to_f64()));
    let mut out = *p;
    let z = match P::DIM {
        Dim::Three => q.z,
        Dim::Two => 0.0,
    };
    out.set_xyz([P::Scalar::from_f64(q.x), P::Scalar::from_f64(q.y), P::Scalar::from_f64(z)]);
    out
}

impl<M: MotionModel, P: DeskewPoint, X> ExactVisitor<'_, '_, M, P, X> {
    fn pose(&self, t: Timestamp) -> Result<Se3, DeskewError<M::Error>> {
        let m =
            self.model.fixed_from_sensor(t).map_err(|source| DeskewError::Model { t, source })?;
        let ref_from_sensor = self.ref_from_fixed.compose(&m);
        Ok(match self.direction {
            Direction::Deskew => ref_from_sensor,
            Direction::Reskew => ref_from_sensor.inverse(),
        })
    }

    fn chunk<C: Column<P::Scalar>>(
        &self,
        src: &[P],
        items: &[C::Item],
        dst: &mut [P],
        column: C,
    ) -> Result<(), DeskewError<M::Error>> {
        for ((q, p), &t) in dst.iter_mut().zip(src).zip(items) {
            *q = apply_pose(&self.pose(column.timestamp(t))?, p);
        }
        Ok(())
    }

    fn chunk_in_place<C: Column<P::Scalar>>(
        &self,
        points: &mut [P],
        items: &[C::Item],
        column: C,
    ) -> Result<(), DeskewError<M::Error>> {
        for (p, &t) in points.iter_mut().zip(items) {
            *p = apply_pose(&self.pose(column.timestamp(t))?, p);
        }
        Ok(())
    }
}

impl<M: MotionModel, P: DeskewPoint> Visitor<P::Scalar> for ExactVisitor<'_, '_, M, P, Serial> {
    type Output = Result<(), DeskewError<M::Error>>;
    fn visit<C: Column<P::Scalar>>(mut self, items: &[C::Item], column: C) -> Self::Output {
        match std::mem::replace(&mut self.buffers, Buffers::Into(&[], &mut [])) {
            Buffers::InPlace(points) => self.chunk_in_place(points, items, column),
            Buffers::Into(src, dst) => self.chunk(src, items, dst, column),
        }
    }
}

impl<M: MotionModel + Sync, P: DeskewPoint> Visitor<P::Scalar>
    for ExactVisitor<'_, '_, M, P, Parallel>
{
    type Output = Result<(), DeskewError<M::Error>>;
    fn visit<C: Column<P::Scalar>>(mut self, items: &[C::Item], column: C) -> Self::Output {
        let buffers = std::mem::replace(&mut self.buffers, Buffers::Into(&[], &mut []));
        let this = &self;
        // The first error in point order, whatever the thread count.
        let first = |results: Vec<Result<(), DeskewError<M::Error>>>| {
            results.into_iter().find(Result::is_err).unwrap_or(Ok(()))
        };
        match buffers {
            Buffers::InPlace(points) => first(
                points
                    .par_chunks_mut(CHUNK)
                    .zip(items.par_chunks(CHUNK))
                    .map(|(p, t)| this.chunk_in_place(p, t, column))
                    .collect(),
            ),
            Buffers::Into(src, dst) => first(
                dst.par_chunks_mut(CHUNK)
                    .zip(src.par_chunks(CHUNK))
                    .zip(items.par_chunks(CHUNK))
                    .map(|((q, p), t)| this.chunk(p, t, q, column))
                    .collect(),
            ),
        }
    }
}
