//! The models a multi-Bernoulli filter is built from (theory.md §C.1), one trait each: motion
//! `f(x'|x)`, measurement `g(z|x)`, birth (fixed or measurement-driven), survival `p_S(x)`,
//! detection `p_D(x)` (both state-dependent, so a field of view can be expressed) and clutter
//! intensity `κ(z)`. [`ModelSet`] bundles them for a filter; [`Models`] is the plain bundle.
//!
//! Ready-made models: [`LinearMotion`] (with [`LinearMotion::constant_velocity_2d`], Vo et al.'s
//! linear example), [`CoordinatedTurn`] (their nonlinear example), [`LinearMeasurement`],
//! [`RangeBearing`], [`Constant`] probabilities, [`FieldOfView`] detection, [`UniformClutter`],
//! [`FixedBirth`] and [`MeasurementDrivenBirth`].

use nalgebra::{SMatrix, SVector};
use rand::RngCore;

use crate::gaussian::{Gaussian, standard_normal};

/// State transition `x' = f(x) + v`, `v ~ N(0, Q)`, over `dt_s` seconds.
pub trait MotionModel<const NX: usize> {
    /// The mean of the transition, `f(x)`.
    fn transition(&self, x: &SVector<f64, NX>, dt_s: f64) -> SVector<f64, NX>;
    /// `∂f/∂x` at `x` (for the Kalman/extended prediction).
    fn jacobian(&self, x: &SVector<f64, NX>, dt_s: f64) -> SMatrix<f64, NX, NX>;
    /// The process-noise covariance `Q` at `x`.
    fn noise(&self, x: &SVector<f64, NX>, dt_s: f64) -> SMatrix<f64, NX, NX>;
    /// A draw from `f(·|x)` (the particle filter's proposal). The default is
    /// `f(x) + L n` with `L Lᵀ = Q` and `n` standard normal; `Q` must be positive semi-definite.
    fn sample(&self, x: &SVector<f64, NX>, dt_s: f64, rng: &mut dyn RngCore) -> SVector<f64, NX> {
        let mean = self.transition(x, dt_s);
        let l = crate::gaussian::psd_sqrt(&self.noise(x, dt_s));
        let n = SVector::<f64, NX>::from_fn(|_, _| standard_normal(rng));
        mean + l * n
    }
}

/// Measurement `z = h(x) + w`, `w ~ N(0, R)`.
pub trait MeasurementModel<const NX: usize, const NZ: usize> {
    /// The predicted measurement `h(x)`.
    fn predict(&self, x: &SVector<f64, NX>) -> SVector<f64, NZ>;
    /// `∂h/∂x` at `x`.
    fn jacobian(&self, x: &SVector<f64, NX>) -> SMatrix<f64, NZ, NX>;
    /// The measurement-noise covariance `R`.
    fn noise(&self) -> SMatrix<f64, NZ, NZ>;
    /// The innovation `z − ẑ`; override to wrap angles (bearing to `(−π, π]`).
    fn innovation(&self, z: &SVector<f64, NZ>, z_hat: &SVector<f64, NZ>) -> SVector<f64, NZ> {
        z - z_hat
    }
    /// Weighted mean of predicted measurements (the unscented transform's `ẑ`); override for
    /// angles (circular mean). `weights` sum to 1 (some may be negative).
    fn mean(&self, points: &[SVector<f64, NZ>], weights: &[f64]) -> SVector<f64, NZ> {
        points.iter().zip(weights).fold(SVector::zeros(), |acc, (p, w)| acc + p * *w)
    }
}

/// Survival probability `p_S(x)` between two steps.
pub trait SurvivalProbability<const NX: usize> {
    /// `p_S(x)` in `[0, 1]`.
    fn p_s(&self, x: &SVector<f64, NX>) -> f64;
}

/// Detection probability `p_D(x)`.
pub trait DetectionProbability<const NX: usize> {
    /// `p_D(x)` in `[0, 1]`.
    fn p_d(&self, x: &SVector<f64, NX>) -> f64;
}

/// Clutter intensity `κ(z) = λ_c c(z)` (Poisson clutter, `c` a density).
pub trait ClutterIntensity<const NZ: usize> {
    /// `κ(z)`, non-negative.
    fn intensity(&self, z: &SVector<f64, NZ>) -> f64;
}

/// A measurement of the previous scan and the probability `r_U(z)` that it belonged to a
/// track (the updated-track existence; 0 for a gated-out measurement): what a
/// measurement-driven birth model sees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AssociatedMeasurement<const NZ: usize> {
    /// The measurement.
    pub z: SVector<f64, NZ>,
    /// Its updated-track existence `r_U(z)`.
    pub r_updated: f64,
}

