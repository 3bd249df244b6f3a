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
mod track;

use std::process::ExitCode;

use clap::Parser;

use cli::{Cli, Command, DatasetCommand};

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
        Command::Track(args) => track::run(args),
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
        Err(e) => {
            eprintln!("slam {}: error: {e:#}", cli.command.name());
            // a variant the data cannot run, or whose stages are not built yet (architecture.md
            // §7's contract: exit code 2)
            let not_built = matches!(
                e.downcast_ref::<slam_pipeline::PipelineError>(),
                Some(slam_pipeline::PipelineError::StageNotWired { .. })
            );
            if not_built || e.downcast_ref::<run::MissingStream>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
