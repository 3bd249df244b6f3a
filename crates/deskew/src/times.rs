//! Per-point times as drivers deliver them, and their conversion to the pose table's coordinate.
//!
//! A sweep's times come in one of four forms ([`PointTimes`]): absolute [`Timestamp`]s, or
//! offsets from a base time in `f32` seconds (Velodyne, Hesai), `f64` seconds, or `u32`
//! nanoseconds (Ouster). A source without per-point times is [`PointTimes::Missing`], which
//! deskewing refuses with [`DeskewError::MissingTimestamps`](crate::DeskewError); synthesise
//! times with [`TimeSynthesis`](crate::TimeSynthesis) instead.
//!
//! Offsets are converted to nanoseconds by rounding (`base + round(offset · 10⁹)` ns) wherever
//! a [`Timestamp`] is needed (the sweep's extent, the exact per-point path); the pose table
//! reads them directly in its own coordinate, without going through integers.

use rayon::prelude::*;
use slam_core::{TimeDelta, Timestamp};

use crate::error::DeskewError;
use crate::scalar::{Lanes, Scalar};

/// The points' times, one per point, in the order of the points.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PointTimes<'a> {
    /// The source has no per-point times (deskewing is refused).
    Missing,
    /// Absolute times.
    Absolute(&'a [Timestamp]),
    /// Offsets in seconds (`f32`) from `base`.
    OffsetsF32 {
        /// The time the offsets count from.
        base: Timestamp,
        /// One offset per point (s).
        offsets_s: &'a [f32],
    },
    /// Offsets in seconds (`f64`) from `base`.
    OffsetsF64 {
        /// The time the offsets count from.
        base: Timestamp,
        /// One offset per point (s).
        offsets_s: &'a [f64],
    },
    /// Offsets in nanoseconds (`u32`) from `base`.
    OffsetsNanos {
        /// The time the offsets count from.
        base: Timestamp,
        /// One offset per point (ns).
        offsets_ns: &'a [u32],
    },
}

impl PointTimes<'_> {
    /// Number of times (`None` for [`PointTimes::Missing`]).
    pub fn len(&self) -> Option<usize> {
        match self {
            Self::Missing => None,
            Self::Absolute(t) => Some(t.len()),
            Self::OffsetsF32 { offsets_s, .. } => Some(offsets_s.len()),
            Self::OffsetsF64 { offsets_s, .. } => Some(offsets_s.len()),
            Self::OffsetsNanos { offsets_ns, .. } => Some(offsets_ns.len()),
        }
    }

    /// Whether there are no times (or none at all).
    pub fn is_empty(&self) -> bool {
        self.len().is_none_or(|n| n == 0)
    }

    /// The time of point `point_idx` as a [`Timestamp`] (offsets rounded to the nanosecond);
    /// `None` past the end, for [`PointTimes::Missing`], and for a non-finite or out-of-range
    /// offset.
    pub fn time(&self, point_idx: usize) -> Option<Timestamp> {
        match self {
            Self::Missing => None,
            Self::Absolute(t) => t.get(point_idx).copied(),
            Self::OffsetsF32 { base, offsets_s } => {
                offset_time(*base, f64::from(*offsets_s.get(point_idx)?))
            }
            Self::OffsetsF64 { base, offsets_s } => offset_time(*base, *offsets_s.get(point_idx)?),
            Self::OffsetsNanos { base, offsets_ns } => {
                base.checked_add(TimeDelta::from_nanos(i64::from(*offsets_ns.get(point_idx)?)))
            }
        }
    }
}

/// `base + round(offset_s · 10⁹)` ns, if finite and representable.
fn offset_time(base: Timestamp, offset_s: f64) -> Option<Timestamp> {
    base.checked_add(TimeDelta::try_from_secs_f64(offset_s).ok()?)
}

/// The earliest and latest time of a sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Extent {
    pub(crate) min: Timestamp,
    pub(crate) max: Timestamp,
}

