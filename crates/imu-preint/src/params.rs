//! Pre-integration parameters as GTSAM's `PreintegrationParams` and
//! `PreintegrationCombinedParams` hold them: gravity, continuous-time noise densities, the
//! optional body-from-sensor pose, and the IMU factor's error chart.
//!
//! There are **no silent defaults**: GTSAM's default covariances are `I₃`, which is wrong for
//! every real IMU, so every density has to be given. The only defaults are GTSAM 4.3's error
//! chart ([`ErrorMode::Logmap`]) and no body-from-sensor pose (the IMU frame is the body frame).

use nalgebra::{Matrix3, Vector3};
use slam_core::{LieGroup, Se3};

use crate::error::PreintError;

/// The chart of the IMU factor's navigation error (GTSAM 4.3's `ImuFactorErrorMode`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ErrorMode {
    /// `e = Log_SE₂(3)(X_j⁻¹ X̂_j)`: GTSAM 4.3's default for fresh parameters.
    #[default]
    Logmap,
    /// `e = [Log(R_jᵀ R̂_j); R_jᵀ(p̂_j − p_j); R_jᵀ(v̂_j − v_j)]` (`NavState::localCoordinates`):
    /// GTSAM ≤ 4.2, and 4.3's `ComponentWise` and `Legacy` modes for the tangent and manifold
    /// schemes.
    ComponentWise,
}

/// Gravity, noise densities, sensor pose and error chart of a pre-integration.
///
/// Covariances are **continuous-time power spectral densities**: for a noise density `σ`
/// (accelerometer m/s²/√Hz, gyroscope rad/s/√Hz, integration m/s/√Hz) pass `σ² I₃`; over a
/// sample of length `dt` the discrete covariance is `Σ/dt` for the readings and `Σ_int dt` for
/// the integration noise added to the position block (theory.md §A.1, §A.10).
#[derive(Clone, Debug, PartialEq)]
pub struct PreintegrationParams {
    gravity_m_s2: Vector3<f64>,
    accel_covariance: Matrix3<f64>,
    gyro_covariance: Matrix3<f64>,
    integration_covariance: Matrix3<f64>,
    body_from_sensor: Option<Se3>,
    error_mode: ErrorMode,
    pub(crate) accel_isotropic: Option<f64>,
    pub(crate) gyro_isotropic: Option<f64>,
    pub(crate) integration_isotropic: Option<f64>,
}

/// `Some(s)` when `m == s I` exactly.
fn isotropic(m: &Matrix3<f64>) -> Option<f64> {
    let s = m[(0, 0)];
    let is = (0..3).all(|r| (0..3).all(|c| m[(r, c)] == if r == c { s } else { 0.0 }));
    is.then_some(s)
}

/// Checks that `m` is finite, symmetric to round-off and positive semi-definite.
pub(crate) fn check_covariance(name: &'static str, m: &Matrix3<f64>) -> Result<(), PreintError> {
    let bad = |reason: String| PreintError::BadCovariance { name, reason };
    if let Some(v) = m.iter().find(|v| !v.is_finite()) {
        return Err(bad(format!("entry {v} is not finite")));
    }
    let scale = m.amax();
    for r in 0..3 {
        for c in r + 1..3 {
            if (m[(r, c)] - m[(c, r)]).abs() > 1e-12 * scale {
                return Err(bad(format!(
                    "({r}, {c}) = {} but ({c}, {r}) = {}",
                    m[(r, c)],
                    m[(c, r)]
                )));
            }
        }
    }
    let min_eigenvalue = m.symmetric_eigenvalues().min();
    if min_eigenvalue < -1e-12 * scale {
        return Err(bad(format!("its smallest eigenvalue is {min_eigenvalue:e}")));
    }
    Ok(())
}

/// `σ² I₃` after checking that `σ` is finite and non-negative.
pub(crate) fn sigma_squared_identity(
    name: &'static str,
    sigma: f64,
) -> Result<Matrix3<f64>, PreintError> {
    if !(sigma.is_finite() && sigma >= 0.0) {
        return Err(PreintError::BadParameter {
            name,
            value: sigma,
            requirement: "a finite, non-negative noise density",
        });
    }
    Ok(Matrix3::identity() * (sigma * sigma))
}

