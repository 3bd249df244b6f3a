//! Ground-truth trajectories with exact derivatives, to generate ideal sensor data (after
//! GTSAM's `Scenario` classes). Time is `f64` seconds from the scenario's start.

use nalgebra::Vector3;
use slam_core::lie::{LieGroup, NavState, Se3, So3};
use slam_core::{ImuSample, Timestamp};

/// A smooth body trajectory: pose, angular velocity in the body frame, and velocity and
/// acceleration of the body origin in the world, all exact at any time.
pub trait Scenario {
    /// `world_from_body` at `t_s`.
    fn pose(&self, t_s: f64) -> Se3;
    /// Angular velocity in the body frame (rad/s).
    fn omega_body(&self, t_s: f64) -> Vector3<f64>;
    /// Velocity of the body origin in the world (m/s).
    fn velocity_world(&self, t_s: f64) -> Vector3<f64>;
    /// Acceleration of the body origin in the world (m/s²).
    fn accel_world(&self, t_s: f64) -> Vector3<f64>;

    /// The navigation state.
    fn nav_state(&self, t_s: f64) -> NavState {
        let p = self.pose(t_s);
        NavState::new(*p.rotation(), *p.translation(), self.velocity_world(t_s))
    }
    /// Velocity in the body frame.
    fn velocity_body(&self, t_s: f64) -> Vector3<f64> {
        self.pose(t_s).rotation().inverse_act(&self.velocity_world(t_s))
    }
    /// The specific force an ideal IMU at the body origin measures,
    /// `Rᵀ (a_W − g_W)` (theory.md §A.1; `gravity_world` is e.g. `(0, 0, −9.81)`).
    fn specific_force_body(&self, t_s: f64, gravity_world: &Vector3<f64>) -> Vector3<f64> {
        self.pose(t_s).rotation().inverse_act(&(self.accel_world(t_s) - gravity_world))
    }
    /// An ideal (noise- and bias-free) IMU sample at `t_s`, stamped `t0 + t_s`.
    fn imu_sample(&self, t0: Timestamp, t_s: f64, gravity_world: &Vector3<f64>) -> ImuSample {
        let offset = (t_s * 1e9).round() as i64;
        ImuSample {
            t: Timestamp::from_nanos(t0.as_nanos().saturating_add(offset)),
            accel_m_s2: self.specific_force_body(t_s, gravity_world),
            gyro_rad_s: self.omega_body(t_s),
        }
    }
}

/// Constant body twist: `T(t) = T₀ · Exp(t · [ω_b; v_b])` (GTSAM's `ConstantTwistScenario`);
/// a helix in general, a circle for `ω_b = (0, 0, w)`, `v_b = (v, 0, 0)`.
#[derive(Clone, Debug)]
pub struct ConstantTwistScenario {
    /// Body angular velocity (rad/s).
    pub omega_body: Vector3<f64>,
    /// Body linear velocity (m/s).
    pub v_body: Vector3<f64>,
    /// Pose at `t = 0`.
    pub start: Se3,
}

impl Scenario for ConstantTwistScenario {
    fn pose(&self, t_s: f64) -> Se3 {
        let w = self.omega_body * t_s;
        let v = self.v_body * t_s;
        self.start.compose(&Se3::exp(&nalgebra::Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)))
    }
    fn omega_body(&self, _t_s: f64) -> Vector3<f64> {
        self.omega_body
    }
    fn velocity_world(&self, t_s: f64) -> Vector3<f64> {
        self.pose(t_s).rotation().act(&self.v_body)
    }
    /// `d/dt (R v_b) = R (ω_b × v_b)`.
    fn accel_world(&self, t_s: f64) -> Vector3<f64> {
        self.pose(t_s).rotation().act(&self.omega_body.cross(&self.v_body))
    }
}