/// One birth Bernoulli: existence and a Gaussian mixture density (weights sum to 1).
#[derive(Clone, Debug, PartialEq)]
pub struct BirthBernoulli<const NX: usize> {
    /// Existence probability `r_Γ`.
    pub existence: f64,
    /// Density `p_Γ` as a Gaussian mixture.
    pub mixture: Vec<Gaussian<NX>>,
}

/// The birth model: the multi-Bernoulli birth appended at every prediction (theory.md §C.2).
pub trait BirthModel<const NX: usize, const NZ: usize> {
    /// The birth Bernoullis for the coming step, given the previous scan's measurements.
    fn births(&self, previous: &[AssociatedMeasurement<NZ>]) -> Vec<BirthBernoulli<NX>>;
}

/// A bundle of the six models, as a filter needs them.
pub trait ModelSet<const NX: usize, const NZ: usize> {
    /// Motion.
    type Motion: MotionModel<NX>;
    /// Measurement.
    type Measurement: MeasurementModel<NX, NZ>;
    /// Birth.
    type Birth: BirthModel<NX, NZ>;
    /// Survival probability.
    type Survival: SurvivalProbability<NX>;
    /// Detection probability.
    type Detection: DetectionProbability<NX>;
    /// Clutter intensity.
    type Clutter: ClutterIntensity<NZ>;
    /// The motion model.
    fn motion(&self) -> &Self::Motion;
    /// The measurement model.
    fn measurement(&self) -> &Self::Measurement;
    /// The birth model.
    fn birth(&self) -> &Self::Birth;
    /// The survival probability.
    fn survival(&self) -> &Self::Survival;
    /// The detection probability.
    fn detection(&self) -> &Self::Detection;
    /// The clutter intensity.
    fn clutter(&self) -> &Self::Clutter;
}

/// The plain bundle of six models.
#[derive(Clone, Debug)]
pub struct Models<Mo, Me, Bi, Ps, Pd, Cl> {
    /// Motion.
    pub motion: Mo,
    /// Measurement.
    pub measurement: Me,
    /// Birth.
    pub birth: Bi,
    /// Survival probability.
    pub survival: Ps,
    /// Detection probability.
    pub detection: Pd,
    /// Clutter intensity.
    pub clutter: Cl,
}

impl<const NX: usize, const NZ: usize, Mo, Me, Bi, Ps, Pd, Cl> ModelSet<NX, NZ>
    for Models<Mo, Me, Bi, Ps, Pd, Cl>
where
    Mo: MotionModel<NX>,
    Me: MeasurementModel<NX, NZ>,
    Bi: BirthModel<NX, NZ>,
    Ps: SurvivalProbability<NX>,
    Pd: DetectionProbability<NX>,
    Cl: ClutterIntensity<NZ>,
{
    type Motion = Mo;
    type Measurement = Me;
    type Birth = Bi;
    type Survival = Ps;
    type Detection = Pd;
    type Clutter = Cl;
    fn motion(&self) -> &Mo {
        &self.motion
    }
    fn measurement(&self) -> &Me {
        &self.measurement
    }
    fn birth(&self) -> &Bi {
        &self.birth
    }
    fn survival(&self) -> &Ps {
        &self.survival
    }
    fn detection(&self) -> &Pd {
        &self.detection
    }
    fn clutter(&self) -> &Cl {
        &self.clutter
    }
}

/// Linear-Gaussian motion `x' = F x + v`, `v ~ N(0, Q)`, for a fixed step (the `dt_s` passed
/// in is ignored: build it for the scenario's sampling interval).
#[derive(Clone, Debug, PartialEq)]
pub struct LinearMotion<const NX: usize> {
    /// Transition matrix `F`.
    pub f: SMatrix<f64, NX, NX>,
    /// Process noise `Q`.
    pub q: SMatrix<f64, NX, NX>,
}

impl LinearMotion<4> {
    /// Vo et al.'s constant-velocity model on `[p_x, v_x, p_y, v_y]` (theory.md §C.8):
    /// `F = blkdiag(A₀, A₀)`, `A₀ = [[1, T], [0, 1]]`, `Q = σ_v² B Bᵀ`, `B = blkdiag(b, b)`,
    /// `b = [T²/2, T]ᵀ` (discrete white-noise acceleration, `sigma_v_m_s2` in m/s²).
    pub fn constant_velocity_2d(dt_s: f64, sigma_v_m_s2: f64) -> Self {
        let t = dt_s;
        #[rustfmt::skip]
        let f = SMatrix::<f64, 4, 4>::new(
            1.0, t, 0.0, 0.0,
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 1.0, t,
            0.0, 0.0, 0.0, 1.0,
        );
        let b = SMatrix::<f64, 4, 2>::new(t * t / 2.0, 0.0, t, 0.0, 0.0, t * t / 2.0, 0.0, t);
        let q = b * b.transpose() * (sigma_v_m_s2 * sigma_v_m_s2);
        Self { f, q }
    }
}

