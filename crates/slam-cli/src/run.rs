//! `slam run DATASET --out DIR`: the SLAM pipeline end to end (architecture.md §7).
//!
//! The dataset kind is detected from the content: `sim:NAME[:SECONDS[:SEED]]` is a built-in simulated
//! scenario (no data needed; slam-sim's world, 120 s by default); a folder is a `slam sim`
//! folder (ATE against its `groundtruth.tum`); any other file is a CARMEN log (plain, gzip or
//! bzip2). The stages are chosen here,
//! in the composition root: the front end and loop closer, pgo-core's optimiser and its SE(2)
//! factors. Writes `DIR/trajectory.tum` (the base pose of every scan, stamped with the scan's
//! stamp: CARMEN's `ipc_timestamp`), `DIR/graph.g2o` (keyframes, odometry and loop edges),
//! `DIR/map.png` (+ `.svg`: the occupancy grid with the trajectory) and `DIR/config.toml` (the
//! configuration that ran). Progress goes to stderr.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use pgo_core::factors::{BetweenFactor, BodyVelocityFactor, PlanarTieFactor, PriorFactor};
use pgo_core::g2o::{
    Dimension, Edge, EdgeKind as G2oEdgeKind, G2oGraph, QuaternionSemantics, Vertex,
};
use pgo_core::{IncrementalOptimizer, IncrementalOptions, Optimizer, OptimizerOptions};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use slam_core::nalgebra::Vector3;
use slam_core::{
    Factor, GraphOptimizer, ImuBias, Key, LieGroup, NavState, NoiseModel, RobustKernel, ScanEvent,
    Se2, Se3, SensorEvent, So3, StampedPose, Timestamp, Trajectory,
};
use slam_pipeline::{
    Pipeline, PipelineConfig, PipelineOutput, PoseGraphFactors, Stages, Variant, merge_streams,
};

use crate::cli::{RunArgs, RunVariant};

/// The configuration file of `slam run` (TOML, every table optional, unknown keys refused):
/// `[pipeline]` is slam-pipeline's [`PipelineConfig`], `[lidar]` lidar-odometry's
/// `LidarConfig` (`[lidar.odometry]`, `[lidar.loop_closure]`), `[optimizer]` pgo-core's
/// iteration limit. `DIR/config.toml` of every run is such a file with every value written out.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct RunConfig {
    /// The pipeline.
    pub(crate) pipeline: PipelineConfig,
    /// The front end and the loop closer.
    pub(crate) lidar: lidar_odometry::LidarConfig,
    /// The back end.
    pub(crate) optimizer: OptimizerConfig,
    /// The IMU's noise model (IMU variants). Absent: the simulator's own for `sim:NAME`, else
    /// [`ImuModel::default`].
    pub(crate) imu: Option<ImuModel>,
}

/// The pre-integration scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum ImuScheme {
    /// GTSAM 4.3's default: the mean in the tangent space at the interval's start.
    Tangent,
    /// Forster et al. 2017: on the manifold.
    Manifold,
}

/// `[imu]`: the IMU's continuous-time noise model and mounting (imu-preint's parameters).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct ImuModel {
    /// Accelerometer white-noise density (m/s²/√Hz).
    pub(crate) accel_noise_density: f64,
    /// Gyroscope white-noise density (rad/s/√Hz).
    pub(crate) gyro_noise_density: f64,
    /// Accelerometer bias random-walk density (m/s³/√Hz).
    pub(crate) accel_bias_random_walk: f64,
    /// Gyroscope bias random-walk density (rad/s²/√Hz).
    pub(crate) gyro_bias_random_walk: f64,
    /// Integration noise density (m/s/√Hz, GTSAM's `integrationCovariance`).
    pub(crate) integration_sigma: f64,
    /// Gravity magnitude (m/s², along −z of the map).
    pub(crate) gravity_m_s2: f64,
    /// The scheme.
    pub(crate) scheme: ImuScheme,
    /// The IMU's position on the base (m).
    pub(crate) base_from_imu_xyz_m: [f64; 3],
    /// The IMU's orientation on the base: roll, pitch, yaw (rad, `R = Rz(yaw) Ry(pitch) Rx(roll)`).
    pub(crate) base_from_imu_rpy_rad: [f64; 3],
    /// Added to every IMU sample's time (s). Pre-integration holds a sample from its time to
    /// the next one's (a driver's integrated or averaged output); instantaneous readings,
    /// such as the simulator's, are centred on their period with `−½ / rate`. Applied to the
    /// built-in scenarios' stream (the others read as they are). Default 0.
    pub(crate) time_offset_s: f64,
}