impl PreintegrationParams {
    /// From the gravity vector in the world frame (GTSAM's `n_gravity`, e.g. `(0, 0, −9.81)`
    /// for a Z-up world) and the three continuous-time covariances. Errors on a non-finite
    /// gravity or a covariance that is not finite, symmetric and positive semi-definite.
    pub fn new(
        gravity_m_s2: Vector3<f64>,
        accel_covariance: Matrix3<f64>,
        gyro_covariance: Matrix3<f64>,
        integration_covariance: Matrix3<f64>,
    ) -> Result<Self, PreintError> {
        if gravity_m_s2.iter().any(|g| !g.is_finite()) {
            return Err(PreintError::NonFinite { what: "the gravity vector" });
        }
        check_covariance("accelerometer covariance", &accel_covariance)?;
        check_covariance("gyroscope covariance", &gyro_covariance)?;
        check_covariance("integration covariance", &integration_covariance)?;
        Ok(Self {
            gravity_m_s2,
            accel_isotropic: isotropic(&accel_covariance),
            gyro_isotropic: isotropic(&gyro_covariance),
            integration_isotropic: isotropic(&integration_covariance),
            accel_covariance,
            gyro_covariance,
            integration_covariance,
            body_from_sensor: None,
            error_mode: ErrorMode::Logmap,
        })
    }

    /// A Z-up world (GTSAM's `MakeSharedU(g)`: gravity `(0, 0, −g)`) with isotropic noise
    /// densities: accelerometer `accel_sigma` (m/s²/√Hz), gyroscope `gyro_sigma` (rad/s/√Hz),
    /// integration `integration_sigma` (m/s/√Hz; 0 is allowed). `g` is usually 9.81.
    pub fn z_up(
        g_m_s2: f64,
        accel_sigma: f64,
        gyro_sigma: f64,
        integration_sigma: f64,
    ) -> Result<Self, PreintError> {
        Self::from_sigmas(
            Vector3::new(0.0, 0.0, -g_m_s2),
            accel_sigma,
            gyro_sigma,
            integration_sigma,
        )
    }

    /// A Z-down world (GTSAM's `MakeSharedD(g)`: gravity `(0, 0, +g)`, NED).
    pub fn z_down(
        g_m_s2: f64,
        accel_sigma: f64,
        gyro_sigma: f64,
        integration_sigma: f64,
    ) -> Result<Self, PreintError> {
        Self::from_sigmas(
            Vector3::new(0.0, 0.0, g_m_s2),
            accel_sigma,
            gyro_sigma,
            integration_sigma,
        )
    }

    /// Any gravity vector with isotropic noise densities.
    pub fn from_sigmas(
        gravity_m_s2: Vector3<f64>,
        accel_sigma: f64,
        gyro_sigma: f64,
        integration_sigma: f64,
    ) -> Result<Self, PreintError> {
        Self::new(
            gravity_m_s2,
            sigma_squared_identity("accelerometer noise density", accel_sigma)?,
            sigma_squared_identity("gyroscope noise density", gyro_sigma)?,
            sigma_squared_identity("integration noise density", integration_sigma)?,
        )
    }

    /// The same parameters with the IMU mounted at `body_from_sensor` (GTSAM's
    /// `body_P_sensor`): readings are rotated into the body frame, and with a lever arm the
    /// centripetal acceleration `ω × (ω × t)` is subtracted (no angular-acceleration term, as
    /// GTSAM). Pre-integration, predictions and the factor are then about the body frame.
    pub fn with_body_from_sensor(mut self, body_from_sensor: Se3) -> Result<Self, PreintError> {
        let finite = body_from_sensor.rotation().matrix().iter().all(|v| v.is_finite())
            && body_from_sensor.translation().iter().all(|v| v.is_finite());
        if !finite {
            return Err(PreintError::NonFinite { what: "body_from_sensor" });
        }
        self.body_from_sensor =
            if body_from_sensor == Se3::identity() { None } else { Some(body_from_sensor) };
        Ok(self)
    }