impl<const NX: usize> MotionModel<NX> for LinearMotion<NX> {
    fn transition(&self, x: &SVector<f64, NX>, _dt_s: f64) -> SVector<f64, NX> {
        self.f * x
    }
    fn jacobian(&self, _x: &SVector<f64, NX>, _dt_s: f64) -> SMatrix<f64, NX, NX> {
        self.f
    }
    fn noise(&self, _x: &SVector<f64, NX>, _dt_s: f64) -> SMatrix<f64, NX, NX> {
        self.q
    }
}

/// Vo et al.'s coordinated-turn model on `[p_x, v_x, p_y, v_y, ω]` (theory.md §C.8) with
/// `Q = G diag(σ_vel², σ_vel², σ_turn²) Gᵀ`, `G = [[T²/2, 0, 0], [T, 0, 0], [0, T²/2, 0],
/// [0, T, 0], [0, 0, T]]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoordinatedTurn {
    /// Velocity noise σ_vel (m/s²).
    pub sigma_vel_m_s2: f64,
    /// Turn-rate noise σ_turn (rad/s²).
    pub sigma_turn_rad_s2: f64,
}

impl CoordinatedTurn {
    /// `sin(ωT)/ω` and `(1 − cos(ωT))/ω = 2 sin²(ωT/2)/ω` (no cancellation), by their series
    /// for `|ωT| < 10⁻³`.
    fn coefficients(omega: f64, t: f64) -> (f64, f64) {
        let a = omega * t;
        if a.abs() < 1e-3 {
            let a2 = a * a;
            (t * (1.0 - a2 / 6.0 + a2 * a2 / 120.0), t * a * (0.5 - a2 / 24.0 + a2 * a2 / 720.0))
        } else {
            (a.sin() / omega, 2.0 * (0.5 * a).sin().powi(2) / omega)
        }
    }
}

impl MotionModel<5> for CoordinatedTurn {
    fn transition(&self, x: &SVector<f64, 5>, dt_s: f64) -> SVector<f64, 5> {
        let (s, c1) = Self::coefficients(x[4], dt_s);
        let (sin, cos) = (x[4] * dt_s).sin_cos();
        SVector::<f64, 5>::new(
            x[0] + s * x[1] - c1 * x[3],
            cos * x[1] - sin * x[3],
            x[2] + c1 * x[1] + s * x[3],
            sin * x[1] + cos * x[3],
            x[4],
        )
    }
    fn jacobian(&self, x: &SVector<f64, 5>, dt_s: f64) -> SMatrix<f64, 5, 5> {
        let (t, w) = (dt_s, x[4]);
        let (s, c1) = Self::coefficients(w, t);
        let (sin, cos) = (w * t).sin_cos();
        // d s/dω and d c1/dω (series near 0).
        let a = w * t;
        let (ds, dc1) = if a.abs() < 1e-2 {
            let a2 = a * a;
            (t * t * a * (-1.0 / 3.0 + a2 / 30.0), t * t * (0.5 - a2 / 8.0 + a2 * a2 / 144.0))
        } else {
            let one_minus_cos = 2.0 * (0.5 * a).sin().powi(2);
            ((t * cos * w - sin) / (w * w), (t * sin * w - one_minus_cos) / (w * w))
        };
        let mut j = SMatrix::<f64, 5, 5>::zeros();
        j[(0, 0)] = 1.0;
        j[(0, 1)] = s;
        j[(0, 3)] = -c1;
        j[(0, 4)] = ds * x[1] - dc1 * x[3];
        j[(1, 1)] = cos;
        j[(1, 3)] = -sin;
        j[(1, 4)] = -t * sin * x[1] - t * cos * x[3];
        j[(2, 1)] = c1;
        j[(2, 2)] = 1.0;
        j[(2, 3)] = s;
        j[(2, 4)] = dc1 * x[1] + ds * x[3];
        j[(3, 1)] = sin;
        j[(3, 3)] = cos;
        j[(3, 4)] = t * cos * x[1] - t * sin * x[3];
        j[(4, 4)] = 1.0;
        j
    }
    fn noise(&self, _x: &SVector<f64, 5>, dt_s: f64) -> SMatrix<f64, 5, 5> {
        let t = dt_s;
        let mut g = SMatrix::<f64, 5, 3>::zeros();
        g[(0, 0)] = t * t / 2.0;
        g[(1, 0)] = t;
        g[(2, 1)] = t * t / 2.0;
        g[(3, 1)] = t;
        g[(4, 2)] = t;
        let d = SMatrix::<f64, 3, 3>::from_diagonal(&nalgebra::Vector3::new(
            self.sigma_vel_m_s2.powi(2),
            self.sigma_vel_m_s2.powi(2),
            self.sigma_turn_rad_s2.powi(2),
        ));
        g * d * g.transpose()
    }
}