impl Default for ImuModel {
    /// A consumer-grade MEMS IMU (the datasheet magnitudes of BMI055/BMI088/MPU-6000 class
    /// parts), level at the base's origin: conservative for better IMUs.
    fn default() -> Self {
        Self {
            accel_noise_density: 3.0e-3,
            gyro_noise_density: 3.0e-4,
            accel_bias_random_walk: 6.0e-3,
            gyro_bias_random_walk: 4.0e-5,
            integration_sigma: 1e-4,
            gravity_m_s2: 9.81,
            scheme: ImuScheme::Tangent,
            base_from_imu_xyz_m: [0.0; 3],
            base_from_imu_rpy_rad: [0.0; 3],
            time_offset_s: 0.0,
        }
    }
}

impl ImuModel {
    /// The simulator's IMU, as its configuration states it.
    fn of_sim(c: &slam_sim::ImuConfig) -> Self {
        Self {
            accel_noise_density: c.accel_noise_density,
            gyro_noise_density: c.gyro_noise_density,
            accel_bias_random_walk: c.accel_bias_random_walk,
            gyro_bias_random_walk: c.gyro_bias_random_walk,
            gravity_m_s2: c.gravity_m_s2,
            // instantaneous readings, centred on their period (χ² of the factor at the truth:
            // 50 without, 14 with, of 15 expected; slam-cli's tests/imu_graph.rs)
            time_offset_s: -0.5 / c.rate_hz,
            ..Self::default()
        }
    }
    /// imu-preint's stage for this model.
    fn stage(&self) -> Result<imu_preint::CombinedImuStage> {
        let [r, p, y] = self.base_from_imu_rpy_rad;
        let rotation = So3::exp(&Vector3::new(0.0, 0.0, y))
            .compose(&So3::exp(&Vector3::new(0.0, p, 0.0)))
            .compose(&So3::exp(&Vector3::new(r, 0.0, 0.0)));
        let [x, yy, z] = self.base_from_imu_xyz_m;
        let base_from_imu = Se3::new(rotation, Vector3::new(x, yy, z));
        let mut params = imu_preint::PreintegrationParams::z_up(
            self.gravity_m_s2,
            self.accel_noise_density,
            self.gyro_noise_density,
            self.integration_sigma,
        )
        .context("[imu]")?;
        if base_from_imu.log().norm() > 0.0 {
            params = params.with_body_from_sensor(base_from_imu).context("[imu]")?;
        }
        let params = imu_preint::CombinedParams::from_sigmas(
            params,
            self.accel_bias_random_walk,
            self.gyro_bias_random_walk,
        )
        .context("[imu]")?;
        let scheme = match self.scheme {
            ImuScheme::Tangent => imu_preint::Scheme::Tangent,
            ImuScheme::Manifold => imu_preint::Scheme::Manifold,
        };
        Ok(imu_preint::CombinedImuStage::new(params, scheme))
    }
}

/// Which of pgo-core's optimisers the back end uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum OptimizerKind {
    /// Levenberg–Marquardt on the whole graph after every accepted loop closure.
    Batch,
    /// pgo-core's incremental smoother (iSAM2's algorithm): an update at every keyframe and
    /// every closure, iterated to convergence at the end of the run.
    Incremental,
}

