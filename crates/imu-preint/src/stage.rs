//! slam-core's [`InertialFactors`] stage: the combined IMU factor between keyframes and the
//! IMU-propagated body poses over a sweep, as a pipeline asks for them.

use slam_core::{
    Factor, ImuBias, ImuFactorKeys, ImuSample, InertialFactors, NavState, StampedPose, Timestamp,
};

use crate::combined::PreintegratedCombinedImu;
use crate::error::PreintError;
use crate::factor::CombinedImuFactor;
use crate::motion::ImuMotion;
use crate::params::CombinedParams;
use crate::step::Scheme;

/// [`InertialFactors`] with this crate's [`PreintegratedCombinedImu`] and
/// [`CombinedImuFactor`] (GTSAM's `CombinedImuFactor`) between keyframes, and [`ImuMotion`] for
/// the poses over a sweep.
#[derive(Clone, Debug)]
pub struct CombinedImuStage {
    params: CombinedParams,
    scheme: Scheme,
}

impl CombinedImuStage {
    /// The stage integrating with `params` in `scheme`.
    pub fn new(params: CombinedParams, scheme: Scheme) -> Self {
        Self { params, scheme }
    }
    /// The parameters.
    pub fn params(&self) -> &CombinedParams {
        &self.params
    }
    /// The scheme.
    pub fn scheme(&self) -> Scheme {
        self.scheme
    }
}

impl InertialFactors for CombinedImuStage {
    type Error = PreintError;
    fn between(
        &mut self,
        samples: &[ImuSample],
        start: Timestamp,
        end: Timestamp,
        state_i: &NavState,
        bias_i: &ImuBias,
        keys: ImuFactorKeys,
    ) -> Result<(Box<dyn Factor>, NavState), PreintError> {
        let mut pim = PreintegratedCombinedImu::new(self.params.clone(), self.scheme, *bias_i)?;
        pim.integrate_interval(samples, start, end)?;
        let predicted = pim.predict(state_i, bias_i);
        let factor =
            CombinedImuFactor::new(keys.nav_i, keys.nav_j, keys.bias_i, keys.bias_j, &pim)?;
        Ok((Box::new(factor), predicted))
    }
    fn propagate(
        &mut self,
        samples: &[ImuSample],
        start: Timestamp,
        end: Timestamp,
        state: &NavState,
        bias: &ImuBias,
        out: &mut Vec<StampedPose<slam_core::Se3>>,
    ) -> Result<(), PreintError> {
        out.clear();
        let motion =
            ImuMotion::new(self.params.imu(), self.scheme, bias, state, samples, start, end)?;
        let inside = samples.iter().map(|s| s.t).filter(|t| *t > start && *t < end);
        for t in std::iter::once(start).chain(inside).chain(std::iter::once(end)) {
            if out.last().is_some_and(|last| last.t >= t) {
                continue;
            }
            out.push(StampedPose { t, pose: motion.state_at(t)?.pose() });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::PreintegrationParams;
    use slam_core::graph::{Key, Values};
    use slam_core::nalgebra::{DVector, Vector3};
    use slam_core::{LieGroup, So3};

    fn stage() -> CombinedImuStage {
        let imu = PreintegrationParams::z_up(9.81, 2e-3, 1.7e-4, 1e-4).expect("valid");
        CombinedImuStage::new(
            CombinedParams::from_sigmas(imu, 3e-3, 2e-5).expect("valid"),
            Scheme::Tangent,
        )
    }

    /// A turning, accelerating body at 200 Hz for 1 s.
    fn samples() -> Vec<ImuSample> {
        (0..=200)
            .map(|k| {
                let s = k as f64 * 0.005;
                ImuSample {
                    t: Timestamp::from_nanos(5_000_000 * k),
                    accel_m_s2: Vector3::new(0.5 + 0.2 * s, 0.3 * s.sin(), 9.81),
                    gyro_rad_s: Vector3::new(0.01, -0.02, 1.5 - s),
                }
            })
            .collect()
    }

    #[test]
    fn the_factor_vanishes_at_the_state_it_predicts_and_the_poses_follow_the_motion() {
        let mut stage = stage();
        let samples = samples();
        let (start, end) = (Timestamp::from_nanos(2_500_000), Timestamp::from_nanos(902_500_000));
        let x_i =
            NavState::new(So3::rz(0.3), Vector3::new(1.0, 2.0, 0.0), Vector3::new(1.2, 0.1, 0.0));
        let b_i = ImuBias::new(Vector3::new(0.01, -0.02, 0.03), Vector3::new(1e-3, 0.0, -2e-3));
        let keys = ImuFactorKeys {
            nav_i: Key::new(b'v', 0),
            nav_j: Key::new(b'v', 1),
            bias_i: Key::new(b'b', 0),
            bias_j: Key::new(b'b', 1),
        };
        let (factor, x_j) = stage.between(&samples, start, end, &x_i, &b_i, keys).expect("covered");
        let mut values = Values::new();
        values.insert(keys.nav_i, x_i).expect("new");
        values.insert(keys.nav_j, x_j).expect("new");
        values.insert(keys.bias_i, b_i).expect("new");
        values.insert(keys.bias_j, b_i).expect("new");
        let mut r = DVector::zeros(factor.residual_dim());
        factor.evaluate(&values, r.as_view_mut(), None).expect("evaluates");
        assert!(r.norm() < 1e-9, "{r}");

        let mut knots = Vec::new();
        stage.propagate(&samples, start, end, &x_i, &b_i, &mut knots).expect("covered");
        // the ends and the 180 samples strictly inside (5 ms apart from 5 ms to 900 ms)
        assert_eq!(knots.len(), 182);
        assert_eq!((knots[0].t, knots[181].t), (start, end));
        assert!((knots[0].pose.log() - x_i.pose().log()).norm() < 1e-12);
        assert!((knots[181].pose.log() - x_j.pose().log()).norm() < 1e-9);
        assert!(knots.windows(2).all(|w| w[0].t < w[1].t));

        let uncovered = stage.propagate(
            &samples,
            start,
            Timestamp::from_nanos(2_000_000_000),
            &x_i,
            &b_i,
            &mut knots,
        );
        assert!(uncovered.is_err());
    }
}
