//! The pipeline: events in, keyframe graph and per-scan trajectory out.

use std::collections::VecDeque;
use std::time::Instant;

use nalgebra::{DMatrix, Matrix3, Point2, Point3, Vector3};
use slam_core::event::ScanEvent;
use slam_core::stages::OptimizationSummary;
use slam_core::{
    FactorGraph, GraphOptimizer, InertialFactors, LaserOdometry, LieGroup, LoopCloser, Se2, Se3,
    SensorEvent, StampedPose, SweepDeskewer, Timestamp, Values,
};

use crate::config::{DeskewMotion, PipelineConfig, Variant};
use crate::error::PipelineError;
use crate::graph::{KeyframeGraph, PoseGraphFactors};
use crate::inertial::{Inertial, InertialOutput, lifted, pose_on};
use crate::motion::{OdometryTrack, sensor_motion};
use crate::occupancy::OccupancyMap;
use crate::uncertainty::{GraphUncertainty, PendingStep};

/// The stages a pipeline is built from. The CBMeMBer filter (a
/// [`MultiTargetFilter`](slam_core::MultiTargetFilter) on `Detections` events) takes its place
/// here when a later issue wires it; until then the variants that need it are refused by
/// [`Pipeline::new`].
#[derive(Debug)]
pub struct Stages<O, L, G, F, D, I> {
    /// The laser-odometry front end (points `Point2<f64>` in the sensor frame, poses `Se2`).
    pub odometry: O,
    /// The loop closer (used when the variant has PGO).
    pub loop_closer: L,
    /// The optimiser (used when the variant has PGO).
    pub optimizer: G,
    /// Builds the SE(2) factors.
    pub factors: F,
    /// Deskews sweeps that carry per-point times (every variant).
    pub deskewer: D,
    /// IMU factors and IMU-propagated motion (used when the variant has IMU pre-integration).
    pub imu: I,
}

/// Where a scan ended up: anchored at a keyframe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanPose {
    /// The scan's stamp (for CARMEN, its `ipc_timestamp`).
    pub stamp: Timestamp,
    /// The keyframe it is anchored at (the latest keyframe when it was processed, or itself).
    pub keyframe: u64,
    /// The sensor's pose relative to that keyframe's sensor pose (front-end odometry).
    pub keyframe_from_sensor: Se2,
    /// The sensor's planar mounting pose on the base.
    pub base_from_sensor: Se2,
    /// Whether the front end registered the scan (false: first scan or fallback).
    pub registered: bool,
}

/// How the sweeps were deskewed (see [`DeskewSettings`](crate::DeskewSettings)).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DeskewCounts {
    /// Sweeps deskewed with the IMU propagated from the latest keyframe's estimate.
    pub imu: usize,
    /// Sweeps deskewed with the wheel odometry's readings over the sweep.
    pub wheel_odometry: usize,
    /// Sweeps deskewed with the constant velocity of the front end's last two scan poses.
    pub constant_velocity: usize,
    /// Sweeps with per-point times left as measured because no motion was known yet (the
    /// first scans of a run without odometry).
    pub no_motion: usize,
    /// Sweeps with per-point times left as measured because deskew is off.
    pub off: usize,
    /// Sweeps without per-point times (every point at the scan's stamp).
    pub no_times: usize,
}

impl DeskewCounts {
    /// One line for reports: `none: no per-point times` when no sweep had them, `off` when
    /// deskew was switched off, else the count per motion source.
    pub fn describe(&self) -> String {
        let timed =
            self.imu + self.wheel_odometry + self.constant_velocity + self.no_motion + self.off;
        if timed == 0 {
            return "none: no per-point times".to_owned();
        }
        if self.off == timed {
            return "off".to_owned();
        }
        let mut parts = Vec::new();
        for (n, what) in [
            (self.imu, "imu"),
            (self.wheel_odometry, "wheel odometry"),
            (self.constant_velocity, "constant velocity"),
            (self.no_motion, "not deskewed (no motion yet)"),
            (self.off, "not deskewed (off)"),
            (self.no_times, "no per-point times"),
        ] {
            if n > 0 {
                parts.push(format!("{what}: {n}"));
            }
        }
        format!("{} sweeps", parts.join(", "))
    }
}

/// What a run counted.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunSummary {
    /// Events consumed, of every kind.
    pub events: usize,
    /// Scans processed.
    pub scans: usize,
    /// Keyframes.
    pub keyframes: usize,
    /// Loop-closure edges added.
    pub loop_closures: usize,
    /// Closures the loop closer proposed that the graph did not take (duplicates, unknown or
    /// adjacent keyframes).
    pub closures_skipped: usize,
    /// Optimisations run.
    pub optimizations: usize,
    /// Scans the front end did not register (fell back to the motion guess).
    pub fallbacks: usize,
    /// Scans that had a wheel-odometry motion guess.
    pub odometry_guesses: usize,
    /// How the sweeps were deskewed.
    pub deskew: DeskewCounts,
    /// IMU samples received (every variant counts them; IMU variants use them).
    pub imu_samples: usize,
    /// Scans whose motion guess came from the IMU.
    pub imu_guesses: usize,
    /// Time from the first to the last event (s).
    pub duration_s: f64,
    /// The last optimisation's summary.
    pub last_optimization: Option<OptimizationSummary>,
    /// Wall time of each scan's processing (front end, keyframe bookkeeping, loop search and
    /// any optimisation it triggered), in stream order, milliseconds.
    pub scan_times_ms: Vec<f32>,
}