/// pgo-core's settings for the back end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(crate) struct OptimizerConfig {
    /// The optimiser. Default `incremental` (on the shared logs it matches or beats `batch`
    /// in accuracy: crate README).
    pub(crate) kind: OptimizerKind,
    /// Levenberg–Marquardt iteration limit per optimisation (`batch`). Default 20.
    pub(crate) max_iterations: usize,
    /// `incremental`: a variable whose step exceeds this (m, rad) is relinearised. Default
    /// pgo-core's, 0.05.
    pub(crate) relinearize_threshold: f64,
    /// `incremental`: the relinearisation test runs every this many updates. Default
    /// pgo-core's, 10.
    pub(crate) relinearize_skip: usize,
    /// `incremental`: back-substitution stops where no variable moved by more than this (m,
    /// rad). Default pgo-core's, 1e-5.
    pub(crate) wildfire_threshold: f64,
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        let inc = IncrementalOptions::default();
        Self {
            kind: OptimizerKind::Incremental,
            max_iterations: 20,
            relinearize_threshold: inc.relinearize_threshold,
            relinearize_skip: inc.relinearize_skip,
            wildfire_threshold: inc.wildfire_threshold,
        }
    }
}

/// The back end chosen by [`OptimizerConfig::kind`].
#[derive(Debug)]
pub(crate) enum Backend {
    /// Batch Levenberg–Marquardt.
    Batch(Optimizer),
    /// The incremental smoother.
    Incremental(Box<IncrementalOptimizer>),
}

impl Backend {
    pub(crate) fn new(config: &OptimizerConfig) -> Result<Self> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !ok(config.relinearize_threshold) || !ok(config.wildfire_threshold) {
            bail!(
                "optimizer.relinearize_threshold and optimizer.wildfire_threshold must be \
                 non-negative and finite (got {} and {})",
                config.relinearize_threshold,
                config.wildfire_threshold
            );
        }
        Ok(match config.kind {
            OptimizerKind::Batch => Backend::Batch(Optimizer::new(OptimizerOptions {
                max_iterations: config.max_iterations,
                ..OptimizerOptions::default()
            })),
            OptimizerKind::Incremental => {
                Backend::Incremental(Box::new(IncrementalOptimizer::new(IncrementalOptions {
                    relinearize_threshold: config.relinearize_threshold,
                    relinearize_skip: config.relinearize_skip.max(1),
                    wildfire_threshold: config.wildfire_threshold,
                })))
            }
        })
    }
}

impl GraphOptimizer for Backend {
    type Error = pgo_core::PgoError;
    fn optimize(
        &mut self,
        graph: &slam_core::FactorGraph,
        values: &mut slam_core::Values,
    ) -> Result<slam_core::stages::OptimizationSummary, Self::Error> {
        match self {
            Backend::Batch(o) => o.optimize(graph, values),
            Backend::Incremental(o) => o.optimize(graph, values),
        }
    }
    fn is_incremental(&self) -> bool {
        matches!(self, Backend::Incremental(_))
    }
    fn joint_marginal(
        &self,
        keys: &[slam_core::KeyId],
    ) -> Result<Option<slam_core::nalgebra::DMatrix<f64>>, Self::Error> {
        match self {
            Backend::Batch(o) => o.joint_marginal(keys),
            Backend::Incremental(o) => GraphOptimizer::joint_marginal(o.as_ref(), keys),
        }
    }
}

/// pgo-core's SE(2) factors behind slam-pipeline's factor trait.
#[derive(Debug, Default)]
pub(crate) struct PgoFactors;

