//! The IMU in the pipeline (variants with IMU pre-integration): the sample buffer, a navigation
//! state and a bias per keyframe in the factor graph, and the IMU-propagated motion that deskews
//! the sweeps and guesses the motion between scans.
//!
//! **Per keyframe `j`** (planar pose `X_j`, the sensor's in the map frame): the state
//! `v{j}` is the *base's* attitude, position and velocity in the map frame lifted to 3-D (z up,
//! gravity along `−z`), `b{j}` the IMU bias. A tie factor holds the state's pose at
//! `L(X_j) · S⁻¹` (`S = base_from_sensor`; its roll, pitch and height within the plane's
//! sigmas); the IMU stage's factor links `(v{j−1}, b{j−1})` to `(v{j}, b{j})` over the samples
//! between the keyframes' stamps, pre-integrated with `b{j−1}`'s estimate; a body-velocity
//! factor holds the base's sideways and vertical velocity near zero (a wheeled base does not
//! slide). The initial value of `v{j}` is the tie's pose with the IMU's predicted velocity,
//! `b{j}` starts at `b{j−1}`.
//!
//! **Initialisation.** The first keyframe whose stamp the samples cover gets the first state:
//! the tie's pose, zero velocity with a prior of `initial_velocity_sigma_m_s` (a static start,
//! or a moving one that the IMU factors and the ties correct within a few keyframes; tested on
//! the simulator, which starts moving), and a zero-mean bias prior of the configured sigmas.
//!
//! **After each optimisation** the latest keyframe's state and bias are read back; the next
//! sweeps are deskewed with the IMU propagated from them (the body poses at every sample,
//! composed with the sensor's mounting), and the motion guess between two scans is the
//! propagated relative pose (its yaw with the wheel odometry's translation when both exist).

use slam_core::{
    FactorGraph, ImuBias, ImuFactorKeys, ImuSample, InertialFactors, Key, LieGroup, NavState,
    NoiseModel, Se2, Se3, So3, StampedPose, Timestamp, Values,
};

use crate::config::InertialSettings;
use crate::error::PipelineError;
use crate::graph::{PoseGraphFactors, keyframe_key};

/// The key of keyframe `id`'s navigation state.
pub fn nav_key(id: u64) -> Key<NavState> {
    Key::new(b'v', id as u32)
}

/// The key of keyframe `id`'s IMU bias.
pub fn bias_key(id: u64) -> Key<ImuBias> {
    Key::new(b'b', id as u32)
}

/// A planar pose lifted to SE(3).
pub(crate) fn lifted(p: &Se2) -> Se3 {
    let t = p.translation();
    Se3::new(
        So3::exp(&slam_core::nalgebra::Vector3::new(0.0, 0.0, p.angle_rad())),
        slam_core::nalgebra::Vector3::new(t.x, t.y, 0.0),
    )
}

/// The latest keyframe with a state, and its estimate.
#[derive(Clone, Copy, Debug)]
struct Anchor {
    id: u64,
    stamp: Timestamp,
    state: NavState,
    bias: ImuBias,
}

/// The IMU's part of the pipeline ([module docs](self)).
#[derive(Debug)]
pub(crate) struct Inertial {
    settings: InertialSettings,
    /// Samples from the last one at or before the latest anchor's stamp on.
    samples: Vec<ImuSample>,
    /// Where the kept samples start in `samples` (older ones are dropped in batches).
    first: usize,
    n_samples: usize,
    anchor: Option<Anchor>,
    /// Keyframes that have a state, with their stamps, in id order.
    with_state: Vec<(u64, Timestamp)>,
    propagated: Vec<StampedPose<Se3>>,
}

/// What the run's IMU did, for the output.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct InertialOutput {
    /// Samples received.
    pub samples: usize,
    /// Per keyframe with a state, its stamp, the estimated bias and the estimated state (map
    /// frame), in id order.
    pub keyframes: Vec<(u64, Timestamp, ImuBias, NavState)>,
}

impl Inertial {
    pub(crate) fn new(settings: InertialSettings) -> Self {
        Self {
            settings,
            samples: Vec::new(),
            first: 0,
            n_samples: 0,
            anchor: None,
            with_state: Vec::new(),
            propagated: Vec::new(),
        }
    }

    pub(crate) fn max_wait_s(&self) -> f64 {
        self.settings.max_imu_wait_s
    }