/// Points per chunk of the validation and deskew passes (serial and parallel alike).
pub(crate) const CHUNK: usize = 8192;

/// The extent of `times`, after checking that every time is finite and representable; errors
/// name the first offending point. `times` must not be [`PointTimes::Missing`] or empty.
pub(crate) fn extent<E>(times: &PointTimes<'_>, parallel: bool) -> Result<Extent, DeskewError<E>> {
    match *times {
        PointTimes::Missing => Err(DeskewError::MissingTimestamps { n_points: 0 }),
        PointTimes::Absolute(t) => {
            let (min, max) =
                reduce(t, parallel, |c| (c.iter().min().copied(), c.iter().max().copied()))
                    .ok_or(DeskewError::EmptySweep)?;
            Ok(Extent { min, max })
        }
        PointTimes::OffsetsF32 { base, offsets_s } => float_extent(base, offsets_s, parallel),
        PointTimes::OffsetsF64 { base, offsets_s } => float_extent(base, offsets_s, parallel),
        PointTimes::OffsetsNanos { base, offsets_ns } => {
            let (min, max) = reduce(offsets_ns, parallel, |c| {
                (c.iter().min().copied(), c.iter().max().copied())
            })
            .ok_or(DeskewError::EmptySweep)?;
            let at = |ns: u32, point_idx: usize| {
                base.checked_add(TimeDelta::from_nanos(i64::from(ns))).ok_or(
                    DeskewError::TimeOutOfRange { point_idx, base, offset_s: f64::from(ns) * 1e-9 },
                )
            };
            let idx = |v: u32| offsets_ns.iter().position(|x| *x == v).unwrap_or(0);
            Ok(Extent { min: at(min, idx(min))?, max: at(max, idx(max))? })
        }
    }
}

/// Min and max over chunks (serially or in parallel; min and max are exact, so the result does
/// not depend on the chunking).
fn reduce<T: Copy + Ord + Send + Sync>(
    items: &[T],
    parallel: bool,
    f: impl Fn(&[T]) -> (Option<T>, Option<T>) + Sync + Send,
) -> Option<(T, T)> {
    let combine = |a: (Option<T>, Option<T>), b: (Option<T>, Option<T>)| {
        (opt(a.0, b.0, Ord::min), opt(a.1, b.1, Ord::max))
    };
    let (min, max) = if parallel {
        items.par_chunks(CHUNK).map(&f).reduce(|| (None, None), combine)
    } else {
        items.chunks(CHUNK).map(&f).fold((None, None), combine)
    };
    Some((min?, max?))
}

fn opt<T: Copy>(a: Option<T>, b: Option<T>, f: impl Fn(T, T) -> T) -> Option<T> {
    match (a, b) {
        (Some(a), Some(b)) => Some(f(a, b)),
        (a, None) => a,
        (None, b) => b,
    }
}