impl PoseGraphFactors for PgoFactors {
    type Error = slam_core::FactorError;
    fn between(
        &self,
        from: Key<Se2>,
        to: Key<Se2>,
        measured: Se2,
        noise: NoiseModel,
        kernel: RobustKernel,
    ) -> Result<Box<dyn Factor>, Self::Error> {
        Ok(Box::new(BetweenFactor::new(from, to, measured, noise)?.with_kernel(kernel)))
    }
    fn prior(
        &self,
        key: Key<Se2>,
        prior: Se2,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, Self::Error> {
        Ok(Box::new(PriorFactor::new(key, prior, noise)?))
    }
    fn planar_tie(
        &self,
        planar: Key<Se2>,
        state: Key<NavState>,
        planar_from_body: Se3,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, Self::Error> {
        Ok(Box::new(PlanarTieFactor::new(planar, state, planar_from_body, noise)?))
    }
    fn nav_prior(
        &self,
        key: Key<NavState>,
        prior: NavState,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, Self::Error> {
        Ok(Box::new(PriorFactor::new(key, prior, noise)?))
    }
    fn body_velocity(
        &self,
        key: Key<NavState>,
        measured: Vector3<f64>,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, Self::Error> {
        Ok(Box::new(BodyVelocityFactor::new(key, measured, noise)?))
    }
    fn bias_prior(
        &self,
        key: Key<ImuBias>,
        prior: ImuBias,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, Self::Error> {
        Ok(Box::new(PriorFactor::new(key, prior, noise)?))
    }
}

/// Where the events come from.
enum Source {
    /// A built-in scenario, simulated sweep by sweep as the pipeline consumes it (a long run
    /// holds no more than its own state), its ground truth recorded on the way.
    Sim { name: String, sim: Box<slam_sim::Simulation> },
    /// A CARMEN log, streamed.
    Carmen(PathBuf),
    /// A `slam sim` folder, streamed, with its ground truth.
    Folder(PathBuf),
}

fn se3_of(p: &Se2) -> Se3 {
    let t = p.translation();
    Se3::new(So3::exp(&Vector3::new(0.0, 0.0, p.angle_rad())), Vector3::new(t.x, t.y, 0.0))
}

/// A built-in scenario `sim:NAME[:SECONDS[:SEED]]`: the scans (sensor = body), the wheel odometry and
/// the IMU of slam-sim, merged into one stream, and the true body poses at the scan stamps.
fn simulated(spec: &str) -> Result<Source> {
    let mut parts = spec.splitn(3, ':');
    let name = parts.next().unwrap_or_default();
    let duration_s: f64 = match parts.next() {
        Some(s) => s
            .parse()
            .with_context(|| format!("`{s}` in `sim:{spec}` is not a duration in seconds"))?,
        None => 120.0,
    };
    let seed: u64 = match parts.next() {
        Some(s) => s.parse().with_context(|| {
            format!("`{s}` in `sim:{spec}` is not a seed (an unsigned integer)")
        })?,
        None => 1,
    };
    let scenario: slam_sim::Scenario = name.parse()?;
    let sim = slam_sim::Simulation::new(slam_sim::SimConfig {
        duration_s,
        ..slam_sim::SimConfig::new(scenario, seed)
    })?;
    Ok(Source::Sim { name: scenario.name().to_owned(), sim: Box::new(sim) })
}

/// The simulation's scans (sensor = body), wheel odometry and IMU samples merged into one
/// stream, each scan and IMU sample simulated when the stream reaches it; the true body pose at
/// each scan's stamp is pushed into `truth`.
fn simulated_events<'a>(
    sim: &'a slam_sim::Simulation,
    truth: &'a std::cell::RefCell<Vec<StampedPose<Se3>>>,
    imu_time_offset_s: f64,
) -> impl Iterator<Item = Result<SensorEvent, slam_pipeline::MergeError<slam_sim::SimError>>> + 'a {
    let offset_ns = (imu_time_offset_s * 1e9).round() as i64;
    let max_range_m = sim.config().lidar.max_range_m;
    type Stream<'s> = Box<dyn Iterator<Item = Result<SensorEvent, slam_sim::SimError>> + 's>;
    let scans: Stream<'a> = Box::new((0..sim.n_sweeps()).map(move |i| {
        let sweep = sim.sweep(i)?;
        let scan = sweep.to_timed_scan()?;
        truth.borrow_mut().push(StampedPose {
            t: scan.stamp,
            pose: se3_of(&sim.route().state_at(scan.stamp).world_from_body),
        });
        Ok(SensorEvent::Scan(ScanEvent {
            beams: sweep.beams.len(),
            scan,
            base_from_sensor: Se3::identity(),
            max_range_m,
            odom_from_base: None,
        }))
    }));
    let odometry: Stream<'a> =
        Box::new(sim.odometry().into_iter().map(|r| Ok(SensorEvent::Odometry(r.odometry))));
    let imu: Stream<'a> = Box::new(sim.imu_stream().map(move |r| {
        let t = Timestamp::from_nanos(r.sample.t.as_nanos() + offset_ns);
        Ok(SensorEvent::Imu(slam_core::ImuSample { t, ..r.sample }))
    }));
    merge_streams([scans, odometry, imu])
}

