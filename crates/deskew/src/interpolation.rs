//! Interpolating a pose between two poses (theory.md §B.2), with `s = (t − t₀)/(t₁ − t₀)`.
//!
//! * [`Interpolation::Geodesic`]: `T(s) = T₀ · Exp(s · Log(T₀⁻¹ T₁))`, the SE(3) screw motion.
//!   Exact for a constant **body** twist (a car at constant speed and yaw rate drives an arc).
//! * [`Interpolation::Decoupled`]: `R(s) = R₀ · Exp(s · Log(R₀ᵀ R₁))` (slerp) and
//!   `p(s) = (1 − s) p₀ + s p₁`. Exact for a constant angular rate and a constant velocity in
//!   the frame of `T₀` (GTSAM's `Pose3::interpolateRt`, CT-ICP).
//!
//! The rotations agree; the positions differ by the sagitta of the arc: between two poses
//! `Δθ` apart in yaw at distance `d`, by `≈ d·Δθ/8` at `s = ½` — 6.2 mm for 10 m/s and
//! 0.5 rad/s over a 0.1 s sweep (the arc of radius 20 m and angle 0.05 rad has sagitta
//! `20·(1 − cos 0.025) = 6.25 mm`; tested). Beyond `[0, 1]` both extrapolate.

use slam_core::{LieGroup, Se3, So3};

/// How a pose between two poses (or along a constant velocity) is formed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Interpolation {
    /// The SE(3) geodesic (screw motion): exact for a constant body twist.
    #[default]
    Geodesic,
    /// Rotation slerp and linear translation: exact for constant angular rate and constant
    /// velocity in the first pose's frame.
    Decoupled,
}

/// The pose a fraction `s` of the way from `a` to `b` (`s` outside `[0, 1]` extrapolates).
pub fn interpolate(a: &Se3, b: &Se3, s: f64, interpolation: Interpolation) -> Se3 {
    match interpolation {
        Interpolation::Geodesic => a.interpolate(b, s),
        Interpolation::Decoupled => {
            let r =
                a.rotation().compose(&So3::exp(&(a.rotation().between(b.rotation()).log() * s)));
            Se3::new(r, a.translation() * (1.0 - s) + b.translation() * s)
        }
    }
}
