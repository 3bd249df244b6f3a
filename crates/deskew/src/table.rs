//! The pose table: `ref_from_sensor(t)` sampled on a uniform grid over the sweep, blended
//! linearly in between, so that the pose of each point costs a few multiply-adds.
//!
//! # Layout
//!
//! Nodes sit at the grid times `g₀ + j·h` inside the sweep `[start, end]`, plus `start` and
//! `end` themselves; the grid is anchored so that the reference time (when it lies inside the
//! sweep) is a node, where the table holds the identity exactly. With the coordinate
//! `s = (t − g₀)/h`, segment `k = ⌊s⌋` (clamped to the table) holds the affine map
//! `A(s) = C_k + s·B_k`, the linear blend of its two end nodes' `3 × 4` matrices `[R | p]`:
//! `B_k = (M_{k+1} − M_k)/(σ_{k+1} − σ_k)`, `C_k = M_k − σ_k B_k` with `σ` the nodes'
//! coordinates. Per point: one multiply-add for `s`, a magic-number rounding for `k` (no
//! search, no branch) and `q = C_k p̄ + s (B_k p̄)` with the segment's columns as four-lane
//! vectors (the three rows and a padding lane at once: 8 vector multiplies and 8 adds, one SSE
//! register per column in `f32`, two in `f64`). The coefficients (128 bytes per segment in
//! `f32`, 256 in `f64`) stay in L1: a 100 ms sweep with 1 ms segments is 100 segments.
//!
//! Blending does not keep `A(s)` a rotation; its error against the true pose is bounded in
//! [`crate::bound`].

use slam_core::{LieGroup, MotionModel, Se3, TimeDelta, Timestamp};

use crate::error::DeskewError;
use crate::point::{DeskewPoint, Dim};
use crate::scalar::{Lanes, Scalar};

/// The most segments a table may have (about 200 MB of `f64` coefficients).
pub const MAX_SEGMENTS: usize = 1 << 20;

/// `ref_from_sensor` over a sweep on a uniform grid, ready for per-point lookup in the
/// storage scalar `S`.
#[derive(Clone, Debug)]
pub struct PoseTable<S: Scalar> {
    start: Timestamp,
    end: Timestamp,
    reference_time: Timestamp,
    /// Grid origin `g₀ ≤ start`.
    origin: Timestamp,
    /// Grid spacing (ns, ≥ 1).
    h_ns: i64,
    /// `1/h` per nanosecond (0 for a sweep of zero length).
    inv_h_ns: f64,
    /// Node times, strictly increasing, from `start` to `end`.
    node_times: Vec<Timestamp>,
    /// `ref_from_sensor` at the node times.
    nodes: Vec<Se3>,
    /// Per segment: the columns of `C = [R | p]` then those of `B`, each padded to 4 lanes.
    coeffs: Vec<Segment<S>>,
}

/// `[R | p]` row-major.
fn rows(m: &Se3) -> [f64; 12] {
    let r = m.rotation().matrix();
    let p = m.translation();
    [
        r[(0, 0)],
        r[(0, 1)],
        r[(0, 2)],
        p.x,
        r[(1, 0)],
        r[(1, 1)],
        r[(1, 2)],
        p.y,
        r[(2, 0)],
        r[(2, 1)],
        r[(2, 2)],
        p.z,
    ]
}

fn is_finite(m: &Se3) -> bool {
    m.rotation().matrix().iter().chain(m.translation().iter()).all(|v| v.is_finite())
}

