//! How far the pose table's blend can be from the motion it samples.
//!
//! # The bound
//!
//! Fix a point `x` (sensor frame, `|x| ≤ r`) and let `f(t) = M(t)·x = R(t)x + p(t)`, with
//! `M(t) = ref_from_sensor(t)`. On a segment of length `≤ h` the table returns the linear
//! blend of `f` at the segment's ends. Writing the blend error with the Green's function of
//! `−d²/du²` on `[0, 1]`, `G(u, σ) = min(u, σ)·(1 − max(u, σ)) ≥ 0`
//! (`∫G dσ = u(1 − u)/2 ≤ 1/8`, `G ≤ u(1 − u) ≤ 1/4`):
//!
//! `(1 − u) f(t₀) + u f(t₁) − f(t₀ + u h) = h² ∫ G(u, σ) f''(σ) dσ + h Σⱼ G(u, σⱼ) Jⱼ`
//!
//! where `Jⱼ` are the jumps of `f'` inside the segment. With the body rate `ω`, its
//! derivative `α` and the acceleration `a` of the sensor origin (in the reference frame),
//! `f'' = R(ω × (ω × x) + α × x) + a` and a jump `Δω` of the rate makes `f'` jump by
//! `R(Δω × x)`. Hence, rigorously (up to floating-point rounding),
//!
//! `‖error‖ ≤ h²/8 · ((Ω² + Α)·r + A) + h/4 · J·r`                       (**B1**)
//!
//! with `Ω = sup|ω|`, `Α = sup|α|`, `A = sup|a|` and `J` the largest total rate jump inside
//! one segment ([`MotionBounds`]). For a constant twist `ξ = [ω; v]` (geodesic) `f''` is
//! `R·ω × (ω × x + v)`, whose norm is constant along the segment, so (B1) holds with
//! `Α = J = 0` and `A = |ω × v|`, and for `v = 0`, `x ⊥ ω` it is attained to leading order at
//! mid-segment: the bound is sharp. Examples: `h = 1 ms`, `Ω = 1 rad/s`, `r = 100 m`:
//! `1.25 × 10⁻⁵ m`. An IMU's readings are held constant between samples, so its propagated
//! rate steps at every sample: at 200 Hz with an angular acceleration of 1 rad/s² (steps of
//! 0.005 rad/s) the kink term adds `h/4·J·r = 1.25 × 10⁻⁴ m` at 100 m and dominates; shorten
//! the segments for far points if that matters.
//!
//! The inverse table (re-skew: `y ↦ M(t)⁻¹ y`) has `f = Rᵀ(y − p)`, whose second derivative
//! adds the transport term `2 ω × (Rᵀ p')`:
//!
//! `‖error‖ ≤ h²/8 · ((Ω² + Α)·r + 2Ω·V + A) + h/4 · J·r`                 (**B2**)
//!
//! with `V = sup|p'|` the speed and `r` the radius of the original (sensor-frame) point. A
//! deskew–re-skew round trip through both tables is within (B1) + (B2) (the blend of
//! rotations has operator norm ≤ 1).
//!
//! Rounding adds a few units of the storage type's precision times `r + |p|`.

use slam_core::{ImuBias, ImuSample, TimeDelta};

/// Suprema of the motion's rates over the sweep (what (B1) and (B2) need).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct MotionBounds {
    /// `Ω`: the largest body angular rate (rad/s).
    pub max_rate_rad_s: f64,
    /// `Α`: the largest angular acceleration where the rate is differentiable (rad/s²).
    pub max_angular_accel_rad_s2: f64,
    /// `A`: the largest acceleration of the sensor origin in the reference frame (m/s²).
    pub max_accel_m_s2: f64,
    /// `J`: the largest sum of the rate's jumps `|Δω|` inside any one table segment (rad/s);
    /// 0 for a smooth motion.
    pub max_rate_jump_rad_s: f64,
    /// `V`: the largest speed of the sensor origin (m/s); only the inverse table's bound uses it.
    pub max_speed_m_s: f64,
}

/// (B1): the largest distance between a table-deskewed point within `radius_m` of the sensor
/// and the exactly deskewed one, for segments of at most `segment_s` seconds.
pub fn table_error_bound(bounds: &MotionBounds, segment_s: f64, radius_m: f64) -> f64 {
    let b = bounds;
    let h = segment_s;
    h * h / 8.0
        * ((b.max_rate_rad_s * b.max_rate_rad_s + b.max_angular_accel_rad_s2) * radius_m
            + b.max_accel_m_s2)
        + h / 4.0 * b.max_rate_jump_rad_s * radius_m
}

/// (B2): the same for the inverse table (re-skew) of points that were within `radius_m` of
/// the sensor.
pub fn inverse_table_error_bound(bounds: &MotionBounds, segment_s: f64, radius_m: f64) -> f64 {
    table_error_bound(bounds, segment_s, radius_m)
        + segment_s * segment_s / 8.0 * 2.0 * bounds.max_rate_rad_s * bounds.max_speed_m_s
}

impl MotionBounds {
    /// Conservative bounds for the motion an IMU propagates from `samples` (readings held from
    /// each sample's time to the next, as `imu-preint` integrates them), with the bias
    /// estimate `bias`, gravity of magnitude `gravity_m_s2` and a speed bound `max_speed_m_s`:
    /// `Ω = max|ω̃ − b_g|`, `Α = 0`, `A = max|ã − b_a| + g` (any attitude), `J` the largest
    /// sum of consecutive rate steps within any window of length `segment`.
    ///
    /// For a sensor mounted at a lever arm `l` from the IMU, evaluate the bounds at radius
    /// `r + |l|` (the point's distance from the IMU).
    pub fn from_imu_samples(
        samples: &[ImuSample],
        bias: &ImuBias,
        gravity_m_s2: f64,
        max_speed_m_s: f64,
        segment: TimeDelta,
    ) -> Self {
        let rates: Vec<_> = samples.iter().map(|s| s.gyro_rad_s - bias.gyro_rad_s).collect();
        let max_rate = rates.iter().map(|w| w.norm()).fold(0.0, f64::max);
        let max_accel =
            samples.iter().map(|s| (s.accel_m_s2 - bias.accel_m_s2).norm()).fold(0.0, f64::max)
                + gravity_m_s2.abs();
        // Jumps at sample k (from reading k−1 to k), summed over windows [t, t + segment].
        let jumps: Vec<(i64, f64)> = (1..samples.len())
            .map(|k| (samples[k].t.as_nanos(), (rates[k] - rates[k - 1]).norm()))
            .collect();
        let mut best = 0.0f64;
        let mut sum = 0.0;
        let mut first = 0;
        for (last, &(t, jump)) in jumps.iter().enumerate() {
            sum += jump;
            while t.saturating_sub(jumps[first].0) > segment.as_nanos() && first < last {
                sum -= jumps[first].1;
                first += 1;
            }
            best = best.max(sum);
        }
        Self {
            max_rate_rad_s: max_rate,
            max_angular_accel_rad_s2: 0.0,
            max_accel_m_s2: max_accel,
            max_rate_jump_rad_s: best,
            max_speed_m_s,
        }
    }
}
