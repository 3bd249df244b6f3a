//! One small trait per pipeline stage (architecture.md §2). `slam-pipeline` is generic over
//! these; each algorithm crate implements one; `slam-cli` picks the implementations.
//!
//! Every trait has its own associated error type, so an implementation reports its own
//! failures (`PreintError`, `PgoError`, …) and the pipeline wraps them once. The traits are
//! object-safe once their associated types are fixed, and their methods work per scan or per
//! batch, never per point, so hot loops stay monomorphised inside the implementing crate.

use nalgebra::{DMatrix, Point3};

use crate::graph::{Factor, FactorGraph, Key, KeyId, Values};
use crate::lie::{NavState, Se3};
use crate::sensor::TimedScan;
use crate::sensor::{ImuBias, ImuSample};
use crate::time::Timestamp;
use crate::trajectory::StampedPose;

/// The error bound of every stage trait.
pub trait StageError: std::error::Error + Send + Sync + 'static {}
impl<E: std::error::Error + Send + Sync + 'static> StageError for E {}

/// The sensor's motion over a time interval, as needed for deskewing a sweep.
///
/// **Contract**: [`MotionModel::fixed_from_sensor`] gives the sensor pose at `t` in a frame
/// that is fixed over the interval (for example the sensor frame at the interval's start);
/// only relative poses `fixed_from_sensor(t_ref)⁻¹ · fixed_from_sensor(t)` are ever used, so the
/// choice of fixed frame is the implementation's.
pub trait MotionModel {
    /// Why a pose is unavailable (time outside the interval, missing IMU data, ...).
    type Error: StageError;
    /// The interval `[start, end]` over which the model is valid.
    fn interval(&self) -> (Timestamp, Timestamp);
    /// The sensor pose at `t` in the model's fixed frame.
    fn fixed_from_sensor(&self, t: Timestamp) -> Result<Se3, Self::Error>;
}

/// Deskewing a sweep (the paper's Eq. 4–5): every point moved into the sensor frame at one
/// reference time, given the sensor's motion over the sweep.
///
/// **Contract.** `motion` holds sensor poses in one fixed frame at strictly increasing times
/// (at least two) whose span covers every point time of the sweep and `reference`; between two
/// of them the pose is their geodesic interpolation (`Exp(s · Log(A⁻¹B))` on SE(3)), so two
/// poses are a constant velocity and denser ones follow wheel odometry or IMU propagation.
/// Point `pₙ` measured at `tₙ` becomes `T(reference)⁻¹ · T(tₙ) · pₙ`; `out` is cleared and
/// receives the points in the scan's order. The caller chooses the motion (the pipeline's
/// constant velocity, wheel odometry or IMU propagation); the implementation owns the per-point
/// kernel. A sweep whose points all share one time is returned unchanged.
pub trait SweepDeskewer {
    /// Why the sweep could not be deskewed (motion not covering it, non-finite poses, ...).
    type Error: StageError;
    /// Deskews `scan` into `out` (see the trait's contract).
    fn deskew(
        &mut self,
        scan: &TimedScan,
        reference: Timestamp,
        motion: &[StampedPose<Se3>],
        out: &mut Vec<Point3<f64>>,
    ) -> Result<(), Self::Error>;
}

/// IMU pre-integration between two keyframes with a fixed bias estimate.
pub trait Preintegrator {
    /// Why a sample could not be integrated (non-finite values, non-positive `dt`, ...).
    type Error: StageError;
    /// Starts a new interval, integrating with the bias estimate `bias`.
    fn reset(&mut self, bias: &ImuBias);
    /// Integrates `sample`, held constant over `dt_s` seconds.
    fn integrate(&mut self, sample: &ImuSample, dt_s: f64) -> Result<(), Self::Error>;
    /// Total integrated time (s).
    fn delta_t_s(&self) -> f64;
    /// The state at the end of the interval predicted from `state_i` at its start, with the
    /// bias `bias_i` (first-order bias correction from the integration bias).
    fn predict(&self, state_i: &NavState, bias_i: &ImuBias) -> NavState;
}

