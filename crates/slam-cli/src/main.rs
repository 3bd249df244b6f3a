#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

mod cli;
mod dataset;
mod deskew;
mod eval;
mod optimize;
mod preint;
mod run;
mod sim;

use std::process::ExitCode;

use clap::Parser;

use cli::{Cli, Command, DatasetCommand, EvalCommand};

/// Exit status of a command whose capability is not built yet.
const EXIT_NOT_AVAILABLE: u8 = 2;

/// A capability the command needs and the issue that delivers it.
#[derive(Debug)]
struct Missing {
    capability: &'static str,
    issue: u32,
}

/// The error a command returns when an option needs a capability this build lacks; `main`
/// turns it into exit status 2.
#[derive(Debug)]
pub(crate) struct NotAvailable {
    /// What is missing.
    pub(crate) capability: &'static str,
    /// The issue that delivers it.
    pub(crate) issue: u32,
}

impl std::fmt::Display for NotAvailable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "not available yet: this build has no {} (issue #{}); nothing was computed or written",
            self.capability, self.issue
        )
    }
}

impl std::error::Error for NotAvailable {}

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
        Command::Eval {
            command: EvalCommand::Ape(_) | EvalCommand::Rpe(_) | EvalCommand::Kitti(_),
        } => ("trajectory metrics (eval)", 9),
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
    let result = match &cli.command {
        Command::Optimize(args) => optimize::run(args),
        Command::Preint(args) => preint::run(args),
        Command::Sim(args) => sim::run(args),
        Command::Eval { command } => eval::run(command),
        Command::Deskew(args) => deskew::run(args),
        Command::Run(args) => run::run(args),
        Command::Dataset { command: DatasetCommand::Info(args) } => dataset::info(args),
        other => return not_available(other),
    };
    match result {
        Ok(report) => {
            if cli.json {
                println!("{report}");
            } else {
                match serde_json::to_string_pretty(&report) {
                    Ok(text) => println!("{text}"),
                    Err(e) => eprintln!("slam: {e}"),
                }
            }
            ExitCode::SUCCESS
        }
        Err(e) if e.is::<NotAvailable>() => {
            eprintln!("slam {}: {e}", cli.command.name());
            ExitCode::from(EXIT_NOT_AVAILABLE)
        }
        Err(e) => {
            eprintln!("slam {}: error: {e:#}", cli.command.name());
            ExitCode::FAILURE
        }
    }
}

/// Exits with status 2 naming the capability `command` needs.
fn not_available(command: &Command) -> ExitCode {
    let m = missing(command);
    eprintln!(
        "slam {}: not available yet: this build has no {} (issue #{}); nothing was computed or written",
        command.name(),
        m.capability,
        m.issue
    );
    ExitCode::from(EXIT_NOT_AVAILABLE)
}