impl RunSummary {
    /// The `p`-quantile (`0 ≤ p ≤ 1`, nearest rank) of the per-scan times (ms); `None`
    /// without scans.
    pub fn scan_time_quantile_ms(&self, p: f64) -> Option<f64> {
        if self.scan_times_ms.is_empty() {
            return None;
        }
        let mut sorted = self.scan_times_ms.clone();
        sorted.sort_by(f32::total_cmp);
        let i = ((sorted.len() - 1) as f64 * p.clamp(0.0, 1.0)).round() as usize;
        Some(f64::from(sorted[i]))
    }
}

/// The result of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct PipelineOutput {
    /// The variant that ran.
    pub variant: Variant,
    /// Keyframes (final poses) and edges.
    pub graph: KeyframeGraph,
    /// Every scan, in stream order.
    pub scans: Vec<ScanPose>,
    /// Counts.
    pub summary: RunSummary,
    /// The IMU's estimates (variants with IMU pre-integration).
    pub inertial: Option<InertialOutput>,
}

impl PipelineOutput {
    /// The sensor pose of every scan: its keyframe's final pose × its pose relative to it.
    pub fn sensor_trajectory(&self) -> Vec<(Timestamp, Se2)> {
        let kfs = self.graph.keyframes();
        self.scans
            .iter()
            .map(|s| {
                (
                    s.stamp,
                    kfs[s.keyframe as usize].world_from_sensor.compose(&s.keyframe_from_sensor),
                )
            })
            .collect()
    }
    /// The base pose of every scan (`world_from_sensor · sensor_from_base`), in the map frame
    /// (the first scan's sensor frame).
    pub fn base_trajectory(&self) -> Vec<(Timestamp, Se2)> {
        self.sensor_trajectory()
            .into_iter()
            .zip(&self.scans)
            .map(|((t, p), s)| (t, p.compose(&s.base_from_sensor.inverse())))
            .collect()
    }
    /// The occupancy map of the keyframes' scans at their final poses.
    pub fn occupancy(
        &self,
        config: &crate::occupancy::OccupancyConfig,
    ) -> Result<OccupancyMap, PipelineError> {
        OccupancyMap::from_scans(
            self.graph.keyframes().iter().map(|k| (k.world_from_sensor, k.points.as_slice())),
            config,
        )
    }
}

/// A finished run's output and the stages handed back.
pub type Finished<O, L, G, F, D, I> = (PipelineOutput, Stages<O, L, G, F, D, I>);

/// A scan waiting for odometry to cover its stamp.
#[derive(Debug)]
struct Pending {
    index: usize,
    scan: ScanEvent,
    /// The latest time odometry must reach to cover the scan (its stamp, or its last point's
    /// time when it is to be deskewed).
    end: Timestamp,
    /// The latest time the IMU must reach (IMU variants: the sweep's last point or stamp).
    imu_end: Option<Timestamp>,
}

/// The SLAM pipeline (see the crate documentation).
#[derive(Debug)]
pub struct Pipeline<O, L, G, F, D, I> {
    config: PipelineConfig,
    loop_kernel: slam_core::RobustKernel,
    stages: Stages<O, L, G, F, D, I>,
    graph: KeyframeGraph,
    scans: Vec<ScanPose>,
    summary: RunSummary,
    odometry_track: OdometryTrack,
    pending: VecDeque<Pending>,
    events: usize,
    first_time: Option<Timestamp>,
    last_time: Option<Timestamp>,
    /// The previous scan's odometry pose of the base, if it had one.
    previous_odom: Option<Se2>,
    /// The latest keyframe's pose in the front end's (current) world frame.
    last_keyframe_odom: Option<Se2>,
    /// Covariance of the latest keyframe relative to the last loop-closed one (right
    /// perturbation, accumulated along the odometry edges).
    drift_covariance: Matrix3<f64>,
    /// The factor graph of the keyframe graph, grown as edges are added (an incremental
    /// optimiser takes the appended factors), and the values it is optimised over.
    factor_graph: FactorGraph,
    values: Values,
    /// Edges of the keyframe graph already in `factor_graph`.
    edges_in_factor_graph: usize,
    /// The odometry step to the latest keyframe (for its uncertainty relative to older ones
    /// before the optimiser has it).
    last_step: Option<PendingStep>,
    /// The front end's poses of the latest scans (in its current world frame) and their
    /// stamps, newest last, for the constant velocity of the deskew.
    recent_scans: VecDeque<(Timestamp, Se2)>,
    /// The sensor's velocity (SE(2) tangent per second) between the last two scans.
    velocity: Option<Vector3<f64>>,
    /// Buffers of the deskew: the motion's knots and the deskewed points.
    knots: Vec<StampedPose<Se3>>,
    deskewed: Vec<Point3<f64>>,
    /// The IMU's state (variants with IMU pre-integration).
    inertial: Option<Inertial>,
    /// The sensor poses the IMU propagated for the current scan (guess and deskew).
    imu_poses: Vec<StampedPose<Se3>>,
    /// The previous scan's stamp (for the IMU's motion guess).
    previous_stamp: Option<Timestamp>,
    /// The latest keyframes' front-end poses (in its current world frame).
    local_keyframes: VecDeque<(u64, Se2)>,
}

