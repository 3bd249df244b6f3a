//! Stub stages for the pipeline's tests: a fake front end that replays given poses, a fake
//! loop closer that proposes given closures, a between factor and an optimiser that moves the
//! keyframes to given poses.
#![allow(dead_code, unreachable_pub, missing_docs)]

use std::collections::BTreeMap;

use slam_core::nalgebra::{DMatrix, DMatrixViewMut, DVectorViewMut, Point2, Point3};
use slam_core::stages::{OdometryUpdate, OptimizationSummary, Registration, Termination};
use slam_core::{
    Factor, FactorError, FactorGraph, GraphOptimizer, ImuBias, ImuFactorKeys, ImuSample,
    InertialFactors, Key, KeyId, LaserOdometry, LieGroup, LoopCloser, LoopClosure, NavState,
    NoiseModel, RobustKernel, ScanEvent, Se2, Se3, SensorEvent, StampedPose, SweepDeskewer,
    TimedPoint, TimedScan, Timestamp, Values, WheelOdometry,
};
use slam_pipeline::{PoseGraphFactors, Stages};

#[derive(Debug, thiserror::Error)]
#[error("stub failure: {0}")]
pub struct StubError(pub String);

/// Replays `poses[i]` for the i-th scan (in its own raw frame), moved by every correction.
#[derive(Debug)]
pub struct FakeOdometry {
    pub poses: Vec<Se2>,
    pub keyframe_every: usize,
    pub frame: Se2,
    pub calls: usize,
    pub guesses: Vec<Option<Se2>>,
    pub corrections: Vec<Se2>,
    pub information: f64,
    /// The points of every scan it was given.
    pub seen_points: Vec<Vec<Point2<f64>>>,
}

impl FakeOdometry {
    pub fn new(poses: Vec<Se2>, keyframe_every: usize) -> Self {
        Self {
            poses,
            keyframe_every,
            frame: Se2::identity(),
            calls: 0,
            guesses: Vec::new(),
            corrections: Vec::new(),
            information: 100.0,
            seen_points: Vec::new(),
        }
    }
}

impl LaserOdometry for FakeOdometry {
    type Error = StubError;
    type Point = Point2<f64>;
    type Pose = Se2;
    fn process(
        &mut self,
        _stamp: Timestamp,
        points: &[Point2<f64>],
        motion_guess: Option<&Se2>,
    ) -> Result<OdometryUpdate<Se2>, StubError> {
        assert!(!points.is_empty());
        let i = self.calls;
        self.calls += 1;
        self.guesses.push(motion_guess.copied());
        self.seen_points.push(points.to_vec());
        let raw = *self.poses.get(i).ok_or_else(|| StubError(format!("no pose {i}")))?;
        let pose = self.frame.compose(&raw);
        let registration = (i > 0).then(|| Registration {
            target_from_source: pose,
            information: DMatrix::identity(3, 3) * self.information,
            inliers: points.len(),
            rmse_m: 0.01,
            iterations: 3,
            converged: true,
        });
        Ok(OdometryUpdate {
            world_from_sensor: pose,
            registration,
            fallback_reason: None,
            keyframe: self.keyframe_every > 0 && i.is_multiple_of(self.keyframe_every),
        })
    }
    fn correct(&mut self, corrected_from_world: &Se2) {
        self.corrections.push(*corrected_from_world);
        self.frame = corrected_from_world.compose(&self.frame);
    }
}

/// Proposes the closures listed for each query keyframe.
#[derive(Debug, Default)]
pub struct FakeLoopCloser {
    pub closures: BTreeMap<u64, Vec<(u64, Se2)>>,
    pub added: Vec<(u64, Se2)>,
    pub updates: Vec<Vec<(u64, Se2)>>,
    pub uncertainties: Vec<Option<DMatrix<f64>>>,
}

impl LoopCloser for FakeLoopCloser {
    type Error = StubError;
    type Point = Point2<f64>;
    type Pose = Se2;
    fn add_keyframe(
        &mut self,
        id: u64,
        _stamp: Timestamp,
        _points: &[Point2<f64>],
        world_from_sensor: &Se2,
    ) -> Result<(), StubError> {
        self.added.push((id, *world_from_sensor));
        Ok(())
    }
    fn update_poses(&mut self, poses: &[(u64, Se2)]) {
        self.updates.push(poses.to_vec());
    }
    fn detect(
        &mut self,
        query: u64,
        uncertainty: &dyn slam_core::RelativeUncertainty,
    ) -> Result<Vec<LoopClosure<Se2>>, StubError> {
        self.uncertainties.push(uncertainty.query_covariance(query));
        Ok(self
            .closures
            .get(&query)
            .map(|v| {
                v.iter()
                    .map(|(matched, z)| LoopClosure {
                        query,
                        matched: *matched,
                        matched_from_query: *z,
                        information: DMatrix::identity(3, 3) * 50.0,
                        score: 0.9,
                    })
                    .collect()
            })
            .unwrap_or_default())
    }
}