    /// The latest sample's time.
    pub(crate) fn latest(&self) -> Option<Timestamp> {
        self.samples.last().map(|s| s.t)
    }

    fn kept(&self) -> &[ImuSample] {
        &self.samples[self.first..]
    }

    /// Appends a sample (finite, after the previous one; the error names the event).
    pub(crate) fn push(&mut self, index: usize, sample: ImuSample) -> Result<(), PipelineError> {
        if !(sample.accel_m_s2.iter().chain(sample.gyro_rad_s.iter()).all(|v| v.is_finite())) {
            return Err(PipelineError::BadEvent {
                index,
                stamp: sample.t,
                what: format!(
                    "non-finite IMU sample: accel {:?} m/s², gyro {:?} rad/s",
                    sample.accel_m_s2, sample.gyro_rad_s
                ),
            });
        }
        if let Some(prev) = self.latest()
            && sample.t <= prev
        {
            return Err(PipelineError::BadEvent {
                index,
                stamp: sample.t,
                what: format!("IMU sample at {} does not come after the one at {prev}", sample.t),
            });
        }
        self.samples.push(sample);
        self.n_samples += 1;
        Ok(())
    }

    /// Drops the samples no interval from `t` on needs (keeps the last one at or before it).
    fn forget_before(&mut self, t: Timestamp) {
        let kept = self.kept();
        let keep_from = kept.partition_point(|s| s.t <= t).saturating_sub(1);
        self.first += keep_from;
        if self.first > 4096 && self.first * 2 > self.samples.len() {
            self.samples.drain(..self.first);
            self.first = 0;
        }
    }

    /// Whether the kept samples cover `[a, b]`.
    fn covers(&self, a: Timestamp, b: Timestamp) -> bool {
        let kept = self.kept();
        kept.first().is_some_and(|s| s.t <= a) && kept.last().is_some_and(|s| s.t >= b)
    }