/// Linear-Gaussian measurement `z = H x + w`, `w ~ N(0, R)`.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearMeasurement<const NX: usize, const NZ: usize> {
    /// Observation matrix `H`.
    pub h: SMatrix<f64, NZ, NX>,
    /// Measurement noise `R`.
    pub r: SMatrix<f64, NZ, NZ>,
}

impl LinearMeasurement<4, 2> {
    /// Position `(p_x, p_y)` of a `[p_x, v_x, p_y, v_y]` state with isotropic noise `sigma_m`.
    pub fn position_2d(sigma_m: f64) -> Self {
        let h = SMatrix::<f64, 2, 4>::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        Self { h, r: SMatrix::<f64, 2, 2>::identity() * (sigma_m * sigma_m) }
    }
}

impl<const NX: usize, const NZ: usize> MeasurementModel<NX, NZ> for LinearMeasurement<NX, NZ> {
    fn predict(&self, x: &SVector<f64, NX>) -> SVector<f64, NZ> {
        self.h * x
    }
    fn jacobian(&self, _x: &SVector<f64, NX>) -> SMatrix<f64, NZ, NX> {
        self.h
    }
    fn noise(&self) -> SMatrix<f64, NZ, NZ> {
        self.r
    }
}

/// Wraps an angle to `(−π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI { w - std::f64::consts::TAU } else { w }
}

/// Vo et al.'s nonlinear sensor at the origin: `z = [atan2(p_x, p_y), √(p_x² + p_y²)]` —
/// **bearing first, measured from the y axis** (theory.md §C.8) — on a state whose positions
/// are components 0 and 2 (`[p_x, v_x, p_y, v_y, ω]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeBearing {
    /// Bearing noise σ (rad).
    pub sigma_bearing_rad: f64,
    /// Range noise σ (m).
    pub sigma_range_m: f64,
}

impl<const NX: usize> MeasurementModel<NX, 2> for RangeBearing {
    fn predict(&self, x: &SVector<f64, NX>) -> SVector<f64, 2> {
        SVector::<f64, 2>::new(x[0].atan2(x[2]), x[0].hypot(x[2]))
    }
    fn jacobian(&self, x: &SVector<f64, NX>) -> SMatrix<f64, 2, NX> {
        let (px, py) = (x[0], x[2]);
        let r2 = (px * px + py * py).max(1e-12);
        let r = r2.sqrt();
        let mut j = SMatrix::<f64, 2, NX>::zeros();
        j[(0, 0)] = py / r2;
        j[(0, 2)] = -px / r2;
        j[(1, 0)] = px / r;
        j[(1, 2)] = py / r;
        j
    }
    fn noise(&self) -> SMatrix<f64, 2, 2> {
        SMatrix::<f64, 2, 2>::new(
            self.sigma_bearing_rad.powi(2),
            0.0,
            0.0,
            self.sigma_range_m.powi(2),
        )
    }
    fn innovation(&self, z: &SVector<f64, 2>, z_hat: &SVector<f64, 2>) -> SVector<f64, 2> {
        SVector::<f64, 2>::new(wrap_angle(z[0] - z_hat[0]), z[1] - z_hat[1])
    }
    fn mean(&self, points: &[SVector<f64, 2>], weights: &[f64]) -> SVector<f64, 2> {
        let (mut s, mut c, mut r) = (0.0, 0.0, 0.0);
        for (p, w) in points.iter().zip(weights) {
            s += w * p[0].sin();
            c += w * p[0].cos();
            r += w * p[1];
        }
        SVector::<f64, 2>::new(s.atan2(c), r)
    }
}

/// A constant probability (survival or detection).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Constant(pub f64);

impl<const NX: usize> SurvivalProbability<NX> for Constant {
    fn p_s(&self, _x: &SVector<f64, NX>) -> f64 {
        self.0
    }
}