fn source(dataset: &str) -> Result<Source> {
    if let Some(spec) = dataset.strip_prefix("sim:") {
        return simulated(spec);
    }
    let path = PathBuf::from(dataset);
    if path.is_dir() {
        return Ok(Source::Folder(path));
    }
    if !path.is_file() {
        bail!(
            "{}: no such file (give a CARMEN log, a slam-sim folder or sim:NAME)",
            path.display()
        );
    }
    Ok(Source::Carmen(path))
}

/// A variant the dataset cannot run: it lacks a stream the variant needs (`slam run` exits 2).
#[derive(Debug)]
pub(crate) struct MissingStream {
    /// The dataset as given.
    pub dataset: String,
    /// The variant.
    pub variant: &'static str,
    /// The missing stream.
    pub stream: &'static str,
    /// Why the dataset has none.
    pub why: &'static str,
}

impl std::fmt::Display for MissingStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: the variant {} needs {}, and this dataset has none ({}); run lloa or lloa-pgo \
             on it, or give a dataset with that stream",
            self.dataset, self.variant, self.stream, self.why
        )
    }
}

impl std::error::Error for MissingStream {}

/// Refuses a variant that needs a stream the source cannot give, before anything runs.
fn check_streams(dataset: &str, source: &Source, variant: Variant) -> Result<()> {
    if !variant.switches().imu_preintegration {
        return Ok(());
    }
    let why = match source {
        Source::Sim { .. } => return Ok(()),
        Source::Carmen(_) => "CARMEN logs carry no IMU messages",
        Source::Folder(path) if !path.join("imu.csv").is_file() => "the folder has no imu.csv",
        Source::Folder(_) => return Ok(()),
    };
    Err(MissingStream {
        dataset: dataset.to_owned(),
        variant: variant.name(),
        stream: "an IMU stream",
        why,
    }
    .into())
}

fn variant_of(v: RunVariant) -> Variant {
    match v {
        RunVariant::Lloa => Variant::Lloa,
        RunVariant::LloaPgo => Variant::LloaPgo,
        RunVariant::LloaImupiPgo => Variant::LloaImupiPgo,
        RunVariant::LloaPgoCbmember => Variant::LloaPgoCbmember,
        RunVariant::LloaImupiPgoCbmember => Variant::LloaImupiPgoCbmember,
    }
}

fn load_config(args: &RunArgs) -> Result<RunConfig> {
    let mut config: RunConfig = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            toml::from_str(&text).with_context(|| format!("{}", path.display()))?
        }
        None => RunConfig::default(),
    };
    if let Some(v) = args.variant {
        config.pipeline.variant = variant_of(v);
    }
    config.pipeline.validate()?;
    config.lidar.validate()?;
    Ok(config)
}

fn progress_bar(total_s: Option<f64>) -> indicatif::ProgressBar {
    let bar = match total_s {
        Some(s) => indicatif::ProgressBar::new((s * 10.0).ceil().max(1.0) as u64),
        None => indicatif::ProgressBar::new_spinner(),
    };
    bar.set_draw_target(indicatif::ProgressDrawTarget::stderr_with_hz(4));
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "slam run {bar:40} {percent:>3}% of the data, {elapsed} elapsed, eta {eta} {msg}",
    ) {
        bar.set_style(style);
    }
    bar
}

