//! The command line of architecture.md §7, parsed into typed arguments.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};
use slam_core::RobustKernel;

pub(crate) use crate::eval::EvalCommand;

/// LiDAR-inertial SLAM toolkit: pose-graph optimisation, IMU pre-integration, deskew,
/// CBMeMBer tracking, simulation, evaluation and the full pipeline.
///
/// Every subcommand takes --json and then prints exactly one JSON object on stdout; logs and
/// progress go to stderr.
#[derive(Debug, Parser)]
#[command(name = "slam", version, propagate_version = true)]
pub(crate) struct Cli {
    /// Print exactly one JSON object on stdout.
    #[arg(long, global = true)]
    pub(crate) json: bool,
    /// What to do.
    #[command(subcommand)]
    pub(crate) command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// Optimise a pose graph (g2o file).
    Optimize(OptimizeArgs),
    /// Pre-integrate IMU samples from a CSV file (t,ax,ay,az,gx,gy,gz).
    Preint(PreintArgs),
    /// Deskew a scan (CSV t,x,y,z) under a constant body twist.
    Deskew(DeskewArgs),
    /// Run the CBMeMBer filter on a truth-and-measurement scenario file.
    Track(TrackArgs),
    /// Write a simulated dataset.
    Sim(SimArgs),
    /// Inspect datasets.
    Dataset {
        /// What to do with the dataset.
        #[command(subcommand)]
        command: DatasetCommand,
    },
    /// Trajectory metrics.
    Eval {
        /// Which metric.
        #[command(subcommand)]
        command: EvalCommand,
    },
    /// Run the SLAM pipeline on a dataset.
    Run(RunArgs),
}

impl Command {
    /// The subcommand as typed on the command line.
    pub(crate) fn name(&self) -> &'static str {
        match self {
            Command::Optimize(_) => "optimize",
            Command::Preint(_) => "preint",
            Command::Deskew(_) => "deskew",
            Command::Track(_) => "track",
            Command::Sim(_) => "sim",
            Command::Dataset { command: DatasetCommand::Info(_) } => "dataset info",
            Command::Eval { command } => command.name(),
            Command::Run(_) => "run",
        }
    }
}

/// Initial guess for `optimize`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum InitMode {
    /// The vertices in the file.
    File,
    /// Compose the odometry chain.
    Odometry,
    /// Chordal relaxation.
    Chordal,
}

/// Nonlinear solver for `optimize`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum SolverKind {
    /// Levenberg–Marquardt.
    Lm,
    /// Gauss–Newton.
    Gn,
    /// Powell's dogleg.
    Dogleg,
}

/// Arguments of `slam optimize`.
#[derive(Debug, Args)]
pub(crate) struct OptimizeArgs {
    /// The g2o file.
    pub(crate) input: PathBuf,
    /// Write the optimised graph here (g2o).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Initial guess.
    #[arg(long, value_enum, default_value = "file")]
    pub(crate) init: InitMode,
    /// Solver.
    #[arg(long, value_enum, default_value = "lm")]
    pub(crate) solver: SolverKind,
    /// Robust kernel: none, huber:K, cauchy:K, geman-mcclure:K or dcs:K.
    #[arg(long, default_value = "none", value_parser = parse_robust)]
    pub(crate) robust: RobustKernel,
    /// Iteration limit.
    #[arg(long, default_value_t = 100)]
    pub(crate) max_iters: usize,
    /// Damping and stopping rule: pgo-core (Nielsen's λ update, relative decrease 1e-7) or
    /// gtsam (GTSAM 4.3's LevenbergMarquardtParams defaults: λ₀ = 1e-5 divided or multiplied
    /// by 10, relative and absolute decrease 1e-5; the iterates GTSAM's LM takes).
    #[arg(long, value_enum, default_value = "pgo-core")]
    pub(crate) preset: Preset,
    /// Certify global optimality (SE-Sync).
    #[arg(long)]
    pub(crate) certify: bool,
    /// Write the marginal covariance of every free variable at the solution here (JSON: per
    /// vertex id its kind and covariance in the tangent order of architecture.md §4).
    #[arg(long)]
    pub(crate) marginals: Option<PathBuf>,
    /// How EDGE_SE3:QUAT information is read: gtsam (GTSAM 4.3's readG2o: re-ordered, not
    /// rescaled) or g2o (g2o's quaternion-error meaning: rotation blocks /4, cross blocks /2,
    /// the weighting of g2o's [t; q_xyz] error to first order; the residual stays the SE(3) log).
    #[arg(long, value_enum, default_value = "gtsam")]
    pub(crate) g2o_semantics: G2oSemantics,
    /// The error of EDGE_SE3:QUAT edges: log (the SE(3) logarithm, GTSAM's BetweenFactor) or
    /// g2o (g2o's EdgeSE3 error [t; q_xyz] with the file's information as the line holds it,
    /// whatever --g2o-semantics says: the cost is g2o's chi2 / 2 on the same graph).
    #[arg(long, value_enum, default_value = "log")]
    pub(crate) se3_error: Se3Error,
    /// Replace a non-positive-definite information matrix by the nearest positive-definite one
    /// (counted in pd_repairs) instead of failing.
    #[arg(long)]
    pub(crate) repair_information: bool,
}