impl<const NX: usize> DetectionProbability<NX> for Constant {
    fn p_d(&self, _x: &SVector<f64, NX>) -> f64 {
        self.0
    }
}

/// Detection inside a sensor's field of view: `p_D` when the position (components 0 and 2)
/// lies within `max_range_m` of `origin` and within `half_angle_rad` of the heading
/// (`heading_rad`, from the x axis), 0 elsewhere. Unseen tracks keep their existence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FieldOfView {
    /// Detection probability inside the field of view.
    pub p_d: f64,
    /// Sensor position `(x, y)`.
    pub origin: [f64; 2],
    /// Heading of the view axis (rad, from the x axis).
    pub heading_rad: f64,
    /// Half the opening angle (rad).
    pub half_angle_rad: f64,
    /// Maximum range (m).
    pub max_range_m: f64,
}

impl<const NX: usize> DetectionProbability<NX> for FieldOfView {
    fn p_d(&self, x: &SVector<f64, NX>) -> f64 {
        let (dx, dy) = (x[0] - self.origin[0], x[2] - self.origin[1]);
        let inside = dx.hypot(dy) <= self.max_range_m
            && wrap_angle(dy.atan2(dx) - self.heading_rad).abs() <= self.half_angle_rad;
        if inside { self.p_d } else { 0.0 }
    }
}

/// Poisson clutter of mean `rate` per scan, uniform over an axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UniformClutter<const NZ: usize> {
    /// Mean number of clutter measurements per scan `λ_c`.
    pub rate: f64,
    /// Lower corner of the box.
    pub lower: [f64; NZ],
    /// Upper corner of the box.
    pub upper: [f64; NZ],
}

impl<const NZ: usize> UniformClutter<NZ> {
    /// The box's volume.
    pub fn volume(&self) -> f64 {
        self.lower.iter().zip(&self.upper).map(|(l, u)| u - l).product()
    }
}

impl<const NZ: usize> ClutterIntensity<NZ> for UniformClutter<NZ> {
    fn intensity(&self, z: &SVector<f64, NZ>) -> f64 {
        let inside = (0..NZ).all(|k| z[k] >= self.lower[k] && z[k] <= self.upper[k]);
        if inside { self.rate / self.volume() } else { 0.0 }
    }
}

/// A fixed multi-Bernoulli birth, the same at every step (Vo et al.'s examples).
#[derive(Clone, Debug, PartialEq)]
pub struct FixedBirth<const NX: usize> {
    /// The birth Bernoullis.
    pub bernoullis: Vec<BirthBernoulli<NX>>,
}

impl<const NX: usize, const NZ: usize> BirthModel<NX, NZ> for FixedBirth<NX> {
    fn births(&self, _previous: &[AssociatedMeasurement<NZ>]) -> Vec<BirthBernoulli<NX>> {
        self.bernoullis.clone()
    }
}

/// Measurement-driven (adaptive) birth: one Bernoulli per measurement of the previous scan,
/// with existence `r_B(z) = min(r_max, λ_B (1 − r_U(z)) / Σ_ξ (1 − r_U(ξ)))` (the LMB paper's
/// rule, theory.md §C.10), so measurements explained by existing tracks hardly give births, and
/// density `N(m(z), P(z))` from `inverse` (the inverse measurement with its covariance).
#[derive(Clone, Debug)]
pub struct MeasurementDrivenBirth<F> {
    /// Expected number of births per scan `λ_B`.
    pub rate: f64,
    /// Cap `r_max` on a birth existence.
    pub max_existence: f64,
    /// `z ↦ (m, P)`, the birth density for a measurement.
    pub inverse: F,
}

impl<const NX: usize, const NZ: usize, F> BirthModel<NX, NZ> for MeasurementDrivenBirth<F>
where
    F: Fn(&SVector<f64, NZ>) -> Gaussian<NX>,
{
    fn births(&self, previous: &[AssociatedMeasurement<NZ>]) -> Vec<BirthBernoulli<NX>> {
        let total: f64 = previous.iter().map(|a| (1.0 - a.r_updated).max(0.0)).sum();
        if total <= 0.0 {
            return Vec::new();
        }
        previous
            .iter()
            .map(|a| {
                let r = (self.rate * (1.0 - a.r_updated).max(0.0) / total).min(self.max_existence);
                let mut g = (self.inverse)(&a.z);
                g.weight = 1.0;
                BirthBernoulli { existence: r, mixture: vec![g] }
            })
            .filter(|b| b.existence > 0.0)
            .collect()
    }
}