/// The keys an IMU factor between two keyframes links.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImuFactorKeys {
    /// The earlier keyframe's navigation state.
    pub nav_i: Key<NavState>,
    /// The later keyframe's navigation state.
    pub nav_j: Key<NavState>,
    /// The earlier keyframe's bias.
    pub bias_i: Key<ImuBias>,
    /// The later keyframe's bias.
    pub bias_j: Key<ImuBias>,
}

/// The IMU stage of a pipeline (the paper's IMU-PI), so that the pipeline builds IMU factors and
/// IMU-propagated motion without naming the crate that computes them.
///
/// **Contract.** Samples are in time order, each held from its own time until the next one's
/// (the straddling samples of an interval are split at its ends); they must cover the interval.
/// States are the body's (the IMU's mounting on it is the implementation's configuration) in a
/// gravity-aligned world frame.
pub trait InertialFactors {
    /// Why an interval could not be integrated (samples not covering it, non-finite values...).
    type Error: StageError;
    /// The factor between two keyframes from the samples over `[start, end]`, pre-integrated
    /// with the bias estimate `bias_i` (the bias random walk included, on `keys.bias_i` and
    /// `keys.bias_j`), and the state at `end` it predicts from `state_i`.
    fn between(
        &mut self,
        samples: &[ImuSample],
        start: Timestamp,
        end: Timestamp,
        state_i: &NavState,
        bias_i: &ImuBias,
        keys: ImuFactorKeys,
    ) -> Result<(Box<dyn Factor>, NavState), Self::Error>;
    /// The body's poses (in the world frame of `state`) at `start`, at every sample strictly
    /// inside `(start, end)` and at `end`, propagated from `state` at `start` with `bias`:
    /// knots for a [`SweepDeskewer`] (after composing the sensor's mounting). `out` is cleared.
    fn propagate(
        &mut self,
        samples: &[ImuSample],
        start: Timestamp,
        end: Timestamp,
        state: &NavState,
        bias: &ImuBias,
        out: &mut Vec<StampedPose<Se3>>,
    ) -> Result<(), Self::Error>;
}

/// The result of registering a source scan to a target.
#[derive(Clone, Debug, PartialEq)]
pub struct Registration<P> {
    /// The estimated transform.
    pub target_from_source: P,
    /// Information matrix of the estimate in the pose's tangent space (`Σ JᵀΩJ` at the optimum,
    /// possibly scaled by the implementation; documented there).
    pub information: DMatrix<f64>,
    /// Number of correspondences used at the end.
    pub inliers: usize,
    /// Root-mean-square residual of the inliers (m).
    pub rmse_m: f64,
    /// Iterations run.
    pub iterations: usize,
    /// Whether the implementation's convergence test was met.
    pub converged: bool,
}

/// Scan registration (scan-to-scan or scan-to-map matching).
pub trait ScanRegistration {
    /// Why registration failed (too few points, degenerate geometry, ...).
    type Error: StageError;
    /// The point type (`nalgebra::Point2<f64>`, `Point3<f32>`, ...).
    type Point;
    /// The pose type (`Se2`, `Se3`).
    type Pose;
    /// Estimates `target_from_source`, starting from `guess`.
    fn register(
        &mut self,
        source: &[Self::Point],
        target: &[Self::Point],
        guess: &Self::Pose,
    ) -> Result<Registration<Self::Pose>, Self::Error>;
}

/// A labelled estimate of one object from a multi-target filter.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackEstimate<S> {
    /// Label, stable over time for the same object.
    pub label: u64,
    /// Existence probability.
    pub existence: f64,
    /// State estimate.
    pub state: S,
}

/// A multi-target filter (the CBMeMBer filter, or any other RFS filter).
pub trait MultiTargetFilter {
    /// Why a step failed.
    type Error: StageError;
    /// Measurement type.
    type Measurement;
    /// Single-object state type.
    type State;
    /// Predicts to time `t` (later than the last step).
    fn predict(&mut self, t: Timestamp) -> Result<(), Self::Error>;
    /// Updates with the measurement set received at the predicted time.
    fn update(&mut self, measurements: &[Self::Measurement]) -> Result<(), Self::Error>;
    /// The current estimates (the implementation's state extraction).
    fn estimates(&self) -> Vec<TrackEstimate<Self::State>>;
    /// Expected number of objects.
    fn expected_cardinality(&self) -> f64;
}

