//! IMU-propagated motion over a sweep, for deskew: slam-core's [`MotionModel`].
//!
//! From the body's navigation state at the start of the interval (attitude, position and
//! velocity in a gravity-aligned world frame, as the estimator holds it) and the IMU samples,
//! [`ImuMotion`] gives the body state and the sensor pose at any time in the interval: the
//! pre-integrated deltas up to that time (the straddling sample split, as everywhere in this
//! crate) applied with [`Delta::predict`]. The deltas at every sample time are computed once;
//! a query integrates one partial sample from the nearest earlier one.

use slam_core::{ImuBias, ImuSample, LieGroup, MotionModel, NavState, Se3, Timestamp};

use crate::error::PreintError;
use crate::interval::for_each_piece;
use crate::params::PreintegrationParams;
use crate::preintegrated::{Delta, mean_delta};
use crate::step::{BodyReadings, Mean, Scheme, body_readings, step_mean};

/// The deltas at the start of one piece of the interval and the reading held over it.
#[derive(Clone, Copy, Debug)]
struct Knot {
    t: Timestamp,
    mean: Mean,
    delta_t_s: f64,
    reading: BodyReadings,
}

/// The motion of the body (and of any sensor rigidly attached to it) over `[start, end]`
/// predicted from IMU samples. The fixed frame of [`MotionModel::fixed_from_sensor`] is the
/// world frame of the start state.
#[derive(Clone, Debug)]
pub struct ImuMotion {
    start: Timestamp,
    end: Timestamp,
    state_start: NavState,
    gravity_m_s2: slam_core::nalgebra::Vector3<f64>,
    body_from_sensor: Se3,
    knots: Vec<Knot>,
}

impl ImuMotion {
    /// Integrates `samples` over `[start, end]` with the bias estimate `bias` in `scheme`, from
    /// the body state `state_start` at `start`. The samples must cover the interval; errors name
    /// the offending sample.
    pub fn new(
        params: &PreintegrationParams,
        scheme: Scheme,
        bias: &ImuBias,
        state_start: &NavState,
        samples: &[ImuSample],
        start: Timestamp,
        end: Timestamp,
    ) -> Result<Self, PreintError> {
        let finite = |v: &slam_core::nalgebra::Vector3<f64>| v.iter().all(|x| x.is_finite());
        if !(finite(&bias.accel_m_s2) && finite(&bias.gyro_rad_s)) {
            return Err(PreintError::NonFinite { what: "the bias estimate" });
        }
        if !(state_start.rotation.matrix().iter().all(|x| x.is_finite())
            && finite(&state_start.position)
            && finite(&state_start.velocity))
        {
            return Err(PreintError::NonFinite { what: "the start state" });
        }
        let mut knots = Vec::with_capacity(samples.len().min(1 << 20));
        let mut mean = Mean::zero(scheme);
        let mut delta_t_s = 0.0;
        for_each_piece(samples, start, end, |s, dt| {
            let reading = body_readings::<false>(params, bias, &s.accel_m_s2, &s.gyro_rad_s);
            knots.push(Knot { t: s.t.max(start), mean, delta_t_s, reading });
            step_mean(&mut mean, &reading, dt);
            delta_t_s += dt;
            Ok(())
        })?;
        Ok(Self {
            start,
            end,
            state_start: *state_start,
            gravity_m_s2: *params.gravity_m_s2(),
            body_from_sensor: Se3::identity(),
            knots,
        })
    }

    /// The same motion reporting the pose of another sensor rigidly attached to the body (the
    /// LiDAR a sweep is deskewed for), mounted at `body_from_sensor`. Without it,
    /// [`MotionModel::fixed_from_sensor`] reports the body frame (the frame of the navigation
    /// state; the IMU's own mounting is `PreintegrationParams::body_from_sensor`).
    pub fn for_sensor(mut self, body_from_sensor: Se3) -> Self {
        self.body_from_sensor = body_from_sensor;
        self
    }

    /// The pre-integrated deltas from the start to `t`.
    pub fn delta_at(&self, t: Timestamp) -> Result<Delta, PreintError> {
        if t < self.start || t > self.end {
            return Err(PreintError::OutsideInterval { t, start: self.start, end: self.end });
        }
        let k = self.knots.partition_point(|knot| knot.t <= t).saturating_sub(1);
        let knot = &self.knots[k];
        let mut mean = knot.mean;
        let dt = t.seconds_since(knot.t);
        if dt > 0.0 {
            step_mean(&mut mean, &knot.reading, dt);
        }
        Ok(mean_delta(&mean, knot.delta_t_s + dt))
    }

    /// The body's navigation state at `t` (world frame).
    pub fn state_at(&self, t: Timestamp) -> Result<NavState, PreintError> {
        Ok(self.delta_at(t)?.predict(&self.state_start, &self.gravity_m_s2))
    }

    /// `world_from_sensor` at `t`: the body pose composed with the sensor's mounting
    /// ([`ImuMotion::for_sensor`]; the body itself by default).
    pub fn world_from_sensor(&self, t: Timestamp) -> Result<Se3, PreintError> {
        Ok(self.state_at(t)?.pose().compose(&self.body_from_sensor))
    }
}

/// Deskew's view: the sensor pose at a time, in the world frame of the start state.
impl MotionModel for ImuMotion {
    type Error = PreintError;
    fn interval(&self) -> (Timestamp, Timestamp) {
        (self.start, self.end)
    }
    fn fixed_from_sensor(&self, t: Timestamp) -> Result<Se3, PreintError> {
        self.world_from_sensor(t)
    }
}
