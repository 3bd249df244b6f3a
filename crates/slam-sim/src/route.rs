//! The robot's ground-truth motion: a closed route of waypoints driven at a nominal speed,
//! with every corner rounded by a C³ blend, so position, velocity and acceleration are
//! polynomials of time known in closed form.
//!
//! Between corners the robot drives straight at speed `v`. A corner at waypoint `W` between
//! the unit directions `d_in` and `d_out` is passed at time `T` (the time the unrounded route
//! would reach `W`); for `u = t − T ∈ [−τ, τ]`
//!
//! `p(u) = W + v·u·((1 − s)·d_in + s·d_out)`, `s = S((u + τ)/(2τ))`,
//!
//! with the septic smoothstep `S(x) = 35x⁴ − 84x⁵ + 70x⁶ − 20x⁷`, whose first three derivatives
//! vanish at both ends: the blend joins the straight legs with continuous position, velocity,
//! acceleration and jerk. The path goes through `W` itself at `0.71·v` (for a right angle), so a
//! route along corridor centre lines stays in the corridors. The heading is the direction of
//! the velocity (a non-holonomic base): `θ = atan2(ṗ_y, ṗ_x)`, yaw rate `ω = (ṗ × p̈)/|ṗ|²`.
//! The route repeats with period `Σ L_i / v`.

use nalgebra::{Point2, Vector2};
use slam_core::{Se2, Timestamp};

/// The ground-truth kinematic state of the planar robot at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotState {
    /// The time.
    pub t: Timestamp,
    /// Pose of the base (= LiDAR = IMU frame) in the world.
    pub world_from_body: Se2,
    /// Velocity of the base origin in the world frame (m/s).
    pub velocity_in_world_m_s: Vector2<f64>,
    /// Acceleration of the base origin in the world frame (m/s²).
    pub accel_in_world_m_s2: Vector2<f64>,
    /// Yaw rate about the world (= body) z axis (rad/s).
    pub yaw_rate_rad_s: f64,
}

impl RobotState {
    /// Forward speed (the velocity is along the body x axis).
    pub fn speed_m_s(&self) -> f64 {
        self.velocity_in_world_m_s.norm()
    }
}

/// A closed route driven with rounded corners.
#[derive(Clone, Debug)]
pub struct Route {
    waypoints: Vec<Point2<f64>>,
    speed_m_s: f64,
    blend_half_s: f64,
    /// Time at which the unrounded route reaches waypoint `i` (`corner_s[0] = 0`), and the
    /// period as the last entry.
    corner_s: Vec<f64>,
    directions: Vec<Vector2<f64>>,
}

/// Septic smoothstep and its first two derivatives in `x`.
fn smoothstep(x: f64) -> (f64, f64, f64) {
    let x2 = x * x;
    let x3 = x2 * x;
    let s = x3 * x * (35.0 - 84.0 * x + 70.0 * x2 - 20.0 * x3);
    let ds = 140.0 * x3 * (1.0 - x).powi(3);
    let dds = 420.0 * x2 * (1.0 - x).powi(2) * (1.0 - 2.0 * x);
    (s, ds, dds)
}

impl Route {
    /// A closed route through `waypoints` (the last joins the first) at `speed_m_s`, each
    /// corner rounded over `2·blend_half_s`. The caller (the scenario table) guarantees legs
    /// longer than `2·speed·blend_half_s` and turns below 150°.
    pub(crate) fn new(waypoints: Vec<Point2<f64>>, speed_m_s: f64, blend_half_s: f64) -> Self {
        let n = waypoints.len();
        let mut corner_s = Vec::with_capacity(n + 1);
        let mut directions = Vec::with_capacity(n);
        let mut t = 0.0;
        for i in 0..n {
            corner_s.push(t);
            let leg = waypoints[(i + 1) % n] - waypoints[i];
            let length = leg.norm();
            directions.push(leg / length);
            t += length / speed_m_s;
        }
        corner_s.push(t);
        Self { waypoints, speed_m_s, blend_half_s, corner_s, directions }
    }

    /// The waypoints.
    pub fn waypoints(&self) -> &[Point2<f64>] {
        &self.waypoints
    }
    /// The nominal (straight-leg) speed.
    pub fn speed_m_s(&self) -> f64 {
        self.speed_m_s
    }
    /// Half the duration of a corner blend.
    pub fn blend_half_s(&self) -> f64 {
        self.blend_half_s
    }
    /// The time one lap takes.
    pub fn period_s(&self) -> f64 {
        self.corner_s[self.waypoints.len()]
    }

    /// Position, velocity and acceleration at `t_s` seconds.
    pub fn kinematics(&self, t_s: f64) -> (Point2<f64>, Vector2<f64>, Vector2<f64>) {
        let n = self.waypoints.len();
        let period = self.period_s();
        let tau = self.blend_half_s;
        let v = self.speed_m_s;
        let mut tl = t_s.rem_euclid(period);
        // Shift so that the blend around waypoint 0 (which straddles the wrap) is contiguous.
        if tl > period - tau {
            tl -= period;
        }
        // The corner whose time is nearest at or below tl + tau.
        let i = match self.corner_s[..n].partition_point(|&c| c <= tl + tau) {
            0 => 0,
            k => k - 1,
        };
        let u = tl - self.corner_s[i];
        let w = self.waypoints[i];
        let d_out = self.directions[i];
        if u.abs() < tau {
            let d_in = self.directions[(i + n - 1) % n];
            let (s, ds, dds) = smoothstep((u + tau) / (2.0 * tau));
            let (ds, dds) = (ds / (2.0 * tau), dds / (4.0 * tau * tau));
            let dir = d_in * (1.0 - s) + d_out * s;
            let delta = d_out - d_in;
            let p = w + dir * (v * u);
            let vel = dir * v + delta * (v * u * ds);
            let acc = delta * (2.0 * v * ds + v * u * dds);
            (p, vel, acc)
        } else {
            (w + d_out * (v * u), d_out * v, Vector2::zeros())
        }
    }

    /// The full state at `t`.
    pub fn state_at(&self, t: Timestamp) -> RobotState {
        let t_s = t.as_secs_f64();
        let (p, vel, acc) = self.kinematics(t_s);
        let yaw = vel.y.atan2(vel.x);
        let yaw_rate = (vel.x * acc.y - vel.y * acc.x) / vel.norm_squared();
        RobotState {
            t,
            world_from_body: Se2::new(p.x, p.y, yaw),
            velocity_in_world_m_s: vel,
            accel_in_world_m_s2: acc,
            yaw_rate_rad_s: yaw_rate,
        }
    }

    /// Largest speed and largest |yaw rate| over one lap, sampled every millisecond.
    pub fn speed_and_yaw_rate_bounds(&self) -> (f64, f64) {
        let steps = (self.period_s() * 1000.0).ceil() as usize;
        let mut max_v: f64 = 0.0;
        let mut max_w: f64 = 0.0;
        for k in 0..=steps {
            let (_, vel, acc) = self.kinematics(k as f64 * 1e-3);
            max_v = max_v.max(vel.norm());
            max_w = max_w.max(((vel.x * acc.y - vel.y * acc.x) / vel.norm_squared()).abs());
        }
        (max_v, max_w)
    }
}