    /// Gives keyframe `id` (pose `world_from_sensor` at `stamp`) its state and bias, with the
    /// tie, the IMU factor from the previous keyframe with a state, or the first state's priors.
    /// Returns whether it has a state (not before the samples cover a keyframe's stamp).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn add_keyframe<F: PoseGraphFactors, I: InertialFactors>(
        &mut self,
        id: u64,
        stamp: Timestamp,
        world_from_sensor: &Se2,
        sensor_from_body: &Se3,
        factors: &F,
        imu: &mut I,
        graph: &mut FactorGraph,
        values: &mut Values,
    ) -> Result<bool, PipelineError> {
        let fail = |stage: &'static str| {
            move |e: Box<dyn std::error::Error + Send + Sync>| PipelineError::Stage {
                stage,
                stamp,
                source: e,
            }
        };
        let noise = |sigmas: &[f64]| {
            NoiseModel::from_sigmas(sigmas).map_err(|source| PipelineError::Information {
                what: "IMU prior or tie",
                from: id,
                to: id,
                source,
            })
        };
        let pose = lifted(world_from_sensor).compose(sensor_from_body);
        let (velocity, bias, imu_factor) = match self.anchor {
            None => {
                if !self.covers(stamp, stamp) {
                    // no sample at or before this keyframe yet
                    self.forget_before(stamp);
                    return Ok(false);
                }
                (slam_core::nalgebra::Vector3::zeros(), ImuBias::zero(), None)
            }
            Some(a) => {
                if !self.covers(a.stamp, stamp) {
                    return Err(PipelineError::Stage {
                        stage: "IMU pre-integration",
                        stamp,
                        source: format!(
                            "the IMU samples do not cover the keyframe interval [{}, {stamp}]",
                            a.stamp
                        )
                        .into(),
                    });
                }
                let keys = ImuFactorKeys {
                    nav_i: nav_key(a.id),
                    nav_j: nav_key(id),
                    bias_i: bias_key(a.id),
                    bias_j: bias_key(id),
                };
                let (factor, predicted) = imu
                    .between(self.kept(), a.stamp, stamp, &a.state, &a.bias, keys)
                    .map_err(|e| fail("IMU pre-integration")(Box::new(e)))?;
                (predicted.velocity, a.bias, Some(factor))
            }
        };
        let state = NavState::new(*pose.rotation(), *pose.translation(), velocity);
        values.insert(nav_key(id), state)?;
        values.insert(bias_key(id), bias)?;
        let stage = |e: F::Error| fail("IMU factor construction")(Box::new(e));
        graph.add_boxed(
            factors
                .planar_tie(
                    keyframe_key(id),
                    nav_key(id),
                    *sensor_from_body,
                    noise(&self.settings.tie_sigmas)?,
                )
                .map_err(stage)?,
        );
        // the base does not slide (its forward speed is left to the IMU and the laser: the
        // wheel odometry's scale error and slips made it worse, 0.0097 -> 0.082 m on
        // sim:office 30 s)
        let [lateral, vertical] = self.settings.nonholonomic_sigmas_m_s;
        let measured = slam_core::nalgebra::Vector3::zeros();
        graph.add_boxed(
            factors
                .body_velocity(nav_key(id), measured, noise(&[1e3, lateral, vertical])?)
                .map_err(stage)?,
        );
        match imu_factor {
            Some(f) => {
                graph.add_boxed(f);
            }
            None => {
                let s = &self.settings;
                let v = s.initial_velocity_sigma_m_s;
                // attitude and position are the tie's; the velocity starts at rest
                let nav = noise(&[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, v, v, v])?;
                graph.add_boxed(factors.nav_prior(nav_key(id), state, nav).map_err(stage)?);
                let (a, g) = (s.initial_accel_bias_sigma_m_s2, s.initial_gyro_bias_sigma_rad_s);
                let b = noise(&[a, a, a, g, g, g])?;
                graph.add_boxed(factors.bias_prior(bias_key(id), bias, b).map_err(stage)?);
            }
        }
        self.anchor = Some(Anchor { id, stamp, state, bias });
        self.with_state.push((id, stamp));
        self.forget_before(stamp);
        Ok(true)
    }

    /// Reads the latest keyframe's state and bias back from optimised `values`.
    pub(crate) fn refresh(&mut self, values: &Values) -> Result<(), PipelineError> {
        if let Some(a) = &mut self.anchor {
            a.state = *values.get(nav_key(a.id))?;
            a.bias = *values.get(bias_key(a.id))?;
        }
        Ok(())
    }

    /// The base's poses propagated from the latest keyframe's estimate to `end`, composed with
    /// `body_from_sensor`: sensor poses at the anchor, every sample and `end`, in the map frame.
    /// `None` before the first state, when `end` precedes the anchor or the samples do not reach
    /// `end`.
    pub(crate) fn sensor_poses<I: InertialFactors>(
        &mut self,
        imu: &mut I,
        end: Timestamp,
        body_from_sensor: &Se3,
        out: &mut Vec<StampedPose<Se3>>,
    ) -> Result<bool, PipelineError> {
        let Some(a) = self.anchor else { return Ok(false) };
        if end <= a.stamp || !self.covers(a.stamp, end) {
            return Ok(false);
        }
        let mut propagated = std::mem::take(&mut self.propagated);
        let result = imu.propagate(self.kept(), a.stamp, end, &a.state, &a.bias, &mut propagated);
        let result = result.map_err(|e| PipelineError::Stage {
            stage: "IMU propagation",
            stamp: end,
            source: Box::new(e),
        });
        out.clear();
        out.extend(
            propagated
                .iter()
                .map(|k| StampedPose { t: k.t, pose: k.pose.compose(body_from_sensor) }),
        );
        self.propagated = propagated;
        result.map(|()| true)
    }

    /// The output: the final estimates of every keyframe with a state.
    pub(crate) fn output(&self, values: &Values) -> Result<InertialOutput, PipelineError> {
        let mut keyframes = Vec::with_capacity(self.with_state.len());
        for &(id, stamp) in &self.with_state {
            keyframes.push((id, stamp, *values.get(bias_key(id))?, *values.get(nav_key(id))?));
        }
        Ok(InertialOutput { samples: self.n_samples, keyframes })
    }
}

/// The pose at `t` on `knots` (geodesic between the two around it); `None` outside them.
pub(crate) fn pose_on(knots: &[StampedPose<Se3>], t: Timestamp) -> Option<Se3> {
    let i = knots.partition_point(|k| k.t < t);
    let b = knots.get(i)?;
    if b.t == t {
        return Some(b.pose);
    }
    let a = knots.get(i.checked_sub(1)?)?;
    Some(a.pose.interpolate(&b.pose, t.seconds_since(a.t) / b.t.seconds_since(a.t)))
}
