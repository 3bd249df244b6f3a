//! The models of Vo et al.'s two standard examples (theory.md §C.8), built from their
//! parameters: the linear constant-velocity example and the nonlinear coordinated-turn,
//! range-bearing example.

use nalgebra::{SMatrix, SVector};

use crate::gaussian::Gaussian;
use crate::model::{
    BirthBernoulli, Constant, CoordinatedTurn, FixedBirth, LinearMeasurement, LinearMotion, Models,
    RangeBearing, UniformClutter,
};

/// The linear example's models.
pub type LinearModels = Models<
    LinearMotion<4>,
    LinearMeasurement<4, 2>,
    FixedBirth<4>,
    Constant,
    Constant,
    UniformClutter<2>,
>;

/// The nonlinear example's models.
pub type NonlinearModels =
    Models<CoordinatedTurn, RangeBearing, FixedBirth<5>, Constant, Constant, UniformClutter<2>>;

/// Parameters of the linear example; the defaults are Vo et al.'s (state `[p_x, v_x, p_y, v_y]`,
/// `T = 1 s`, `σ_v = 5 m/s²`, `σ_z = 10 m`, `p_D = 0.98`, `p_S = 0.99`, four birth terms with
/// `r_Γ = 0.03` and `P_Γ = diag(10²)`, clutter uniform on `[−1000, 1000]²`) with `λ_c = 10`,
/// the rate of `../shared/datasets/tracking/vo2009_seed0.json`.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearExample {
    /// Sampling interval (s).
    pub dt_s: f64,
    /// Process noise σ_v (m/s²).
    pub sigma_v_m_s2: f64,
    /// Measurement noise σ (m).
    pub sigma_z_m: f64,
    /// Detection probability.
    pub p_d: f64,
    /// Survival probability.
    pub p_s: f64,
    /// Mean clutter per scan.
    pub clutter_rate: f64,
    /// Clutter region `[lo, hi]²` (m).
    pub region_m: [f64; 2],
    /// Existence of each birth Bernoulli.
    pub birth_existence: f64,
    /// Birth means.
    pub birth_means: Vec<[f64; 4]>,
    /// Diagonal of the birth covariance.
    pub birth_cov_diag: [f64; 4],
}

impl Default for LinearExample {
    fn default() -> Self {
        Self {
            dt_s: 1.0,
            sigma_v_m_s2: 5.0,
            sigma_z_m: 10.0,
            p_d: 0.98,
            p_s: 0.99,
            clutter_rate: 10.0,
            region_m: [-1000.0, 1000.0],
            birth_existence: 0.03,
            birth_means: vec![
                [0.1, 0.0, 0.1, 0.0],
                [400.0, 0.0, -600.0, 0.0],
                [-800.0, 0.0, -200.0, 0.0],
                [-200.0, 0.0, 800.0, 0.0],
            ],
            birth_cov_diag: [100.0; 4],
        }
    }
}

impl LinearExample {
    /// The six models.
    pub fn models(&self) -> LinearModels {
        let cov =
            SMatrix::<f64, 4, 4>::from_diagonal(&SVector::<f64, 4>::from(self.birth_cov_diag));
        Models {
            motion: LinearMotion::constant_velocity_2d(self.dt_s, self.sigma_v_m_s2),
            measurement: LinearMeasurement::position_2d(self.sigma_z_m),
            birth: FixedBirth {
                bernoullis: self
                    .birth_means
                    .iter()
                    .map(|m| BirthBernoulli {
                        existence: self.birth_existence,
                        mixture: vec![Gaussian::new(SVector::<f64, 4>::from(*m), cov)],
                    })
                    .collect(),
            },
            survival: Constant(self.p_s),
            detection: Constant(self.p_d),
            clutter: UniformClutter {
                rate: self.clutter_rate,
                lower: [self.region_m[0]; 2],
                upper: [self.region_m[1]; 2],
            },
        }
    }
}