impl<S: Scalar> PoseTable<S> {
    /// Samples `ref_from_sensor(t) = fixed_from_sensor(t_ref)⁻¹ · fixed_from_sensor(t)` of
    /// `model` over `[start, end]` with grid spacing `segment`, anchored at `reference_time`
    /// when it lies inside the sweep.
    ///
    /// The model is queried at `reference_time`, `start`, `end` and every grid time in
    /// between (about `(end − start)/segment + 2` queries); every one must lie in its
    /// [`MotionModel::interval`].
    pub fn build<M: MotionModel>(
        model: &M,
        start: Timestamp,
        end: Timestamp,
        reference_time: Timestamp,
        segment: TimeDelta,
    ) -> Result<Self, DeskewError<M::Error>> {
        if end < start {
            return Err(DeskewError::BadSpan { start, end });
        }
        let h_ns = segment.as_nanos();
        if h_ns <= 0 {
            return Err(DeskewError::BadSegment { segment });
        }
        let span_ns = i128::from(end.as_nanos()) - i128::from(start.as_nanos());
        let n_needed = (span_ns / i128::from(h_ns)) as u128 + 2;
        if n_needed > MAX_SEGMENTS as u128 {
            return Err(DeskewError::TooManySegments {
                span: TimeDelta::from_nanos(i64::try_from(span_ns).unwrap_or(i64::MAX)),
                segment,
                n_segments: n_needed,
                max: MAX_SEGMENTS,
            });
        }
        let (lo, hi) = model.interval();
        // The deskewer checks the sweep's extent first and names the offending point; here
        // only the times are known.
        let times = [
            ("the reference time", reference_time),
            ("the sweep start", start),
            ("the sweep end", end),
        ];
        for (what, t) in times {
            if t < lo || t > hi {
                return Err(DeskewError::OutsideModelInterval {
                    what,
                    point_idx: None,
                    t,
                    start: lo,
                    end: hi,
                });
            }
        }
        // Grid origin: the reference time minus whole segments, at or before `start`.
        let origin = if reference_time > start && reference_time <= end {
            let before = i128::from(reference_time.as_nanos()) - i128::from(start.as_nanos());
            let m = (before + i128::from(h_ns) - 1) / i128::from(h_ns);
            Timestamp::from_nanos(
                (i128::from(reference_time.as_nanos()) - m * i128::from(h_ns)) as i64,
            )
        } else {
            start
        };
        let mut node_times = vec![start];
        let mut k: i64 = 1;
        loop {
            let t = i128::from(origin.as_nanos()) + i128::from(k) * i128::from(h_ns);
            if t >= i128::from(end.as_nanos()) {
                break;
            }
            if t > i128::from(start.as_nanos()) {
                node_times.push(Timestamp::from_nanos(t as i64));
            }
            k += 1;
        }
        if end > start {
            node_times.push(end);
        }
        let pose = |t: Timestamp| {
            let m =
                model.fixed_from_sensor(t).map_err(|source| DeskewError::Model { t, source })?;
            if is_finite(&m) { Ok(m) } else { Err(DeskewError::NonFinitePose { t }) }
        };
        let ref_from_fixed = pose(reference_time)?.inverse();
        let mut nodes = Vec::with_capacity(node_times.len());
        for &t in &node_times {
            nodes.push(if t == reference_time {
                Se3::identity()
            } else {
                ref_from_fixed.compose(&pose(t)?)
            });
        }
        let inv_h_ns = if end > start { 1.0 / h_ns as f64 } else { 0.0 };
        Ok(Self::from_nodes(start, end, reference_time, origin, h_ns, inv_h_ns, node_times, nodes))
    }

    #[allow(clippy::too_many_arguments)]
    fn from_nodes(
        start: Timestamp,
        end: Timestamp,
        reference_time: Timestamp,
        origin: Timestamp,
        h_ns: i64,
        inv_h_ns: f64,
        node_times: Vec<Timestamp>,
        nodes: Vec<Se3>,
    ) -> Self {
        let sigma = |t: Timestamp| {
            (i128::from(t.as_nanos()) - i128::from(origin.as_nanos())) as f64 * inv_h_ns
        };
        // Column j of [R | p], row i, at lane 4j + i (lane 3 of each column stays 0).
        let lanes = |m: &[f64; 12]| {
            let mut l = [0.0; 16];
            for i in 0..3 {
                for j in 0..4 {
                    l[4 * j + i] = m[4 * i + j];
                }
            }
            l
        };
        let coeffs = if nodes.len() == 1 {
            let m = lanes(&rows(&nodes[0]));
            let mut c = [S::ZERO; 32];
            for i in 0..16 {
                c[i] = S::from_f64(m[i]);
            }
            vec![Segment(c)]
        } else {
            (0..nodes.len() - 1)
                .map(|k| {
                    let (m0, m1) = (lanes(&rows(&nodes[k])), lanes(&rows(&nodes[k + 1])));
                    let (s0, s1) = (sigma(node_times[k]), sigma(node_times[k + 1]));
                    let mut c = [S::ZERO; 32];
                    for i in 0..16 {
                        let b = (m1[i] - m0[i]) / (s1 - s0);
                        c[i] = S::from_f64(m0[i] - s0 * b);
                        c[16 + i] = S::from_f64(b);
                    }
                    Segment(c)
                })
                .collect()
        };
        Self { start, end, reference_time, origin, h_ns, inv_h_ns, node_times, nodes, coeffs }
    }

    /// The table of the inverse motion, `sensor_from_ref(t)`, on the same nodes (for
    /// re-skewing). Blending the inverses is not the inverse of the blend: a round trip
    /// through both tables is exact at the nodes and within twice the bound of
    /// [`crate::bound`] in between.
    pub fn inverse(&self) -> Self {
        Self::from_nodes(
            self.start,
            self.end,
            self.reference_time,
            self.origin,
            self.h_ns,
            self.inv_h_ns,
            self.node_times.clone(),
            self.nodes.iter().map(LieGroup::inverse).collect(),
        )
    }