/// Constant body angular velocity and constant world acceleration (GTSAM's
/// `AcceleratingScenario`): `R(t) = R₀ Exp(ω_b t)`, `p(t) = p₀ + v₀ t + ½ a t²`.
#[derive(Clone, Debug)]
pub struct AcceleratingScenario {
    /// Attitude at `t = 0`.
    pub rotation0: So3,
    /// Position at `t = 0` (m).
    pub position0: Vector3<f64>,
    /// Velocity at `t = 0` (m/s, world).
    pub velocity0: Vector3<f64>,
    /// World acceleration (m/s²).
    pub accel_world: Vector3<f64>,
    /// Body angular velocity (rad/s).
    pub omega_body: Vector3<f64>,
}

impl Scenario for AcceleratingScenario {
    fn pose(&self, t_s: f64) -> Se3 {
        let r = self.rotation0.compose(&So3::exp(&(self.omega_body * t_s)));
        let p = self.position0 + self.velocity0 * t_s + self.accel_world * (0.5 * t_s * t_s);
        Se3::new(r, p)
    }
    fn omega_body(&self, _t_s: f64) -> Vector3<f64> {
        self.omega_body
    }
    fn velocity_world(&self, t_s: f64) -> Vector3<f64> {
        self.velocity0 + self.accel_world * t_s
    }
    fn accel_world(&self, _t_s: f64) -> Vector3<f64> {
        self.accel_world
    }
}

/// A smooth, non-trivial motion with time-varying rates: position
/// `p(t) = Σ_axes a sin(ω t + φ)`, attitude `R(t) = Exp(θ(t))` with each component of `θ`
/// sinusoidal (amplitudes kept below π/2 so `θ` stays in the principal ball).
///
/// The body angular velocity is `ω_b = J_r(θ) θ̇`, exact.
#[derive(Clone, Debug)]
pub struct SinusoidScenario {
    /// Position amplitudes (m), angular frequencies (rad/s) and phases (rad), per axis.
    pub position: [(f64, f64, f64); 3],
    /// Rotation-vector amplitudes (rad, each < π/2/√3), angular frequencies and phases.
    pub rotation: [(f64, f64, f64); 3],
}

impl SinusoidScenario {
    /// A figure-eight-like motion with all six degrees of freedom excited.
    pub fn lively() -> Self {
        Self {
            position: [(3.0, 0.7, 0.0), (2.0, 1.4, 0.3), (0.5, 0.9, 1.0)],
            rotation: [(0.3, 1.1, 0.2), (0.25, 0.8, 1.3), (0.8, 0.6, 0.0)],
        }
    }
    fn theta(&self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let f = |(a, w, ph): (f64, f64, f64)| (a * (w * t + ph).sin(), a * w * (w * t + ph).cos());
        let (x, dx) = f(self.rotation[0]);
        let (y, dy) = f(self.rotation[1]);
        let (z, dz) = f(self.rotation[2]);
        (Vector3::new(x, y, z), Vector3::new(dx, dy, dz))
    }
    fn pos(&self, t: f64, derivative: u32) -> Vector3<f64> {
        let f = |(a, w, ph): (f64, f64, f64)| {
            let x = w * t + ph;
            match derivative {
                0 => a * x.sin(),
                1 => a * w * x.cos(),
                _ => -a * w * w * x.sin(),
            }
        };
        Vector3::new(f(self.position[0]), f(self.position[1]), f(self.position[2]))
    }
}

impl Scenario for SinusoidScenario {
    fn pose(&self, t_s: f64) -> Se3 {
        Se3::new(So3::exp(&self.theta(t_s).0), self.pos(t_s, 0))
    }
    fn omega_body(&self, t_s: f64) -> Vector3<f64> {
        let (th, dth) = self.theta(t_s);
        So3::right_jacobian(&th) * dth
    }
    fn velocity_world(&self, t_s: f64) -> Vector3<f64> {
        self.pos(t_s, 1)
    }
    fn accel_world(&self, t_s: f64) -> Vector3<f64> {
        self.pos(t_s, 2)
    }
}