/// Min, max and finiteness of float offsets in one branch-free pass per chunk, four lanes at
/// a time (`v·0` is 0 for finite `v` and NaN otherwise).
fn float_extent<T: Scalar, E>(
    base: Timestamp,
    offsets: &[T],
    parallel: bool,
) -> Result<Extent, DeskewError<E>> {
    if offsets.is_empty() {
        return Err(DeskewError::EmptySweep);
    }
    let first = T::Lanes::splat(offsets[0]);
    let zero = T::Lanes::splat(T::ZERO);
    let chunk = |c: &[T]| {
        let (mut lo, mut hi, mut bad) = (first, first, zero);
        let mut quads = c.chunks_exact(4);
        for q in &mut quads {
            let v = T::Lanes::from_array([q[0], q[1], q[2], q[3]]);
            lo = lo.min(v);
            hi = hi.max(v);
            bad = bad + v * zero;
        }
        let (mut lo, mut hi, bad) = (lo.to_array(), hi.to_array(), bad.to_array());
        let mut finite = bad.iter().all(|b| b.is_finite());
        for &v in quads.remainder() {
            finite &= v.is_finite();
            if v < lo[0] {
                lo[0] = v;
            }
            if v > hi[0] {
                hi[0] = v;
            }
        }
        let min = lo.iter().fold(lo[0], |m, &v| if v < m { v } else { m });
        let max = hi.iter().fold(hi[0], |m, &v| if v > m { v } else { m });
        (min.to_f64(), max.to_f64(), finite)
    };
    let combine =
        |a: (f64, f64, bool), b: (f64, f64, bool)| (a.0.min(b.0), a.1.max(b.1), a.2 & b.2);
    let identity = (f64::INFINITY, f64::NEG_INFINITY, true);
    let (lo, hi, finite) = if parallel {
        offsets.par_chunks(CHUNK).map(chunk).reduce(|| identity, combine)
    } else {
        offsets.chunks(CHUNK).map(chunk).fold(identity, combine)
    };
    if !finite {
        let point_idx = offsets.iter().position(|x| !x.is_finite()).unwrap_or(0);
        return Err(DeskewError::NonFiniteTime { point_idx, value_s: offsets[point_idx].to_f64() });
    }
    let at = |v: f64| {
        offset_time(base, v).ok_or_else(|| DeskewError::TimeOutOfRange {
            point_idx: offsets.iter().position(|x| x.to_f64() == v).unwrap_or(0),
            base,
            offset_s: v,
        })
    };
    Ok(Extent { min: at(lo)?, max: at(hi)? })
}

/// The index of the first point whose time is `t` (for naming the point in an error).
pub(crate) fn index_of(times: &PointTimes<'_>, t: Timestamp) -> Option<usize> {
    let n = times.len()?;
    (0..n).find(|&i| times.time(i) == Some(t))
}

/// Checks that every coordinate is finite; the first offending point and value otherwise.
pub(crate) fn check_points<P: crate::DeskewPoint>(
    points: &[P],
    parallel: bool,
) -> Result<(), (usize, f64)> {
    // x·0 is 0 for finite x and NaN otherwise; four lanes per point, one add each.
    let chunk_ok = |c: &[P]| {
        let zero = <P::Scalar as Scalar>::Lanes::splat(P::Scalar::ZERO);
        let mut acc = zero;
        for p in c {
            let [x, y, z] = p.xyz();
            acc = acc + <P::Scalar as Scalar>::Lanes::from_array([x, y, z, P::Scalar::ZERO]) * zero;
        }
        acc.to_array().iter().all(|v| v.is_finite())
    };
    let ok = if parallel {
        points.par_chunks(CHUNK).all(chunk_ok)
    } else {
        points.chunks(CHUNK).all(chunk_ok)
    };
    if ok {
        return Ok(());
    }
    for (i, p) in points.iter().enumerate() {
        if let Some(v) = p.xyz().into_iter().find(|v| !v.is_finite()) {
            return Err((i, v.to_f64()));
        }
    }
    Ok(())
}

/// One column of times, read in the pose table's coordinate `s = (t − origin) / h`.
pub(crate) trait Column<S: Scalar>: Copy + Send + Sync {
    /// The stored time type.
    type Item: Copy + Send + Sync;
    /// The table coordinate of `item`.
    fn coord(&self, item: Self::Item) -> S;
    /// The time of `item` (validated beforehand, so representable).
    fn timestamp(&self, item: Self::Item) -> Timestamp;
}

/// Absolute times: `s = (t − origin) · (1/h)` with the difference taken in integer ns.
#[derive(Clone, Copy)]
pub(crate) struct AbsoluteColumn {
    origin_ns: i64,
    inv_h_ns: f64,
}