fn stage_err(
    stage: &'static str,
    stamp: Timestamp,
) -> impl Fn(Box<dyn std::error::Error + Send + Sync>) -> PipelineError {
    move |source| PipelineError::Stage { stage, stamp, source }
}

/// The earliest and latest point time of a scan.
fn time_extent(scan: &ScanEvent) -> (Timestamp, Timestamp) {
    scan.scan.points.iter().fold((scan.scan.stamp, scan.scan.stamp), |(lo, hi), p| {
        (if p.t < lo { p.t } else { lo }, if p.t > hi { p.t } else { hi })
    })
}

/// Whether a scan's points carry times of their own (not all the same).
fn has_point_times(scan: &ScanEvent) -> bool {
    scan.scan.points.first().is_some_and(|f| scan.scan.points.iter().any(|p| p.t != f.t))
}

/// The planar part of a mounting pose (x, y, yaw).
fn planar(p: &Se3) -> Se2 {
    let t = p.translation();
    let r = p.rotation().matrix();
    Se2::new(t.x, t.y, r[(1, 0)].atan2(r[(0, 0)]))
}

/// `(Ω⁻¹ + diag(floor²))⁻¹`: the information with a floor on its covariance. `Ω` is positive
/// definite (checked by the caller); with a zero floor it is returned unchanged.
fn with_floor(information: &DMatrix<f64>, floor: &[f64; 3]) -> DMatrix<f64> {
    if floor.iter().all(|s| *s == 0.0) {
        return information.clone();
    }
    let Some(cov) = information.clone().cholesky().map(|c| c.inverse()) else {
        return information.clone();
    };
    let cov = cov
        + DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(3, floor.iter().map(|s| s * s)));
    match cov.clone().cholesky().map(|c| c.inverse()) {
        Some(info) => (&info + info.transpose()) * 0.5,
        None => information.clone(),
    }
}

/// The same pose rebuilt from `(x, y, θ)`, so that its rotation is exactly unit-norm again
/// (composition does not renormalise `(cos θ, sin θ)`, and a pose that lost its norm would
/// scale every translation composed onto it).
fn renormalised(p: &Se2) -> Se2 {
    let v = p.to_xytheta();
    Se2::new(v.x, v.y, v.z)
}

fn finite(p: &Se2) -> bool {
    p.to_xytheta().iter().all(|v| v.is_finite())
}