/// Parameters of the nonlinear example (theory.md §C.8): state `[p_x, v_x, p_y, v_y, ω]`,
/// `T = 1 s`, coordinated turn with `σ_vel = 5 m/s²`, `σ_turn = π/180 rad/s²`; sensor at the
/// origin measuring `[atan2(p_x, p_y), √(p_x² + p_y²)]` with σ = `(2π/180 rad, 10 m)`;
/// `p_D = 0.98`, `p_S = 0.99`; four birth terms at `[−1500, 0, 250, 0, 0]`,
/// `[−250, 0, 1000, 0, 0]`, `[250, 0, 750, 0, 0]`, `[1000, 0, 1500, 0, 0]` with std
/// `(50, 50, 50, 50, 6π/180)` and existences `0.02, 0.02, 0.03, 0.03`; clutter uniform on
/// `[−π/2, π/2] × [0, 2000]` with our rate `λ_c = 10` (the toolbox copies use 10–20).
#[derive(Clone, Debug, PartialEq)]
pub struct NonlinearExample {
    /// Sampling interval (s).
    pub dt_s: f64,
    /// Velocity noise (m/s²).
    pub sigma_vel_m_s2: f64,
    /// Turn-rate noise (rad/s²).
    pub sigma_turn_rad_s2: f64,
    /// Bearing noise (rad).
    pub sigma_bearing_rad: f64,
    /// Range noise (m).
    pub sigma_range_m: f64,
    /// Detection probability.
    pub p_d: f64,
    /// Survival probability.
    pub p_s: f64,
    /// Mean clutter per scan.
    pub clutter_rate: f64,
    /// Maximum range of the clutter region (m).
    pub max_range_m: f64,
    /// Birth existences and means.
    pub births: Vec<(f64, [f64; 5])>,
    /// Standard deviations of the birth covariance.
    pub birth_std: [f64; 5],
}

impl Default for NonlinearExample {
    fn default() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        Self {
            dt_s: 1.0,
            sigma_vel_m_s2: 5.0,
            sigma_turn_rad_s2: deg,
            sigma_bearing_rad: 2.0 * deg,
            sigma_range_m: 10.0,
            p_d: 0.98,
            p_s: 0.99,
            clutter_rate: 10.0,
            max_range_m: 2000.0,
            births: vec![
                (0.02, [-1500.0, 0.0, 250.0, 0.0, 0.0]),
                (0.02, [-250.0, 0.0, 1000.0, 0.0, 0.0]),
                (0.03, [250.0, 0.0, 750.0, 0.0, 0.0]),
                (0.03, [1000.0, 0.0, 1500.0, 0.0, 0.0]),
            ],
            birth_std: [50.0, 50.0, 50.0, 50.0, 6.0 * deg],
        }
    }
}

impl NonlinearExample {
    /// The six models.
    pub fn models(&self) -> NonlinearModels {
        let cov = SMatrix::<f64, 5, 5>::from_diagonal(&SVector::<f64, 5>::from(
            self.birth_std.map(|s| s * s),
        ));
        Models {
            motion: CoordinatedTurn {
                sigma_vel_m_s2: self.sigma_vel_m_s2,
                sigma_turn_rad_s2: self.sigma_turn_rad_s2,
            },
            measurement: RangeBearing {
                sigma_bearing_rad: self.sigma_bearing_rad,
                sigma_range_m: self.sigma_range_m,
            },
            birth: FixedBirth {
                bernoullis: self
                    .births
                    .iter()
                    .map(|(r, m)| BirthBernoulli {
                        existence: *r,
                        mixture: vec![Gaussian::new(SVector::<f64, 5>::from(*m), cov)],
                    })
                    .collect(),
            },
            survival: Constant(self.p_s),
            detection: Constant(self.p_d),
            clutter: UniformClutter {
                rate: self.clutter_rate,
                lower: [-std::f64::consts::FRAC_PI_2, 0.0],
                upper: [std::f64::consts::FRAC_PI_2, self.max_range_m],
            },
        }
    }
}