/// The optimiser's damping and stopping rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Preset {
    /// pgo-core's defaults (`OptimizerOptions::default`).
    PgoCore,
    /// GTSAM 4.3's LM defaults (`OptimizerOptions::gtsam`).
    Gtsam,
}

/// The error of 3-D edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Se3Error {
    /// The SE(3) logarithm (`Se3EdgeError::Log`).
    Log,
    /// g2o's `EdgeSE3` error (`Se3EdgeError::G2o`).
    G2o,
}

/// How the 3-D information of a g2o file is read.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum G2oSemantics {
    /// GTSAM 4.3's readG2o.
    Gtsam,
    /// g2o's own.
    G2o,
}

fn parse_robust(s: &str) -> Result<RobustKernel, String> {
    s.parse().map_err(|e: slam_core::RobustKernelError| e.to_string())
}

/// Pre-integration scheme.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum Scheme {
    /// GTSAM 4.3's tangent-space scheme (its default).
    Tangent,
    /// Forster et al.'s on-manifold scheme.
    Manifold,
}

/// Arguments of `slam preint`.
#[derive(Debug, Args)]
pub(crate) struct PreintArgs {
    /// IMU CSV with header t,ax,ay,az,gx,gy,gz.
    #[arg(long)]
    pub(crate) csv: PathBuf,
    /// Integration scheme.
    #[arg(long, value_enum, default_value = "tangent")]
    pub(crate) scheme: Scheme,
    /// Gravity magnitude (m/s², Z-up world).
    #[arg(long, default_value_t = 9.81)]
    pub(crate) gravity: f64,
    /// Accelerometer noise density (m/s²/√Hz).
    #[arg(long)]
    pub(crate) accel_sigma: Option<f64>,
    /// Gyroscope noise density (rad/s/√Hz).
    #[arg(long)]
    pub(crate) gyro_sigma: Option<f64>,
    /// Integration noise density (m/s/√Hz).
    #[arg(long)]
    pub(crate) integration_sigma: Option<f64>,
    /// Accelerometer bias estimate AX AY AZ (m/s²).
    #[arg(long, num_args = 3, allow_negative_numbers = true, value_names = ["AX", "AY", "AZ"])]
    pub(crate) bias_acc: Option<Vec<f64>>,
    /// Gyroscope bias estimate GX GY GZ (rad/s).
    #[arg(long, num_args = 3, allow_negative_numbers = true, value_names = ["GX", "GY", "GZ"])]
    pub(crate) bias_gyro: Option<Vec<f64>>,
}

/// Reference time of a deskewed scan.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum ReferenceTime {
    /// The first point's time.
    Start,
    /// Half-way.
    Mid,
    /// The last point's time.
    End,
}

/// Arguments of `slam deskew`.
#[derive(Debug, Args)]
pub(crate) struct DeskewArgs {
    /// Scan CSV with header t,x,y,z (t in seconds).
    #[arg(long)]
    pub(crate) scan: PathBuf,
    /// Body twist VX VY VZ (m/s) WX WY WZ (rad/s).
    #[arg(long, num_args = 6, allow_negative_numbers = true,
          value_names = ["VX", "VY", "VZ", "WX", "WY", "WZ"])]
    pub(crate) twist: Vec<f64>,
    /// Reference time.
    #[arg(long, value_enum, default_value = "end")]
    pub(crate) reference: ReferenceTime,
    /// Output CSV.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Use a pose table with segments of this many seconds (fast, within deskew's documented
    /// bound) instead of the exact pose at every point.
    #[arg(long)]
    pub(crate) segment: Option<f64>,
}