    /// First time covered.
    pub fn start(&self) -> Timestamp {
        self.start
    }
    /// Last time covered.
    pub fn end(&self) -> Timestamp {
        self.end
    }
    /// The time whose sensor frame the table maps into.
    pub fn reference_time(&self) -> Timestamp {
        self.reference_time
    }
    /// Grid spacing (the first and last segments may be shorter).
    pub fn segment(&self) -> TimeDelta {
        TimeDelta::from_nanos(self.h_ns)
    }
    /// Number of segments (1 for a sweep of zero length).
    pub fn n_segments(&self) -> usize {
        self.coeffs.len()
    }
    /// The node times and poses `ref_from_sensor` there.
    pub fn nodes(&self) -> impl Iterator<Item = (Timestamp, &Se3)> {
        self.node_times.iter().copied().zip(&self.nodes)
    }

    /// The table coordinate of `t`.
    pub(crate) fn coord_of(&self, t: Timestamp) -> f64 {
        (i128::from(t.as_nanos()) - i128::from(self.origin.as_nanos())) as f64 * self.inv_h_ns
    }
    /// The grid origin.
    pub(crate) fn origin(&self) -> Timestamp {
        self.origin
    }
    /// `1/h` per ns.
    pub(crate) fn inv_h_ns(&self) -> f64 {
        self.inv_h_ns
    }

    /// Maps one point measured at `t` (inside the table; times outside are clamped to its
    /// first or last segment, which extrapolates linearly).
    pub fn transform<P: DeskewPoint<Scalar = S>>(&self, t: Timestamp, p: &mut P) {
        let s = S::from_f64(self.coord_of(t));
        *p = apply(&self.coeffs, s, *p).0;
    }

    /// The kernel over a chunk, in place. Returns the sum of the padding lane, which is 0
    /// exactly when every coordinate and coordinate is finite (NaN otherwise).
    #[inline]
    pub(crate) fn run_in_place<P, C>(&self, points: &mut [P], items: &[C::Item], column: C) -> S
    where
        P: DeskewPoint<Scalar = S>,
        C: crate::times::Column<S>,
    {
        let coeffs = self.coeffs.as_slice();
        let mut pad = S::Lanes::splat(S::ZERO);
        for (p, &t) in points.iter_mut().zip(items) {
            let (q, lanes) = apply(coeffs, column.coord(t), *p);
            *p = q;
            pad = pad + lanes;
        }
        pad.to_array()[3]
    }

    /// The kernel over a chunk, from `src` into `dst`; returns the padding lane's sum.
    #[inline]
    pub(crate) fn run_into<P, C>(&self, src: &[P], items: &[C::Item], dst: &mut [P], column: C) -> S
    where
        P: DeskewPoint<Scalar = S>,
        C: crate::times::Column<S>,
    {
        let coeffs = self.coeffs.as_slice();
        let mut pad = S::Lanes::splat(S::ZERO);
        for ((q, p), &t) in dst.iter_mut().zip(src).zip(items) {
            let (out, lanes) = apply(coeffs, column.coord(t), *p);
            *q = out;
            pad = pad + lanes;
        }
        pad.to_array()[3]
    }
}

/// `q = C_k p̄ + s (B_k p̄)` with `k = ⌊s⌋` clamped to the table.
///
/// The segment's coefficients are stored by column (`C`'s four columns, then `B`'s, each
/// padded to four lanes), so the three rows are computed together in four SIMD lanes. The
/// padding lane's coefficients are 0, so it holds 0 for finite inputs and NaN otherwise: the
/// caller sums it to detect non-finite coordinates without a separate pass.
#[inline(always)]
fn apply<S: Scalar, P: DeskewPoint<Scalar = S>>(
    coeffs: &[Segment<S>],
    s: S,
    p: P,
) -> (P, S::Lanes) {
    let k = s.segment_index().min(coeffs.len() - 1);
    let c = &coeffs[k].0;
    let col = |j: usize| S::Lanes::from_array([c[4 * j], c[4 * j + 1], c[4 * j + 2], c[4 * j + 3]]);
    let [x, y, z] = p.xyz();
    let (x, y, z, s) =
        (S::Lanes::splat(x), S::Lanes::splat(y), S::Lanes::splat(z), S::Lanes::splat(s));
    let q = match P::DIM {
        Dim::Three => {
            (col(0) * x + col(1) * y + col(2) * z + col(3))
                + s * (col(4) * x + col(5) * y + col(6) * z + col(7))
        }
        Dim::Two => (col(0) * x + col(1) * y + col(3)) + s * (col(4) * x + col(5) * y + col(7)),
    };
    let r = q.to_array();
    let mut out = p;
    out.set_xyz([r[0], r[1], r[2]]);
    (out, q)
}

/// One segment's coefficients, aligned for SIMD loads.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(crate) struct Segment<S>(pub(crate) [S; 32]);