impl<S: Scalar> Column<S> for AbsoluteColumn {
    type Item = Timestamp;
    #[inline(always)]
    fn coord(&self, t: Timestamp) -> S {
        S::from_f64(t.as_nanos().wrapping_sub(self.origin_ns) as f64 * self.inv_h_ns)
    }
    #[inline(always)]
    fn timestamp(&self, t: Timestamp) -> Timestamp {
        t
    }
}

/// `f32` offsets: `s = offset · a + b`, computed in the storage scalar.
#[derive(Clone, Copy)]
pub(crate) struct F32Column<S> {
    a: S,
    b: S,
    base: Timestamp,
}

impl<S: Scalar> Column<S> for F32Column<S> {
    type Item = f32;
    #[inline(always)]
    fn coord(&self, x: f32) -> S {
        S::from_f32(x) * self.a + self.b
    }
    #[inline(always)]
    fn timestamp(&self, x: f32) -> Timestamp {
        offset_time(self.base, f64::from(x)).unwrap_or(self.base)
    }
}

/// `f64` offsets: `s = offset · a + b` in `f64`.
#[derive(Clone, Copy)]
pub(crate) struct F64Column {
    a: f64,
    b: f64,
    base: Timestamp,
}

impl<S: Scalar> Column<S> for F64Column {
    type Item = f64;
    #[inline(always)]
    fn coord(&self, x: f64) -> S {
        S::from_f64(x * self.a + self.b)
    }
    #[inline(always)]
    fn timestamp(&self, x: f64) -> Timestamp {
        offset_time(self.base, x).unwrap_or(self.base)
    }
}

/// `u32` nanosecond offsets: `s = offset · a + b` in `f64`.
#[derive(Clone, Copy)]
pub(crate) struct NanosColumn {
    a: f64,
    b: f64,
    base: Timestamp,
}

impl<S: Scalar> Column<S> for NanosColumn {
    type Item = u32;
    #[inline(always)]
    fn coord(&self, x: u32) -> S {
        S::from_f64(f64::from(x) * self.a + self.b)
    }
    #[inline(always)]
    fn timestamp(&self, x: u32) -> Timestamp {
        self.base.checked_add(TimeDelta::from_nanos(i64::from(x))).unwrap_or(self.base)
    }
}

/// Something done with one concrete time column (the hot loops are monomorphised per form).
pub(crate) trait Visitor<S: Scalar> {
    /// The result.
    type Output;
    /// Runs with the column's items and their reader.
    fn visit<C: Column<S>>(self, items: &[C::Item], column: C) -> Self::Output;
}

/// Dispatches `times` to `visitor` with the reader of the coordinate
/// `s = (t − origin_ns) · inv_h_ns`; `None` for [`PointTimes::Missing`].
pub(crate) fn visit<S: Scalar, V: Visitor<S>>(
    times: &PointTimes<'_>,
    origin: Timestamp,
    inv_h_ns: f64,
    visitor: V,
) -> Option<V::Output> {
    // Offsets: s = (base − origin)·inv_h + offset·inv_h, the first term in integer ns.
    let b_of = |base: Timestamp| {
        (i128::from(base.as_nanos()) - i128::from(origin.as_nanos())) as f64 * inv_h_ns
    };
    Some(match *times {
        PointTimes::Missing => return None,
        PointTimes::Absolute(t) => {
            visitor.visit(t, AbsoluteColumn { origin_ns: origin.as_nanos(), inv_h_ns })
        }
        PointTimes::OffsetsF32 { base, offsets_s } => visitor.visit(
            offsets_s,
            F32Column { a: S::from_f64(inv_h_ns * 1e9), b: S::from_f64(b_of(base)), base },
        ),
        PointTimes::OffsetsF64 { base, offsets_s } => {
            visitor.visit(offsets_s, F64Column { a: inv_h_ns * 1e9, b: b_of(base), base })
        }
        PointTimes::OffsetsNanos { base, offsets_ns } => {
            visitor.visit(offsets_ns, NanosColumn { a: inv_h_ns, b: b_of(base), base })
        }
    })
}