/// Arguments of `slam track`.
#[derive(Debug, Args)]
pub(crate) struct TrackArgs {
    /// Truth-and-measurement scenario (JSON).
    #[arg(long)]
    pub(crate) scenario: PathBuf,
    /// Which implementation of the filter.
    #[arg(long, value_enum, default_value = "gm")]
    pub(crate) filter: TrackFilter,
    /// Seed of the particle filter's random stream.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
}

/// The implementation `slam track` runs.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum TrackFilter {
    /// Gaussian-mixture CBMeMBer (Kalman update).
    Gm,
    /// Particle (SMC) CBMeMBer.
    Smc,
}

/// Arguments of `slam sim`.
#[derive(Debug, Args)]
pub(crate) struct SimArgs {
    /// Scenario name.
    #[arg(long)]
    pub(crate) scenario: String,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Output folder.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Simulated time in seconds (default 600).
    #[arg(long, default_value_t = 600.0, allow_negative_numbers = true)]
    pub(crate) duration_s: f64,
}

/// `slam dataset ...`.
#[derive(Debug, Subcommand)]
pub(crate) enum DatasetCommand {
    /// What a dataset holds.
    Info(DatasetInfoArgs),
}

/// Arguments of `slam dataset info`.
#[derive(Debug, Args)]
pub(crate) struct DatasetInfoArgs {
    /// Dataset file or folder.
    pub(crate) path: PathBuf,
}

/// The model variants of the paper's ablation (architecture.md §5) and `lloa-pgo`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum RunVariant {
    /// Laser odometry only, constant-velocity motion.
    Lloa,
    /// Laser odometry with loop closures and pose-graph optimisation.
    LloaPgo,
    /// IMU deskew and IMU factor, PGO with loop closures.
    LloaImupiPgo,
    /// CBMeMBer map features and moving objects, PGO with loop closures.
    LloaPgoCbmember,
    /// Everything.
    LloaImupiPgoCbmember,
}

/// Arguments of `slam run`.
#[derive(Debug, Args)]
pub(crate) struct RunArgs {
    /// Dataset: a CARMEN log (.clf, plain/gz/bz2), a slam-sim folder, or
    /// `sim:NAME[:SECONDS[:SEED]]` for a built-in simulated scenario (office, park, crowd,
    /// corridor, fast; 120 s and seed 1 by default).
    pub(crate) dataset: String,
    /// Model variant (default: the config file's, else lloa-pgo).
    #[arg(long, value_enum)]
    pub(crate) variant: Option<RunVariant>,
    /// Configuration file (TOML; see `slam run` docs for the keys and defaults).
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Output folder (trajectory.tum, graph.g2o, map.png, config.toml).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn robust_kernels_parse() {
        let cli = Cli::try_parse_from(["slam", "optimize", "a.g2o", "--robust", "huber:1.5"])
            .expect("parses");
        let Command::Optimize(args) = cli.command else { panic!("wrong command") };
        assert_eq!(args.robust, RobustKernel::huber(1.5).expect("valid"));
        assert!(
            Cli::try_parse_from(["slam", "optimize", "a.g2o", "--robust", "huber:-1"]).is_err()
        );
        assert!(Cli::try_parse_from(["slam", "optimize", "a.g2o", "--robust", "bogus"]).is_err());
    }

    #[test]
    fn negative_numbers_are_values() {
        let cli = Cli::try_parse_from([
            "slam", "deskew", "--scan", "s.csv", "--twist", "1", "0", "0", "0", "0", "-0.5",
            "--out", "o.csv",
        ])
        .expect("parses");
        let Command::Deskew(args) = cli.command else { panic!("wrong command") };
        assert_eq!(args.twist, [1.0, 0.0, 0.0, 0.0, 0.0, -0.5]);
    }
}