impl<O, L, G, F, D, I> Pipeline<O, L, G, F, D, I>
where
    O: LaserOdometry<Point = Point2<f64>, Pose = Se2>,
    L: LoopCloser<Point = Point2<f64>, Pose = Se2>,
    G: GraphOptimizer,
    F: PoseGraphFactors,
    D: SweepDeskewer,
    I: InertialFactors,
{
    /// A pipeline with `config` over `stages`; errors on invalid configuration and on a
    /// variant whose stages are not wired yet (CBMeMBer).
    pub fn new(
        config: PipelineConfig,
        stages: Stages<O, L, G, F, D, I>,
    ) -> Result<Self, PipelineError> {
        config.validate()?;
        let switches = config.variant.switches();
        if switches.cbmember {
            return Err(PipelineError::StageNotWired {
                variant: config.variant.name(),
                stage: "the CBMeMBer filter",
            });
        }
        let loop_kernel = config.loop_kernel()?;
        let odometry_track = OdometryTrack::new(config.motion.max_odometry_gap_s);
        let inertial = switches.imu_preintegration.then(|| Inertial::new(config.imu.clone()));
        Ok(Self {
            config,
            loop_kernel,
            stages,
            graph: KeyframeGraph::new(),
            scans: Vec::new(),
            summary: RunSummary::default(),
            odometry_track,
            pending: VecDeque::new(),
            events: 0,
            first_time: None,
            last_time: None,
            previous_odom: None,
            last_keyframe_odom: None,
            drift_covariance: Matrix3::zeros(),
            factor_graph: FactorGraph::new(),
            values: Values::new(),
            edges_in_factor_graph: 0,
            last_step: None,
            recent_scans: VecDeque::new(),
            velocity: None,
            knots: Vec::new(),
            deskewed: Vec::new(),
            inertial,
            imu_poses: Vec::new(),
            previous_stamp: None,
            local_keyframes: VecDeque::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }
    /// The counts so far.
    pub fn summary(&self) -> &RunSummary {
        &self.summary
    }
    /// The stages (for inspection).
    pub fn stages(&self) -> &Stages<O, L, G, F, D, I> {
        &self.stages
    }
    /// Bytes the pipeline itself holds (not its stages'): the keyframe graph
    /// ([`KeyframeGraph::heap_bytes`]), the per-scan poses and times, and the factor graph and
    /// values the optimiser is given (each factor and variable counted by its own size, plus
    /// a noise model of `d × d` information and square root per factor). Linear in keyframes,
    /// scans and edges: no keyframe's points are copied per closure or per optimisation.
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        let factors: usize = self
            .factor_graph
            .factors()
            .iter()
            .map(|f| {
                let d = f.residual_dim();
                size_of::<Box<dyn slam_core::Factor>>()
                    + std::mem::size_of_val(f.as_ref())
                    + 2 * d * d * size_of::<f64>()
            })
            .sum();
        let values = self.values.len() * (size_of::<Se2>() + 4 * size_of::<usize>());
        self.graph.heap_bytes()
            + self.scans.capacity() * size_of::<ScanPose>()
            + self.summary.scan_times_ms.capacity() * size_of::<f32>()
            + factors
            + values
    }

    /// Runs a whole stream (for example a [`merge_streams`](crate::merge_streams) result)
    /// and returns the output; `on_event` is called after each event with the event's time
    /// (for a progress bar).
    pub fn run<E>(
        self,
        events: impl IntoIterator<Item = Result<SensorEvent, E>>,
        on_event: impl FnMut(Timestamp),
    ) -> Result<PipelineOutput, PipelineError>
    where
        E: std::error::Error + Send + Sync + 'static,
    {
        self.run_with_stages(events, on_event).map(|(output, _)| output)
    }

    /// [`Pipeline::run`], also handing back the stages (for their own statistics).
    pub fn run_with_stages<E>(
        mut self,
        events: impl IntoIterator<Item = Result<SensorEvent, E>>,
        mut on_event: impl FnMut(Timestamp),
    ) -> Result<Finished<O, L, G, F, D, I>, PipelineError>
    where
        E: std::error::Error + Send + Sync + 'static,
    {
        for item in events {
            let event = item
                .map_err(|e| PipelineError::Source { index: self.events, source: Box::new(e) })?;
            let t = event.time();
            self.push(event)?;
            on_event(t);
        }
        self.finish_with_stages()
    }

    /// Consumes one event. Events must come in non-decreasing time order.
    pub fn push(&mut self, event: SensorEvent) -> Result<(), PipelineError> {
        let index = self.events;
        let t = event.time();
        if let Some(prev) = self.last_time
            && t < prev
        {
            return Err(PipelineError::BackInTime { index, kind: event.kind(), prev, got: t });
        }
        self.events += 1;
        self.summary.events = self.events;
        self.first_time.get_or_insert(t);
        self.last_time = Some(t);
        match event {
            SensorEvent::Scan(scan) => {
                validate_scan(index, &scan)?;
                // a sweep to be deskewed with odometry waits for readings up to its last point
                let last_point = time_extent(&scan).1;
                let end = match self.config.deskew.motion {
                    DeskewMotion::Auto => last_point,
                    DeskewMotion::ConstantVelocity | DeskewMotion::Off => scan.scan.stamp,
                };
                let waits = self.config.motion.use_wheel_odometry
                    && (scan.odom_from_base.is_none() || end > scan.scan.stamp)
                    && !self.odometry_track.is_empty()
                    && self.odometry_track.latest().is_some_and(|l| l < end);
                // an IMU variant waits for the samples over the sweep (once there are any)
                let imu_end = self.inertial.as_ref().map(|_| last_point);
                let waits_imu = match (&self.inertial, imu_end) {
                    (Some(i), Some(e)) => i.latest().is_some_and(|l| l < e),
                    _ => false,
                };
                if waits || waits_imu || !self.pending.is_empty() {
                    self.pending.push_back(Pending { index, scan, end, imu_end });
                } else {
                    self.process_scan(&scan)?;
                }
            }
            SensorEvent::Odometry(o) => {
                if !finite(&o.odom_from_base) {
                    return Err(PipelineError::BadEvent {
                        index,
                        stamp: o.t,
                        what: format!("non-finite odometry pose {:?}", o.odom_from_base),
                    });
                }
                self.odometry_track.push(o.t, o.odom_from_base);
            }
            SensorEvent::Imu(sample) => {
                self.summary.imu_samples += 1;
                if let Some(inertial) = &mut self.inertial {
                    inertial.push(index, sample)?;
                }
            }
            // Detections and position fixes are for stages not wired yet (CBMeMBer); the
            // variants without it do not use them.
            SensorEvent::Detections(_) | SensorEvent::Position(_) => {}
        }
        self.flush_pending(t, false)
    }

    /// Processes the pending scans that odometry now covers, or that waited too long
    /// (or all, at the end).
    fn flush_pending(&mut self, now: Timestamp, all: bool) -> Result<(), PipelineError> {
        while let Some(front) = self.pending.front() {
            let stamp = front.scan.scan.stamp;
            let odometry_covered = self.odometry_track.latest().is_some_and(|l| l >= front.end);
            let imu_covered = match (&self.inertial, front.imu_end) {
                (Some(i), Some(e)) => i.latest().is_some_and(|l| l >= e),
                _ => true,
            };
            // covered by both; in an IMU variant, odometry that never came does not hold a
            // scan back (it did not make it wait)
            let odometry_covered =
                odometry_covered || (self.inertial.is_some() && self.odometry_track.is_empty());
            let covered = odometry_covered && imu_covered;
            let max_wait_s = self
                .config
                .motion
                .max_odometry_wait_s
                .max(self.inertial.as_ref().map_or(0.0, Inertial::max_wait_s));
            let waited = now.seconds_since(stamp) > max_wait_s;
            if !(covered || waited || all) {
                break;
            }
            let Some(p) = self.pending.pop_front() else { break };
            let _ = p.index;
            self.process_scan(&p.scan)?;
        }
        Ok(())
    }

    /// Finishes the run: processes waiting scans and returns the output.
    pub fn finish(self) -> Result<PipelineOutput, PipelineError> {
        self.finish_with_stages().map(|(output, _)| output)
    }

    /// [`Pipeline::finish`], also handing back the stages (for their own statistics).
    pub fn finish_with_stages(mut self) -> Result<Finished<O, L, G, F, D, I>, PipelineError> {
        let now = self.last_time.unwrap_or(Timestamp::from_nanos(0));
        self.flush_pending(now, true)?;
        if self.scans.is_empty() {
            return Err(PipelineError::NoScans);
        }
        if self.config.variant.switches().pgo && self.stages.optimizer.is_incremental() {
            // iterate the incremental solution to its fixed point
            for _ in 0..self.config.graph.final_iterations {
                let summary = self.optimize(now, false)?;
                if summary.converged() {
                    break;
                }
            }
        }
        self.summary.duration_s = match (self.first_time, self.last_time) {
            (Some(a), Some(b)) => b.seconds_since(a),
            _ => 0.0,
        };
        self.summary.keyframes = self.graph.keyframes().len();
        self.summary.loop_closures = self.graph.n_loops();
        let inertial = match &self.inertial {
            Some(i) => Some(i.output(&self.values)?),
            None => None,
        };
        let output = PipelineOutput {
            variant: self.config.variant,
            graph: self.graph,
            scans: self.scans,
            summary: self.summary,
            inertial,
        };
        Ok((output, self.stages))
    }

    fn odom_pose_at(&self, scan: &ScanEvent) -> Option<Se2> {
        if !self.config.motion.use_wheel_odometry {
            return None;
        }
        scan.odom_from_base.or_else(|| self.odometry_track.pose_at(scan.scan.stamp))
    }

    fn process_scan(&mut self, scan: &ScanEvent) -> Result<(), PipelineError> {
        let clock = Instant::now();
        let out = self.process_scan_inner(scan);
        self.summary.scan_times_ms.push((clock.elapsed().as_secs_f64() * 1e3) as f32);
        out
    }

    fn process_scan_inner(&mut self, scan: &ScanEvent) -> Result<(), PipelineError> {
        let stamp = scan.scan.stamp;
        let base_from_sensor = planar(&scan.base_from_sensor);
        let odom = self.odom_pose_at(scan);
        let extent = time_extent(scan);
        let imu_poses = self.propagate_imu(scan, extent.1)?;
        let points = self.deskewed_points(scan, extent, &base_from_sensor, imu_poses)?;
        self.odometry_track.forget_before(stamp);
        let guess = match (self.previous_odom, odom) {
            (Some(prev), Some(now)) => Some(sensor_motion(&prev, &now, &base_from_sensor)),
            _ => None,
        };
        self.previous_odom = odom;
        if guess.is_some() {
            self.summary.odometry_guesses += 1;
        }
        // the IMU's relative motion since the previous scan: its rotation with the wheels'
        // translation when both exist (the gyro knows the turn better, the wheels the distance)
        let imu_guess = match (imu_poses, self.previous_stamp) {
            (true, Some(prev)) => pose_on(&self.imu_poses, prev)
                .zip(pose_on(&self.imu_poses, stamp))
                .map(|(a, b)| planar(&a.between(&b))),
            _ => None,
        };
        self.previous_stamp = Some(stamp);
        let guess = match (guess, imu_guess) {
            (Some(w), Some(i)) => {
                let t = w.translation();
                Some(Se2::new(t.x, t.y, i.angle_rad()))
            }
            (None, Some(i)) => Some(i),
            (g, None) => g,
        };
        if imu_guess.is_some() {
            self.summary.imu_guesses += 1;
        }
        let update = self
            .stages
            .odometry
            .process(stamp, &points, guess.as_ref())
            .map_err(|e| stage_err("laser odometry", stamp)(Box::new(e)))?;
        self.summary.scans += 1;
        let registered = update.registration.is_some();
        if !registered && !self.scans.is_empty() {
            self.summary.fallbacks += 1;
        }
        let pose = renormalised(&update.world_from_sensor);
        if !finite(&pose) {
            return Err(PipelineError::Stage {
                stage: "laser odometry",
                stamp,
                source: format!("non-finite pose {pose:?}").into(),
            });
        }
        self.record_velocity(stamp, pose);
        let first = self.graph.keyframes().is_empty();
        if first || update.keyframe {
            let points32: Vec<[f32; 2]> = points.iter().map(|p| [p.x as f32, p.y as f32]).collect();
            let id = match (self.graph.last().cloned(), self.last_keyframe_odom) {
                (Some(last), Some(last_odom)) => {
                    let measured = last_odom.between(&pose);
                    let fallback = self.fallback_information();
                    // The step is known at least as well as the motion model knows it
                    // (`odometry_sigmas`) in every direction, also those a corridor leaves the
                    // registration blind to (its information is zero there: the pose kept the
                    // motion guess); then the floor on its covariance.
                    let scale = self.config.graph.odometry_information_scale;
                    let info = update
                        .registration
                        .as_ref()
                        .filter(|r| {
                            r.information.shape() == (3, 3)
                                && r.information.iter().all(|v| v.is_finite())
                        })
                        .map(|r| &r.information * scale + &fallback)
                        .filter(|m| slam_core::NoiseModel::from_information(m.clone()).is_ok());
                    let (info, scale) = match info {
                        Some(m) => (with_floor(&m, &self.config.graph.odometry_sigma_floor), 1.0),
                        None => (fallback, 1.0),
                    };
                    self.graph.add_odometry_edge(last.id, measured, &info, scale)?;
                    // IMU variants: the front end registered this scan against its local map,
                    // so its pose is measured relative to each keyframe there, not only to the
                    // last; without those edges the IMU bends the chain within the edges'
                    // covariance. They share one edge's information: with the registration's
                    // full information each (their correlation ignored) the graph grows so
                    // sure of itself that the loop closer finds almost every closure redundant
                    // (sim:office 120 s: 3 closures, ATE 0.0081 m; shared: 11, 0.0083 m;
                    // without the edges 57, 0.0153 m).
                    let older = self.config.imu.local_map_edges.saturating_sub(1);
                    if self.inertial.is_some() && older > 0 {
                        let pairs: Vec<(u64, Se2)> = self
                            .local_keyframes
                            .iter()
                            .rev()
                            .skip(1)
                            .take(older)
                            .map(|(id, p)| (*id, p.between(&pose)))
                            .collect();
                        let share = 1.0 / pairs.len().max(1) as f64;
                        for (from, measured) in pairs {
                            self.graph.add_local_edge(
                                from,
                                last.id + 1,
                                measured,
                                &info,
                                scale * share,
                            )?;
                        }
                    }
                    let covariance = self.propagate_drift(&measured, &(info * scale));
                    self.last_step = Some(PendingStep { from: last.id, measured, covariance });
                    let world = last.world_from_sensor.compose(&measured);
                    self.graph.add_keyframe(stamp, world, points32)
                }
                _ => self.graph.add_keyframe(stamp, pose, points32),
            };
            if let Some(inertial) = &mut self.inertial {
                let world = self.graph.keyframes()[id as usize].world_from_sensor;
                inertial.add_keyframe(
                    id,
                    stamp,
                    &world,
                    &scan.base_from_sensor.inverse(),
                    &self.stages.factors,
                    &mut self.stages.imu,
                    &mut self.factor_graph,
                    &mut self.values,
                )?;
            }
            self.last_keyframe_odom = Some(pose);
            self.local_keyframes.push_back((id, pose));
            if self.local_keyframes.len() > 32 {
                self.local_keyframes.pop_front();
            }
            self.scans.push(ScanPose {
                stamp,
                keyframe: id,
                keyframe_from_sensor: Se2::identity(),
                base_from_sensor,
                registered,
            });
            if self.config.variant.switches().pgo {
                let optimized = self.close_loops(id, stamp, &points)?;
                if !optimized && self.stages.optimizer.is_incremental() && id > 0 {
                    self.optimize(stamp, false)?;
                }
            }
        } else {
            let (Some(kf), Some(kf_odom)) = (self.graph.last(), self.last_keyframe_odom) else {
                return Err(PipelineError::Stage {
                    stage: "keyframe bookkeeping",
                    stamp,
                    source: "a scan before the first keyframe".into(),
                });
            };
            self.scans.push(ScanPose {
                stamp,
                keyframe: kf.id,
                keyframe_from_sensor: kf_odom.between(&pose),
                base_from_sensor,
                registered,
            });
        }
        Ok(())
    }

    /// IMU variants: the sensor poses propagated from the latest keyframe's estimate to the
    /// scan's sweep end `end`, into `imu_poses`; whether there are any.
    fn propagate_imu(&mut self, scan: &ScanEvent, end: Timestamp) -> Result<bool, PipelineError> {
        let Some(inertial) = &mut self.inertial else { return Ok(false) };
        inertial.sensor_poses(
            &mut self.stages.imu,
            end,
            &scan.base_from_sensor,
            &mut self.imu_poses,
        )
    }

    /// The scan's points, deskewed to its stamp when it carries per-point times (module
    /// [`config`](crate::config)'s `[deskew]`), in the plane. `(lo, hi)`: its [`time_extent`];
    /// `imu_poses`: the IMU's sensor poses over the sweep are in `self.imu_poses`.
    fn deskewed_points(
        &mut self,
        scan: &ScanEvent,
        (lo, hi): (Timestamp, Timestamp),
        base_from_sensor: &Se2,
        imu_poses: bool,
    ) -> Result<Vec<Point2<f64>>, PipelineError> {
        let planar_points = |points: &mut dyn Iterator<Item = Point3<f64>>| {
            points.map(|p| Point2::new(p.x, p.y)).collect::<Vec<_>>()
        };
        let as_measured = || planar_points(&mut scan.scan.points.iter().map(|p| p.p_in_sensor));
        let counts = &mut self.summary.deskew;
        if !has_point_times(scan) {
            counts.no_times += 1;
            return Ok(as_measured());
        }
        let mode = self.config.deskew.motion;
        if mode == DeskewMotion::Off {
            counts.off += 1;
            return Ok(as_measured());
        }
        let stamp = scan.scan.stamp;
        self.knots.clear();
        // the IMU: its propagated poses cover the sweep when they start at or before it
        if mode == DeskewMotion::Auto
            && imu_poses
            && self.imu_poses.first().is_some_and(|k| k.t <= lo)
        {
            counts.imu += 1;
            self.stages
                .deskewer
                .deskew(&scan.scan, stamp, &self.imu_poses, &mut self.deskewed)
                .map_err(|e| stage_err("deskew", stamp)(Box::new(e)))?;
            return Ok(planar_points(&mut self.deskewed.iter().copied()));
        }
        // wheel odometry: the sensor's poses at the readings inside the sweep and at its ends
        if mode == DeskewMotion::Auto && self.config.motion.use_wheel_odometry {
            let (a, b) = (self.odometry_track.pose_at(lo), self.odometry_track.pose_at(hi));
            if let (Some(a), Some(b)) = (a, b) {
                let sensor = |p: &Se2| lifted(&p.compose(base_from_sensor));
                self.knots.push(StampedPose { t: lo, pose: sensor(&a) });
                for (t, p) in self.odometry_track.readings_between(lo, hi) {
                    self.knots.push(StampedPose { t, pose: sensor(&p) });
                }
                self.knots.push(StampedPose { t: hi, pose: sensor(&b) });
                counts.wheel_odometry += 1;
            }
        }
        if self.knots.is_empty() {
            let Some(xi) = self.velocity else {
                counts.no_motion += 1;
                return Ok(as_measured());
            };
            let at = |t: Timestamp| lifted(&Se2::exp(&(xi * t.seconds_since(stamp))));
            self.knots.push(StampedPose { t: lo, pose: at(lo) });
            self.knots.push(StampedPose { t: hi, pose: at(hi) });
            counts.constant_velocity += 1;
        }
        self.stages
            .deskewer
            .deskew(&scan.scan, stamp, &self.knots, &mut self.deskewed)
            .map_err(|e| stage_err("deskew", stamp)(Box::new(e)))?;
        Ok(planar_points(&mut self.deskewed.iter().copied()))
    }

    /// Records the front end's pose of a scan and updates the constant velocity: the mean
    /// twist from the newest recorded scan at least `velocity_baseline_s` and two scans
    /// older than this one (registration noise divided by a single scan period would feed
    /// back through the deskew into the next registration: an oscillation that grows).
    fn record_velocity(&mut self, stamp: Timestamp, pose: Se2) {
        let baseline_s = self.config.deskew.velocity_baseline_s;
        let n = self.recent_scans.len();
        let older = (0..n.saturating_sub(1))
            .rev()
            .map(|i| self.recent_scans[i])
            .find(|(t, _)| stamp.seconds_since(*t) >= baseline_s);
        self.velocity = older.and_then(|(t, p)| {
            let dt_s = stamp.seconds_since(t);
            (dt_s > 0.0).then(|| p.between(&pose).log() / dt_s)
        });
        self.recent_scans.push_back((stamp, pose));
        // keep what the next baseline can reach: everything younger than it, and one older
        while self.recent_scans.len() > 2
            && stamp.seconds_since(self.recent_scans[1].0) >= baseline_s
        {
            self.recent_scans.pop_front();
        }
    }

    fn fallback_information(&self) -> DMatrix<f64> {
        let s = self.config.graph.odometry_sigmas;
        DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            3,
            s.iter().map(|v| 1.0 / (v * v)),
        ))
    }

    /// Carries the drift covariance through an odometry step; returns the step's covariance.
    fn propagate_drift(&mut self, measured: &Se2, information: &DMatrix<f64>) -> Matrix3<f64> {
        let ad = measured.inverse().adjoint();
        let cov = information
            .clone()
            .cholesky()
            .map(|c| c.inverse())
            .map(|c| Matrix3::from_iterator(c.iter().copied()))
            .unwrap_or_else(Matrix3::zeros);
        self.drift_covariance = ad * self.drift_covariance * ad.transpose() + cov;
        cov
    }

    /// Searches closures of keyframe `id`, adds the usable ones and optimises if any was
    /// added (returns whether it optimised).
    fn close_loops(
        &mut self,
        id: u64,
        stamp: Timestamp,
        points: &[Point2<f64>],
    ) -> Result<bool, PipelineError> {
        let world = self.graph.keyframes()[id as usize].world_from_sensor;
        self.stages
            .loop_closer
            .add_keyframe(id, stamp, points, &world)
            .map_err(|e| stage_err("loop closer", stamp)(Box::new(e)))?;
        let drift = DMatrix::from_iterator(3, 3, self.drift_covariance.iter().copied());
        // the step to `id` is in the optimiser only once it was updated after it
        let step = self.last_step.filter(|s| s.from + 1 == id);
        let uncertainty = GraphUncertainty {
            optimizer: &self.stages.optimizer,
            keyframes: self.graph.keyframes(),
            query: id,
            step,
            fallback: &drift,
        };
        let closures = self
            .stages
            .loop_closer
            .detect(id, &uncertainty)
            .map_err(|e| stage_err("loop closer", stamp)(Box::new(e)))?;
        let mut added = false;
        for c in closures {
            let usable = c.information.shape() == (3, 3)
                && finite(&c.matched_from_query)
                && slam_core::NoiseModel::from_information(c.information.clone()).is_ok();
            let ok = usable
                && self.graph.add_loop_edge(
                    c.matched,
                    c.query,
                    c.matched_from_query,
                    &with_floor(
                        &(&c.information * self.config.graph.loop_information_scale),
                        &self.config.graph.loop_sigma_floor,
                    ),
                    1.0,
                )?;
            if ok {
                added = true;
            } else {
                self.summary.closures_skipped += 1;
            }
        }
        if added {
            self.optimize(stamp, true)?;
        }
        Ok(added)
    }

    /// Optimises the graph (with an incremental optimiser: updates it with the factors added
    /// since the last call); `closed`: a loop closure was added, so the latest keyframe is
    /// now held by the map and its drift starts again.
    fn optimize(
        &mut self,
        stamp: Timestamp,
        closed: bool,
    ) -> Result<OptimizationSummary, PipelineError> {
        self.graph.extend_factor_graph(
            &self.stages.factors,
            self.config.graph.prior_sigma,
            self.loop_kernel,
            stamp,
            &mut self.factor_graph,
            &mut self.values,
            &mut self.edges_in_factor_graph,
        )?;
        if !self.stages.optimizer.is_incremental() {
            // A batch solve starts from the keyframes' poses as they are (renormalised).
            for k in self.graph.keyframes() {
                self.values.update(crate::graph::keyframe_key(k.id), k.world_from_sensor)?;
            }
        }
        let summary = self
            .stages
            .optimizer
            .optimize(&self.factor_graph, &mut self.values)
            .map_err(|e| stage_err("pose-graph optimiser", stamp)(Box::new(e)))?;
        let moved = self.graph.update_from(&self.values)?;
        if let Some(inertial) = &mut self.inertial {
            inertial.refresh(&self.values)?;
        }
        self.summary.optimizations += 1;
        self.summary.last_optimization = Some(summary.clone());
        self.stages.loop_closer.update_poses(&moved);
        if let (Some(last), Some(last_odom)) = (self.graph.last(), self.last_keyframe_odom) {
            let corrected_from_world = last.world_from_sensor.compose(&last_odom.inverse());
            self.stages.odometry.correct(&corrected_from_world);
            for (_, p) in &mut self.recent_scans {
                *p = corrected_from_world.compose(p);
            }
            for (_, p) in &mut self.local_keyframes {
                *p = corrected_from_world.compose(p);
            }
            self.last_keyframe_odom = Some(last.world_from_sensor);
        }
        if closed {
            // The map now holds the latest keyframe: its drift relative to it starts again.
            self.drift_covariance = Matrix3::zeros();
        }
        Ok(summary)
    }
}

fn validate_scan(index: usize, scan: &ScanEvent) -> Result<(), PipelineError> {
    let stamp = scan.scan.stamp;
    if scan.scan.is_empty() {
        return Err(PipelineError::EmptyScan { stamp, index });
    }
    if scan.beams < scan.scan.len() {
        return Err(PipelineError::BadEvent {
            index,
            stamp,
            what: format!(
                "the scan has {} points but only {} beams; beams counts every beam fired",
                scan.scan.len(),
                scan.beams
            ),
        });
    }
    if let Some(i) =
        scan.scan.points.iter().position(|p| p.p_in_sensor.iter().any(|v| !v.is_finite()))
    {
        return Err(PipelineError::BadEvent {
            index,
            stamp,
            what: format!("point {i} is not finite"),
        });
    }
    if !finite(&planar(&scan.base_from_sensor)) {
        return Err(PipelineError::BadEvent {
            index,
            stamp,
            what: "the sensor's mounting pose is not finite".into(),
        });
    }
    if let Some(o) = &scan.odom_from_base
        && !finite(o)
    {
        return Err(PipelineError::BadEvent {
            index,
            stamp,
            what: format!("the embedded odometry pose {o:?} is not finite"),
        });
    }
    Ok(())
}