/// `r = Log(Z⁻¹ X_i⁻¹ X_j)` without Jacobians (the stub optimiser does not need them).
#[derive(Debug)]
pub struct TestBetween {
    pub keys: Vec<KeyId>,
    pub measured: Se2,
    pub noise: NoiseModel,
    pub kernel: RobustKernel,
}

impl Factor for TestBetween {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        3
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        _jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        let xi = values.get(Key::<Se2>::from_id(self.keys[0]))?;
        let r = if self.keys.len() == 2 {
            let xj = values.get(Key::<Se2>::from_id(self.keys[1]))?;
            xi.compose(&self.measured).between(xj).log()
        } else {
            self.measured.between(xi).log()
        };
        residual.copy_from(&r);
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> RobustKernel {
        self.kernel
    }
}

/// A factor of any keys and dimension whose residual reads the keys' values (so a missing or
/// mistyped value is an error) and is zero: for the bookkeeping of the IMU's variables.
#[derive(Clone, Debug)]
pub struct KeysFactor {
    pub kind: &'static str,
    pub keys: Vec<KeyId>,
    pub noise: NoiseModel,
}

impl Factor for KeysFactor {
    fn keys(&self) -> &[KeyId] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        self.noise.dim()
    }
    fn evaluate(
        &self,
        values: &Values,
        mut residual: DVectorViewMut<'_, f64>,
        _jacobians: Option<&mut [DMatrixViewMut<'_, f64>]>,
    ) -> Result<(), FactorError> {
        for k in &self.keys {
            values.get_dyn(*k)?;
        }
        residual.fill(0.0);
        Ok(())
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> RobustKernel {
        RobustKernel::none()
    }
}

/// The IMU stage's stub: a [`KeysFactor`] between keyframes predicting the state unchanged but
/// for its velocity `(1, 0, 0)`, and body poses at `start`, every sample inside and `end`
/// moving at 1 m/s along the start state's x axis; records the intervals it was asked for.
#[derive(Debug, Default)]
pub struct FakeImu {
    pub intervals: Vec<(Timestamp, Timestamp, usize)>,
    pub propagations: Vec<(Timestamp, Timestamp)>,
}

impl InertialFactors for FakeImu {
    type Error = StubError;
    fn between(
        &mut self,
        samples: &[ImuSample],
        start: Timestamp,
        end: Timestamp,
        state_i: &NavState,
        _bias_i: &ImuBias,
        keys: ImuFactorKeys,
    ) -> Result<(Box<dyn Factor>, NavState), StubError> {
        if samples.first().is_none_or(|s| s.t > start) || samples.last().is_none_or(|s| s.t < end) {
            return Err(StubError(format!("samples do not cover [{start}, {end}]")));
        }
        self.intervals.push((start, end, samples.len()));
        let ids = vec![keys.nav_i.id(), keys.nav_j.id(), keys.bias_i.id(), keys.bias_j.id()];
        let noise = NoiseModel::unit(15).map_err(|e| StubError(e.to_string()))?;
        let mut predicted = *state_i;
        predicted.velocity = Point3::new(1.0, 0.0, 0.0).coords;
        Ok((Box::new(KeysFactor { kind: "imu", keys: ids, noise }), predicted))
    }
    fn propagate(
        &mut self,
        samples: &[ImuSample],
        start: Timestamp,
        end: Timestamp,
        state: &NavState,
        _bias: &ImuBias,
        out: &mut Vec<StampedPose<Se3>>,
    ) -> Result<(), StubError> {
        self.propagations.push((start, end));
        out.clear();
        let inside = samples.iter().map(|s| s.t).filter(|t| *t > start && *t < end);
        for t in std::iter::once(start).chain(inside).chain(std::iter::once(end)) {
            let dx = t.seconds_since(start);
            let step = Se3::new(slam_core::So3::identity(), Point3::new(dx, 0.0, 0.0).coords);
            out.push(StampedPose { t, pose: state.pose().compose(&step) });
        }
        Ok(())
    }
}

#[derive(Debug, Default)]
pub struct TestFactors;

impl PoseGraphFactors for TestFactors {
    type Error = StubError;
    fn between(
        &self,
        from: Key<Se2>,
        to: Key<Se2>,
        measured: Se2,
        noise: NoiseModel,
        kernel: RobustKernel,
    ) -> Result<Box<dyn Factor>, StubError> {
        Ok(Box::new(TestBetween { keys: vec![from.id(), to.id()], measured, noise, kernel }))
    }
    fn prior(
        &self,
        key: Key<Se2>,
        prior: Se2,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, StubError> {
        Ok(Box::new(TestBetween {
            keys: vec![key.id()],
            measured: prior,
            noise,
            kernel: RobustKernel::none(),
        }))
    }
    fn planar_tie(
        &self,
        planar: Key<Se2>,
        state: Key<NavState>,
        _planar_from_body: Se3,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, StubError> {
        Ok(Box::new(KeysFactor { kind: "tie", keys: vec![planar.id(), state.id()], noise }))
    }
    fn nav_prior(
        &self,
        key: Key<NavState>,
        _prior: NavState,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, StubError> {
        Ok(Box::new(KeysFactor { kind: "nav prior", keys: vec![key.id()], noise }))
    }
    fn body_velocity(
        &self,
        key: Key<NavState>,
        _measured: slam_core::nalgebra::Vector3<f64>,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, StubError> {
        Ok(Box::new(KeysFactor { kind: "velocity", keys: vec![key.id()], noise }))
    }
    fn bias_prior(
        &self,
        key: Key<ImuBias>,
        _prior: ImuBias,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, StubError> {
        Ok(Box::new(KeysFactor { kind: "bias prior", keys: vec![key.id()], noise }))
    }
}

/// Moves every keyframe it has a pose for to that pose; records the graphs it saw.
#[derive(Debug, Default)]
pub struct StubOptimizer {
    pub targets: BTreeMap<u32, Se2>,
    pub graphs: Vec<(usize, usize)>,
    /// What `is_incremental` answers.
    pub incremental: bool,
}

impl GraphOptimizer for StubOptimizer {
    type Error = StubError;
    fn optimize(
        &mut self,
        graph: &FactorGraph,
        values: &mut Values,
    ) -> Result<OptimizationSummary, StubError> {
        self.graphs.push((graph.len(), values.len()));
        let initial_cost = graph.cost(values).map_err(|e| StubError(e.to_string()))?;
        for (&k, p) in &self.targets {
            let key = Key::<Se2>::new(b'x', k);
            if values.contains(key.id()) {
                values.update(key, *p).map_err(|e| StubError(e.to_string()))?;
            }
        }
        let final_cost = graph.cost(values).map_err(|e| StubError(e.to_string()))?;
        Ok(OptimizationSummary {
            initial_cost,
            final_cost,
            iterations: 1,
            termination: Termination::RelativeDecrease,
        })
    }
    fn is_incremental(&self) -> bool {
        self.incremental
    }
}

/// Deskews exactly, per point, by geodesic interpolation of the knots; records the knots.
#[derive(Debug, Default)]
pub struct ExactDeskewer {
    pub calls: Vec<(Timestamp, Vec<StampedPose<Se3>>)>,
}

impl SweepDeskewer for ExactDeskewer {
    type Error = StubError;
    fn deskew(
        &mut self,
        scan: &TimedScan,
        reference: Timestamp,
        motion: &[StampedPose<Se3>],
        out: &mut Vec<Point3<f64>>,
    ) -> Result<(), StubError> {
        self.calls.push((reference, motion.to_vec()));
        let at = |t: Timestamp| -> Result<Se3, StubError> {
            let i = motion.partition_point(|k| k.t < t);
            let b = motion.get(i).ok_or_else(|| StubError(format!("{t} after the knots")))?;
            if b.t == t {
                return Ok(b.pose);
            }
            let a = &motion[i.checked_sub(1).ok_or_else(|| StubError(format!("{t} before")))?];
            Ok(a.pose.interpolate(&b.pose, t.seconds_since(a.t) / b.t.seconds_since(a.t)))
        };
        let ref_from_fixed = at(reference)?.inverse();
        out.clear();
        for p in &scan.points {
            out.push(ref_from_fixed.compose(&at(p.t)?).transform_point(&p.p_in_sensor));
        }
        Ok(())
    }
}

pub type TestStages =
    Stages<FakeOdometry, FakeLoopCloser, StubOptimizer, TestFactors, ExactDeskewer, FakeImu>;

pub fn stages(odometry: FakeOdometry) -> TestStages {
    Stages {
        odometry,
        loop_closer: FakeLoopCloser::default(),
        optimizer: StubOptimizer::default(),
        factors: TestFactors,
        deskewer: ExactDeskewer::default(),
        imu: FakeImu::default(),
    }
}

pub fn secs(s: f64) -> Timestamp {
    Timestamp::from_nanos((s * 1e9).round() as i64)
}

/// A scan of a few points at `t`, optionally with an embedded odometry pose.
pub fn scan_event(t: Timestamp, odom: Option<Se2>) -> SensorEvent {
    let points = (0..8)
        .map(|k| TimedPoint {
            t,
            p_in_sensor: Point3::new(2.0 + k as f64 * 0.1, 1.0 - k as f64 * 0.3, 0.0),
        })
        .collect();
    SensorEvent::Scan(ScanEvent {
        scan: TimedScan::new(t, points).expect("finite"),
        base_from_sensor: Se3::identity(),
        beams: 10,
        max_range_m: 30.0,
        odom_from_base: odom,
    })
}

pub fn odometry_event(t: Timestamp, pose: Se2) -> SensorEvent {
    SensorEvent::Odometry(WheelOdometry {
        t,
        odom_from_base: pose,
        forward_m_s: 0.0,
        yaw_rate_rad_s: 0.0,
    })
}

/// A gently curving path of `n` poses 0.2 m apart.
pub fn path(n: usize) -> Vec<Se2> {
    (0..n)
        .map(|i| {
            let s = i as f64;
            Se2::new(0.2 * s, 0.05 * s * s / 10.0, 0.02 * s)
        })
        .collect()
}

pub fn assert_se2_close(a: &Se2, b: &Se2, tol: f64) {
    let d = a.between(b).log();
    assert!(d.norm() < tol, "{a:?} vs {b:?}: {d:?}");
}