/// Runs the command; returns the JSON report.
pub(crate) fn run(args: &RunArgs) -> Result<Value> {
    let config = load_config(args)?;
    let source = source(&args.dataset)?;
    check_streams(&args.dataset, &source, config.pipeline.variant)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mut config = config;
    if config.imu.is_none() {
        config.imu = Some(match &source {
            Source::Sim { sim, .. } => ImuModel::of_sim(&sim.config().imu),
            _ => ImuModel::default(),
        });
    }
    let imu_model = config.imu.clone().unwrap_or_default();
    let stages = Stages {
        odometry: lidar_odometry::LidarOdometry::new(config.lidar.odometry.clone())?,
        loop_closer: lidar_odometry::LoopDetector::new(config.lidar.loop_closure.clone())?,
        optimizer: Backend::new(&config.optimizer)?,
        factors: PgoFactors,
        deskewer: deskew::KnotDeskewer::default(),
        imu: imu_model.stage()?,
    };
    let pipeline = Pipeline::new(config.pipeline.clone(), stages)?;
    let started = Instant::now();
    let ((output, stages), truth, name) = match source {
        Source::Sim { name, sim } => {
            let bar = progress_bar(Some(sim.config().duration_s));
            let truth = std::cell::RefCell::new(Vec::with_capacity(sim.n_sweeps()));
            let mut t0 = None;
            let events = simulated_events(&sim, &truth, imu_model.time_offset_s);
            let out = pipeline.run_with_stages(events, |t| {
                let t0 = *t0.get_or_insert(t);
                bar.set_position((t.seconds_since(t0) * 10.0) as u64);
            });
            bar.finish_and_clear();
            let out = out.context("running the simulation")?;
            (out, Some(Trajectory::from_poses(truth.into_inner())?), format!("sim:{name}"))
        }
        Source::Carmen(path) => {
            let events = slam_datasets::carmen_events(&path, Default::default())
                .with_context(|| format!("opening {}", path.display()))?;
            let bar = progress_bar(None);
            let mut t0 = None;
            let out = pipeline.run_with_stages(events, |t| {
                let t0 = *t0.get_or_insert(t);
                bar.set_message(format!("{:.0} s of data", t.seconds_since(t0)));
                bar.tick();
            });
            bar.finish_and_clear();
            (
                out.with_context(|| format!("running on {}", path.display()))?,
                None,
                path.display().to_string(),
            )
        }
        Source::Folder(path) => {
            let events = slam_datasets::sim_events(&path)
                .with_context(|| format!("opening {}", path.display()))?;
            let truth = slam_datasets::read_tum(&path.join("groundtruth.tum"))?;
            let bar = progress_bar(None);
            let mut t0 = None;
            let out = pipeline.run_with_stages(events, |t| {
                let t0 = *t0.get_or_insert(t);
                bar.set_message(format!("{:.0} s of data", t.seconds_since(t0)));
                bar.tick();
            });
            bar.finish_and_clear();
            (
                out.with_context(|| format!("running on {}", path.display()))?,
                Some(truth),
                path.display().to_string(),
            )
        }
    };
    let wall_s = started.elapsed().as_secs_f64();
    let trajectory = write_outputs(&output, &config, &args.out)?;
    let s = &output.summary;
    let ate = match &truth {
        Some(truth) => Some(ate_rmse(truth, &trajectory)?),
        None => None,
    };
    eprintln!(
        "slam run: {name}, {}: {} scans, {} keyframes, {} loop closures, {:.1} s of data in \
         {wall_s:.2} s ({:.1}× real time){}",
        output.variant.name(),
        s.scans,
        s.keyframes,
        s.loop_closures,
        s.duration_s,
        s.duration_s / wall_s,
        ate.map(|a| format!(", ATE RMSE {a:.4} m")).unwrap_or_default()
    );
    Ok(json!({
        "dataset": name,
        "variant": output.variant.name(),
        "scans": s.scans,
        "keyframes": s.keyframes,
        "loop_closures": s.loop_closures,
        "optimizations": s.optimizations,
        "scan_time_ms": {
            "p50": s.scan_time_quantile_ms(0.5),
            "p99": s.scan_time_quantile_ms(0.99),
            "max": s.scan_time_quantile_ms(1.0),
        },
        "loop_search": {
            "verified": stages.loop_closer.verified(),
            "skipped_near_closures": stages.loop_closer.skipped_near_closures(),
            "skipped_redundant": stages.loop_closer.skipped_redundant(),
            "uncertainty_queries": stages.loop_closer.uncertainty_queries(),
        },
        "fallbacks": s.fallbacks,
        "odometry_guesses": s.odometry_guesses,
        "deskew": s.deskew.describe(),
        "imu_samples": s.imu_samples,
        "imu_guesses": s.imu_guesses,
        "bias_final": output.inertial.as_ref().and_then(|i| i.keyframes.last()).map(|(_, _, b, _)| {
            json!({
                "accel_m_s2": b.accel_m_s2.as_slice(),
                "gyro_rad_s": b.gyro_rad_s.as_slice(),
            })
        }),
        "duration_s": s.duration_s,
        "wall_s": wall_s,
        "realtime_factor": s.duration_s / wall_s,
        "ate_rmse_m": ate,
        "out": args.out.display().to_string(),
    }))
}