/// Why an optimiser stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Termination {
    /// Relative cost decrease below tolerance.
    RelativeDecrease,
    /// Absolute cost decrease below tolerance.
    AbsoluteDecrease,
    /// Gradient norm below tolerance.
    Gradient,
    /// Step norm below tolerance.
    StepSize,
    /// Iteration limit reached (not converged).
    MaxIterations,
    /// No step could decrease the cost (not converged).
    NoDecrease,
}

/// What an optimisation did.
#[derive(Clone, Debug, PartialEq)]
pub struct OptimizationSummary {
    /// Cost `½ Σ ρ(rᵀΩr)` at the start.
    pub initial_cost: f64,
    /// Cost at the end.
    pub final_cost: f64,
    /// Iterations run.
    pub iterations: usize,
    /// Why it stopped.
    pub termination: Termination,
}

impl OptimizationSummary {
    /// Whether the termination reason is a convergence test.
    pub fn converged(&self) -> bool {
        !matches!(self.termination, Termination::MaxIterations | Termination::NoDecrease)
    }
}

/// A nonlinear least-squares optimiser over a [`FactorGraph`].
pub trait GraphOptimizer {
    /// Why optimisation failed (singular system, non-finite cost, ...).
    type Error: StageError;
    /// Minimises the graph's cost, updating `values` in place.
    fn optimize(
        &mut self,
        graph: &FactorGraph,
        values: &mut Values,
    ) -> Result<OptimizationSummary, Self::Error>;
    /// Whether the optimiser is incremental: a call with a graph that extends the previous
    /// call's (factors appended, new variables in `values`) costs about the change, not the
    /// graph, and a call with the same graph again iterates further. A pipeline then updates
    /// at every keyframe and iterates at the end; a batch optimiser (the default, `false`) is
    /// called only when a loop closure changed the graph's solution.
    fn is_incremental(&self) -> bool {
        false
    }
    /// The joint marginal covariance of `keys` (blocks in that order, each in its variable's
    /// tangent space; a fixed variable's rows and columns zero) at the current solution, when
    /// the optimiser has it cheaply (an incremental optimiser reads it from its factor);
    /// `Ok(None)` (the default) when it does not. An unknown key is an error.
    fn joint_marginal(&self, keys: &[KeyId]) -> Result<Option<DMatrix<f64>>, Self::Error> {
        let _ = keys;
        Ok(None)
    }
}

/// What a laser-odometry front end made of one scan.
#[derive(Clone, Debug, PartialEq)]
pub struct OdometryUpdate<P> {
    /// The sensor pose at the scan's stamp in the odometry's own world frame (the frame of the
    /// first scan, moved by every [`LaserOdometry::correct`]).
    pub world_from_sensor: P,
    /// The registration that produced it (source: the scan, target: the local map); `None`
    /// for the first scan, or when the front end fell back to the motion guess, in which case
    /// `fallback_reason` says why.
    pub registration: Option<Registration<P>>,
    /// Why the registration was not used, when it was not (too few points, degenerate, ...).
    pub fallback_reason: Option<String>,
    /// Whether the scan became a keyframe (the front end's keyframe rule).
    pub keyframe: bool,
}

/// A laser-odometry front end (the paper's LLOA): registers each (deskewed) scan against its
/// local map, decides keyframes and keeps the map.
pub trait LaserOdometry {
    /// Why a scan could not be processed at all (non-finite input, ...). A scan that merely
    /// fails to register is not an error: the update says so.
    type Error: StageError;
    /// The point type.
    type Point;
    /// The pose type.
    type Pose;
    /// Processes one scan (points in the sensor frame at `stamp`). `motion_guess` is the
    /// predicted `previous_sensor_from_sensor` since the previous scan (from wheel odometry or
    /// IMU); `None` lets the front end use its own prediction (constant velocity).
    fn process(
        &mut self,
        stamp: Timestamp,
        points: &[Self::Point],
        motion_guess: Option<&Self::Pose>,
    ) -> Result<OdometryUpdate<Self::Pose>, Self::Error>;
    /// Applies a back-end correction: `corrected_from_world` maps the front end's world frame
    /// to the corrected one (the pose of the latest keyframe after optimisation, times its
    /// pose before). The local map and the current pose move with it.
    fn correct(&mut self, corrected_from_world: &Self::Pose);
}