    /// The same parameters with another error chart for the IMU factor.
    pub fn with_error_mode(mut self, error_mode: ErrorMode) -> Self {
        self.error_mode = error_mode;
        self
    }

    /// Gravity in the world frame (m/s²).
    pub fn gravity_m_s2(&self) -> &Vector3<f64> {
        &self.gravity_m_s2
    }
    /// Accelerometer noise density covariance ((m/s²)²/Hz).
    pub fn accel_covariance(&self) -> &Matrix3<f64> {
        &self.accel_covariance
    }
    /// Gyroscope noise density covariance ((rad/s)²/Hz).
    pub fn gyro_covariance(&self) -> &Matrix3<f64> {
        &self.gyro_covariance
    }
    /// Integration noise covariance ((m/s)²/Hz), added as `Σ_int dt` to the position block.
    pub fn integration_covariance(&self) -> &Matrix3<f64> {
        &self.integration_covariance
    }
    /// The IMU's pose in the body frame, if it is not the identity.
    pub fn body_from_sensor(&self) -> Option<&Se3> {
        self.body_from_sensor.as_ref()
    }
    /// The IMU factor's error chart.
    pub fn error_mode(&self) -> ErrorMode {
        self.error_mode
    }
    /// No sensor pose and every density isotropic: the common case, for which the per-sample
    /// step is compiled without a branch on the configuration (`step::step_full`).
    pub(crate) fn is_simple(&self) -> bool {
        self.body_from_sensor.is_none()
            && self.accel_isotropic.is_some()
            && self.gyro_isotropic.is_some()
            && self.integration_isotropic.is_some()
    }
}

/// [`PreintegrationParams`] plus the bias random walk of the combined form (GTSAM's
/// `PreintegrationCombinedParams`): `Cov(b_j − b_i) = Σ_b Δt_ij`.
#[derive(Clone, Debug, PartialEq)]
pub struct CombinedParams {
    imu: PreintegrationParams,
    bias_acc_covariance: Matrix3<f64>,
    bias_gyro_covariance: Matrix3<f64>,
}

impl CombinedParams {
    /// From the IMU parameters and the continuous-time random-walk covariances of the
    /// accelerometer bias ((m/s³)²/Hz) and the gyroscope bias ((rad/s²)²/Hz).
    pub fn new(
        imu: PreintegrationParams,
        bias_acc_covariance: Matrix3<f64>,
        bias_gyro_covariance: Matrix3<f64>,
    ) -> Result<Self, PreintError> {
        check_covariance("accelerometer bias random-walk covariance", &bias_acc_covariance)?;
        check_covariance("gyroscope bias random-walk covariance", &bias_gyro_covariance)?;
        Ok(Self { imu, bias_acc_covariance, bias_gyro_covariance })
    }

    /// Isotropic random walks with densities `bias_acc_sigma` (m/s³/√Hz) and `bias_gyro_sigma`
    /// (rad/s²/√Hz).
    pub fn from_sigmas(
        imu: PreintegrationParams,
        bias_acc_sigma: f64,
        bias_gyro_sigma: f64,
    ) -> Result<Self, PreintError> {
        Self::new(
            imu,
            sigma_squared_identity("accelerometer bias random-walk density", bias_acc_sigma)?,
            sigma_squared_identity("gyroscope bias random-walk density", bias_gyro_sigma)?,
        )
    }

    /// The IMU parameters.
    pub fn imu(&self) -> &PreintegrationParams {
        &self.imu
    }
    /// Accelerometer bias random-walk covariance.
    pub fn bias_acc_covariance(&self) -> &Matrix3<f64> {
        &self.bias_acc_covariance
    }
    /// Gyroscope bias random-walk covariance.
    pub fn bias_gyro_covariance(&self) -> &Matrix3<f64> {
        &self.bias_gyro_covariance
    }
}