/// The base trajectory as TUM poses, one per scan; scans with the stamp of the scan before
/// them (a log's duplicates) keep the first pose.
fn trajectory_of(output: &PipelineOutput) -> Result<Trajectory<Se3>> {
    let mut poses: Vec<StampedPose<Se3>> = Vec::with_capacity(output.scans.len());
    for (t, p) in output.base_trajectory() {
        if poses.last().is_some_and(|last| last.t >= t) {
            continue;
        }
        poses.push(StampedPose { t, pose: se3_of(&p) });
    }
    Ok(Trajectory::from_poses(poses)?)
}

fn write_outputs(
    output: &PipelineOutput,
    config: &RunConfig,
    out: &Path,
) -> Result<Trajectory<Se3>> {
    let trajectory = trajectory_of(output)?;
    let tum = out.join("trajectory.tum");
    slam_datasets::write_tum(&tum, &trajectory)
        .with_context(|| format!("writing {}", tum.display()))?;
    let g2o = out.join("graph.g2o");
    pgo_core::g2o::write_g2o_file(&g2o_graph(output), &g2o)
        .with_context(|| format!("writing {}", g2o.display()))?;
    if let Some(inertial) = &output.inertial {
        // the bias estimate at every keyframe with an IMU state, `[acc; gyro]`
        let mut text = String::from("t,bax,bay,baz,bgx,bgy,bgz\n");
        for (_, t, b, _) in &inertial.keyframes {
            let ns = t.as_nanos();
            let (a, g) = (b.accel_m_s2, b.gyro_rad_s);
            text.push_str(&format!(
                "{}.{:09},{},{},{},{},{},{}\n",
                ns.div_euclid(1_000_000_000),
                ns.rem_euclid(1_000_000_000),
                a.x,
                a.y,
                a.z,
                g.x,
                g.y,
                g.z
            ));
        }
        let path = out.join("imu_bias.csv");
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    let map = output.occupancy(&config.pipeline.occupancy)?;
    let grid = eval::plot::OccupancyGrid {
        width: map.width,
        height: map.height,
        resolution_m: map.resolution_m,
        origin_m: map.origin_m,
        cells: map.probabilities(),
    };
    let path: Vec<(f64, f64)> = output
        .base_trajectory()
        .iter()
        .map(|(_, p)| (p.translation().x, p.translation().y))
        .collect();
    // At most 4000 pixels across: one pixel per cell, or fewer cells per pixel... the grid is
    // drawn at one pixel per cell (a 200 m × 200 m map at 5 cm is 4000 px).
    let figure = eval::plot::occupancy_figure(&grid, &path, 1)?;
    figure.write(&out.join("map"))?;
    let text = toml::to_string(config).context("writing the configuration")?;
    std::fs::write(out.join("config.toml"), text)
        .with_context(|| format!("writing {}", out.join("config.toml").display()))?;
    Ok(trajectory)
}

/// The keyframe graph as a g2o graph (`VERTEX_SE2` per keyframe, `EDGE_SE2` per edge, keyframe
/// 0 fixed).
fn g2o_graph(output: &PipelineOutput) -> G2oGraph {
    let mut g = G2oGraph::new(Dimension::Two, QuaternionSemantics::Gtsam);
    for k in output.graph.keyframes() {
        g.set_vertex(k.id as u32, Vertex::Se2(k.world_from_sensor));
    }
    for e in output.graph.edges() {
        g.edges.push(Edge {
            line: 0,
            kind: G2oEdgeKind::Se2 {
                from: e.from as u32,
                to: e.to as u32,
                measurement: e.measured,
                information: e.information,
            },
        });
    }
    if !output.graph.keyframes().is_empty() {
        g.fixed.insert(0);
    }
    g
}

/// ATE RMSE (m) of the estimate against the truth after an SE(2) alignment (evo's
/// `--align` in the plane), poses associated by stamp.
fn ate_rmse(truth: &Trajectory<Se3>, estimate: &Trajectory<Se3>) -> Result<f64> {
    let options = eval::ape::ApeOptions {
        align: eval::AlignOptions::new(eval::Alignment::Se2),
        ..Default::default()
    };
    Ok(eval::ape::ape(truth, estimate, &options)?.stats.rmse)
}