/// A verified loop closure between two keyframes.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopClosure<P> {
    /// The keyframe that closed the loop (the newer one).
    pub query: u64,
    /// The keyframe (or the submap anchored at it) that it matched.
    pub matched: u64,
    /// The measured relative pose, `matched_from_query` (sensor frames).
    pub matched_from_query: P,
    /// Information of the measurement in the pose's tangent space.
    pub information: DMatrix<f64>,
    /// The matcher's score (implementation-defined scale, documented there; higher is better).
    pub score: f64,
}

/// How uncertain a loop closer's query is, in two senses (covariances in the pose type's
/// tangent space, right perturbation).
///
/// * **Relative to a candidate**: of the relative pose `X_candidate⁻¹ · X_query`, which a
///   back end reads from its joint marginals: small for a place the graph already ties to the
///   query through earlier closures, large for one last seen before a long detour, however
///   recently the query closed a loop elsewhere. It bounds the search for that candidate and
///   tells whether a closure to it would add information the graph lacks.
/// * **Of the query**: the drift accumulated since the query's last closure with any place,
///   which says how far from its estimate the query may be relative to whatever map it was
///   last tied to, and so which keyframes are near enough to be candidates.
///
/// A `DMatrix` is the same covariance in both senses and for every candidate (the drift since
/// the last closure, when that is all there is); `()` knows nothing.
pub trait RelativeUncertainty {
    /// The covariance of the query's pose relative to `candidate`'s; `None` when unknown
    /// (the loop closer then searches its default window).
    fn relative_covariance(&self, query: u64, candidate: u64) -> Option<DMatrix<f64>>;
    /// The drift covariance of the query since its last loop closure; `None` when unknown.
    fn query_covariance(&self, query: u64) -> Option<DMatrix<f64>>;
}

impl RelativeUncertainty for () {
    fn relative_covariance(&self, _query: u64, _candidate: u64) -> Option<DMatrix<f64>> {
        None
    }
    fn query_covariance(&self, _query: u64) -> Option<DMatrix<f64>> {
        None
    }
}

impl RelativeUncertainty for DMatrix<f64> {
    fn relative_covariance(&self, _query: u64, _candidate: u64) -> Option<DMatrix<f64>> {
        Some(self.clone())
    }
    fn query_covariance(&self, _query: u64) -> Option<DMatrix<f64>> {
        Some(self.clone())
    }
}

impl<T: RelativeUncertainty + ?Sized> RelativeUncertainty for &T {
    fn relative_covariance(&self, query: u64, candidate: u64) -> Option<DMatrix<f64>> {
        (**self).relative_covariance(query, candidate)
    }
    fn query_covariance(&self, query: u64) -> Option<DMatrix<f64>> {
        (**self).query_covariance(query)
    }
}

/// Loop-closure detection and verification over keyframes.
pub trait LoopCloser {
    /// Why a keyframe could not be added or searched.
    type Error: StageError;
    /// The point type.
    type Point;
    /// The pose type.
    type Pose;
    /// Adds a keyframe with its points (sensor frame) and current pose estimate.
    fn add_keyframe(
        &mut self,
        id: u64,
        stamp: Timestamp,
        points: &[Self::Point],
        world_from_sensor: &Self::Pose,
    ) -> Result<(), Self::Error>;
    /// Replaces the pose estimates of keyframes (after an optimisation): the pipeline passes
    /// the keyframes whose pose changed, so a keyframe not listed keeps the pose it has.
    fn update_poses(&mut self, poses: &[(u64, Self::Pose)]);
    /// Searches for closures of keyframe `query` against older keyframes. `uncertainty` gives
    /// the covariance of the query's pose relative to each candidate, which bounds the search
    /// for it (and may tell that a closure to it would add little the graph lacks); where it
    /// gives none the implementation uses its default window.
    fn detect(
        &mut self,
        query: u64,
        uncertainty: &dyn RelativeUncertainty,
    ) -> Result<Vec<LoopClosure<Self::Pose>>, Self::Error>;
}
