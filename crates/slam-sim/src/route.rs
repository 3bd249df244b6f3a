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
//!
//! **Stops** ([`Stop`], the fast scenario's in-place spins): on a straight leg the robot brakes to
//! rest, spins in place and drives on. Real time `t` then runs through a warp of the route's own
//! time `σ` with rate `f = dσ/dt`: `f = 1 − S(x)` over the braking ramp of length `D`
//! (`x = (t − a)/D`, so `σ` advances `D/2` over it, `∫₀¹ S = ½`), `f = 0` for the spin of length
//! `H`, `f = S(x)` over the acceleration ramp; the heading gains `φ = Φ·S(y)` during the spin
//! (`y` its phase, `Φ` the spin angle, a whole number of turns). Position, velocity and
//! acceleration are `p(σ)`, `p′(σ)·f` and `p″(σ)·f² + p′(σ)·ḟ`; the heading is the direction of
//! `p′(σ)` plus `φ`, so the base never moves sideways. A stop takes `2D + H` of real time for
//! `D` of route time: the lap's period grows by `D + H` per stop.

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

/// A stop on a straight leg: brake to rest, spin in place, drive on ([module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stop {
    /// The route time (s, on the route without stops) at which the robot is at rest.
    pub route_s: f64,
    /// Duration of the braking, and of the acceleration after the spin (s, each).
    pub ramp_s: f64,
    /// Duration of the spin (s).
    pub spin_s: f64,
    /// The spin angle (rad, counter-clockwise positive; a whole number of turns).
    pub spin_rad: f64,
}

/// Where real time is in the route's time, and the spin.
#[derive(Clone, Copy, Debug)]
struct Warp {
    /// Route time σ.
    sigma: f64,
    /// dσ/dt.
    rate: f64,
    /// d²σ/dt².
    rate_dot: f64,
    /// Heading added by the spins so far in this lap.
    spin_rad: f64,
    /// Its rate.
    spin_rate_rad_s: f64,
}

/// The integral of the septic smoothstep, `∫₀ˣ S = 7x⁵ − 14x⁶ + 10x⁷ − 2.5x⁸` (½ at 1).
fn smoothstep_integral(x: f64) -> f64 {
    let x5 = x.powi(5);
    x5 * (7.0 + x * (-14.0 + x * (10.0 - 2.5 * x)))
}

