//! Shared test helpers: an oracle for constant-twist motion, a scenario adapter and sweeps.
#![allow(dead_code, unreachable_pub)]

use deskew::ConstantVelocityError;
use slam_core::nalgebra::{Matrix4, Point3, Vector3, Vector4, Vector6};
use slam_core::{MotionModel, Se3, Timestamp};
use slam_testkit::scenario::Scenario;

/// `expm(τ ξ^)` by nalgebra's matrix exponential (independent of slam-core's closed forms).
pub fn expm_twist(twist: &Vector6<f64>, tau_s: f64) -> Matrix4<f64> {
    (Se3::hat(twist) * tau_s).exp()
}

/// `m · p` for a homogeneous 4×4 `m`.
pub fn apply4(m: &Matrix4<f64>, p: [f64; 3]) -> [f64; 3] {
    let q = m * Vector4::new(p[0], p[1], p[2], 1.0);
    [q.x, q.y, q.z]
}

pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

pub fn norm(a: [f64; 3]) -> f64 {
    dist(a, [0.0; 3])
}

/// A slam-testkit scenario as a motion model (`fixed_from_sensor(t) = pose(t − t0)`).
pub struct ScenarioMotion<S> {
    pub scenario: S,
    pub t0: Timestamp,
    pub interval: (Timestamp, Timestamp),
}

impl<S: Scenario> MotionModel for ScenarioMotion<S> {
    type Error = ConstantVelocityError;
    fn interval(&self) -> (Timestamp, Timestamp) {
        self.interval
    }
    fn fixed_from_sensor(&self, t: Timestamp) -> Result<Se3, ConstantVelocityError> {
        let (start, end) = self.interval;
        if t < start || t > end {
            return Err(ConstantVelocityError::OutsideInterval { t, start, end });
        }
        Ok(self.scenario.pose(t.seconds_since(self.t0)))
    }
}

/// A piecewise-constant-rate motion (an IMU-like hold): the body rate is `rates[k]` on
/// `[t0 + k·period, t0 + (k+1)·period)`, the body velocity constant in the world.
pub struct SteppedRate {
    pub t0: Timestamp,
    pub period_s: f64,
    pub rates: Vec<Vector3<f64>>,
    pub velocity: Vector3<f64>,
}

impl MotionModel for SteppedRate {
    type Error = ConstantVelocityError;
    fn interval(&self) -> (Timestamp, Timestamp) {
        let end = self.t0.as_nanos() + (self.period_s * self.rates.len() as f64 * 1e9) as i64;
        (self.t0, Timestamp::from_nanos(end))
    }
    fn fixed_from_sensor(&self, t: Timestamp) -> Result<Se3, ConstantVelocityError> {
        use slam_core::{LieGroup, So3};
        let tau = t.seconds_since(self.t0);
        let mut r = So3::identity();
        let mut done = 0.0;
        for w in &self.rates {
            let dt = (tau - done).clamp(0.0, self.period_s);
            r = r.compose(&So3::exp(&(w * dt)));
            done += self.period_s;
            if done >= tau {
                break;
            }
        }
        Ok(Se3::new(r, self.velocity * tau))
    }
}

/// A deterministic sweep: `n` points within `radius` (m), times spread over `span_ns` from
/// `start` (unsorted: a pseudo-random permutation of a uniform grid).
pub fn sweep(
    n: usize,
    radius: f64,
    start: Timestamp,
    span_ns: i64,
    seed: u64,
) -> (Vec<[f64; 3]>, Vec<Timestamp>) {
    use rand::Rng;
    let mut rng = slam_testkit::rng(seed);
    let points = (0..n)
        .map(|_| {
            let r = radius * rng.random_range(0.05..1.0f64);
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let v = if v.norm() < 1e-3 { Vector3::x() } else { v.normalize() } * r;
            [v.x, v.y, v.z]
        })
        .collect();
    let times = (0..n)
        .map(|i| {
            let k = (i * 7919) % n.max(1);
            Timestamp::from_nanos(
                start.as_nanos() + (k as i128 * span_ns as i128 / (n.max(2) - 1) as i128) as i64,
            )
        })
        .collect();
    (points, times)
}

pub fn p3(p: [f64; 3]) -> Point3<f64> {
    Point3::new(p[0], p[1], p[2])
}
