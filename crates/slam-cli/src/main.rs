#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod cli;

use std::process::ExitCode;

use clap::Parser;

use cli::{Cli, Command, DatasetCommand, EvalCommand};

/// Exit status of a command whose capability is not built yet.
const EXIT_NOT_AVAILABLE: u8 = 2;

/// A capability the command needs and the issue that delivers it.
struct Missing {
    capability: &'static str,
    issue: u32,
}

fn missing(command: &Command) -> Missing {
    let (capability, issue) = match command {
        Command::Optimize(_) => ("the sparse pose-graph optimiser and g2o I/O of pgo-core", 3),
        Command::Preint(_) => ("IMU pre-integration (imu-preint)", 5),
        Command::Deskew(_) => ("per-point motion correction (deskew)", 6),
        Command::Track(_) => ("the CBMeMBer multi-target filter (rfs-cbmember)", 7),
        Command::Sim(_) => ("the simulator (slam-sim)", 8),
        Command::Dataset { command: DatasetCommand::Info(_) } => {
            ("the dataset readers (slam-datasets)", 8)
        }
        Command::Eval { command: EvalCommand::Ape(_) | EvalCommand::Rpe(_) } => {
            ("trajectory metrics (eval)", 9)
        }
        Command::Eval { command: EvalCommand::Relations(_) } => {
            ("the relations metric and its file reader (eval, slam-datasets)", 9)
        }
        Command::Run(_) => {
            ("laser odometry and the SLAM pipeline (lidar-odometry, slam-pipeline)", 10)
        }
    };
    Missing { capability, issue }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let m = missing(&cli.command);
    eprintln!(
        "slam {}: not available yet: this build has no {} (issue #{}); nothing was computed or written",
        cli.command.name(),
        m.capability,
        m.issue
    );
    ExitCode::from(EXIT_NOT_AVAILABLE)
}