/// A closed route driven with rounded corners.
#[derive(Clone, Debug)]
pub struct Route {
    waypoints: Vec<Point2<f64>>,
    speed_m_s: f64,
    blend_half_s: f64,
    /// The stops, in route-time order, and the real time (within a lap) each one's braking
    /// starts at.
    stops: Vec<Stop>,
    stop_start_s: Vec<f64>,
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
        Self {
            waypoints,
            speed_m_s,
            blend_half_s,
            stops: Vec::new(),
            stop_start_s: Vec::new(),
            corner_s,
            directions,
        }
    }

    /// The same route with `stops`. The caller (the scenario table) guarantees that each lies
    /// on a straight leg with its ramps (`route_s ± ramp_s/2` clear of every corner blend) and
    /// that they come in increasing route time within the first lap.
    pub(crate) fn with_stops(mut self, stops: Vec<Stop>) -> Self {
        let mut extra = 0.0;
        self.stop_start_s = stops
            .iter()
            .map(|s| {
                let start = s.route_s - 0.5 * s.ramp_s + extra;
                extra += s.ramp_s + s.spin_s;
                start
            })
            .collect();
        self.stops = stops;
        self
    }

    /// The stops.
    pub fn stops(&self) -> &[Stop] {
        &self.stops
    }

    /// Real time within a lap to the route's time and the spin.
    fn warp(&self, t_s: f64) -> Warp {
        let tl = t_s.rem_euclid(self.period_s());
        let mut offset = 0.0;
        let mut spin = 0.0;
        for (stop, &a) in self.stops.iter().zip(&self.stop_start_s) {
            let (d, h) = (stop.ramp_s, stop.spin_s);
            let at = |sigma, rate, rate_dot, spin_rad, spin_rate_rad_s| Warp {
                sigma,
                rate,
                rate_dot,
                spin_rad,
                spin_rate_rad_s,
            };
            let sigma0 = a - offset;
            if tl < a {
                return at(tl - offset, 1.0, 0.0, spin, 0.0);
            }
            if tl < a + d {
                let x = (tl - a) / d;
                let (s, ds, _) = smoothstep(x);
                return at(sigma0 + d * (x - smoothstep_integral(x)), 1.0 - s, -ds / d, spin, 0.0);
            }
            if tl < a + d + h {
                let (s, ds, _) = smoothstep((tl - a - d) / h);
                return at(
                    sigma0 + 0.5 * d,
                    0.0,
                    0.0,
                    spin + stop.spin_rad * s,
                    stop.spin_rad * ds / h,
                );
            }
            spin += stop.spin_rad;
            if tl < a + 2.0 * d + h {
                let x = (tl - a - d - h) / d;
                let (s, ds, _) = smoothstep(x);
                return at(sigma0 + 0.5 * d + d * smoothstep_integral(x), s, ds / d, spin, 0.0);
            }
            offset += d + h;
        }
        Warp { sigma: tl - offset, rate: 1.0, rate_dot: 0.0, spin_rad: spin, spin_rate_rad_s: 0.0 }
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
    /// The time one lap takes (with its stops).
    pub fn period_s(&self) -> f64 {
        self.route_period_s() + self.stops.iter().map(|s| s.ramp_s + s.spin_s).sum::<f64>()
    }

    /// The time one lap takes without stops.
    fn route_period_s(&self) -> f64 {
        self.corner_s[self.waypoints.len()]
    }

    /// Position, velocity and acceleration at `t_s` seconds.
    pub fn kinematics(&self, t_s: f64) -> (Point2<f64>, Vector2<f64>, Vector2<f64>) {
        let w = self.warp(t_s);
        let (p, vel, acc) = self.route_kinematics(w.sigma);
        (p, vel * w.rate, acc * (w.rate * w.rate) + vel * w.rate_dot)
    }

    /// Position and its first two derivatives in route time at route time `t_s`.
    fn route_kinematics(&self, t_s: f64) -> (Point2<f64>, Vector2<f64>, Vector2<f64>) {
        let n = self.waypoints.len();
        let period = self.route_period_s();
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
        let w = self.warp(t.as_secs_f64());
        let (p, dp, ddp) = self.route_kinematics(w.sigma);
        // the heading of the path (defined at rest too) plus the spin
        let yaw = dp.y.atan2(dp.x) + w.spin_rad;
        let path_rate = (dp.x * ddp.y - dp.y * ddp.x) / dp.norm_squared();
        RobotState {
            t,
            world_from_body: Se2::new(p.x, p.y, yaw),
            velocity_in_world_m_s: dp * w.rate,
            accel_in_world_m_s2: ddp * (w.rate * w.rate) + dp * w.rate_dot,
            yaw_rate_rad_s: path_rate * w.rate + w.spin_rate_rad_s,
        }
    }

    /// Largest speed and largest |yaw rate| over one lap, sampled every millisecond.
    pub fn speed_and_yaw_rate_bounds(&self) -> (f64, f64) {
        let steps = (self.period_s() * 1000.0).ceil() as usize;
        let mut max_v: f64 = 0.0;
        let mut max_w: f64 = 0.0;
        for k in 0..=steps {
            let state = self.state_at(Timestamp::from_nanos(k as i64 * 1_000_000));
            max_v = max_v.max(state.speed_m_s());
            max_w = max_w.max(state.yaw_rate_rad_s.abs());
        }
        (max_v, max_w)
    }
}
