//! `cargo xtask ci`: the checks CI runs, in order, stopping at the first failure.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail};

use crate::process;

/// What one CI step runs.
enum Action {
    /// A cargo command: its arguments and extra environment variables.
    Cargo {
        /// The arguments after `cargo`.
        args: &'static [&'static str],
        /// Environment variables set for it.
        env: &'static [(&'static str, &'static str)],
    },
    /// `cargo xtask tidy`, run in this process.
    Tidy,
    /// `cargo xtask gate --self-test`, run in this process with `SLAM_REQUIRE_DATA` in force.
    Gate,
    /// A script of the repository, run with `bash`.
    Script {
        /// Its path from the workspace root.
        path: &'static str,
    },
}

/// One CI step.
struct Step {
    /// The short name used in messages.
    name: &'static str,
    /// What it runs.
    action: Action,
}

/// The CI steps, in the order they run.
const STEPS: &[Step] = &[
    // The system libraries that some test dependencies link (Clarabel's SDP cone: OpenBLAS),
    // installed only if missing, so that a fresh machine needs nothing else.
    Step { name: "sysdeps", action: Action::Script { path: "tools/install-system-deps.sh" } },
    Step {
        name: "fmt",
        action: Action::Cargo { args: &["fmt", "--all", "--", "--check"], env: &[] },
    },
    Step {
        name: "clippy",
        action: Action::Cargo {
            args: &[
                "clippy",
                "--workspace",
                "--all-targets",
                "--all-features",
                "--locked",
                "--",
                "-D",
                "warnings",
            ],
            env: &[],
        },
    },
    Step {
        name: "test",
        // Tests that need a dataset fail instead of skipping when it is missing
        // (slam_testkit::dataset): the CI machine has ../shared beside the checkout.
        action: Action::Cargo {
            args: &["test", "--workspace", "--locked"],
            env: &[("SLAM_REQUIRE_DATA", "1")],
        },
    },
    // The accuracy gate: the planted fault (a degraded front end must be reported), then every
    // case against its committed limit; a missing dataset fails, as in `test`.
    Step { name: "gate", action: Action::Gate },
    Step {
        name: "doc",
        action: Action::Cargo {
            args: &["doc", "--workspace", "--no-deps", "--locked"],
            env: &[("RUSTDOCFLAGS", "-D warnings")],
        },
    },
    Step { name: "tidy", action: Action::Tidy },
];

/// Runs every step from the workspace root; the first failing one ends the run with an error
/// that names it.
pub(crate) fn run() -> Result<()> {
    let root = process::workspace_root();
    let started = Instant::now();
    let mut timings = Vec::with_capacity(STEPS.len());
    for (index, step) in STEPS.iter().enumerate() {
        let shown = match step.action {
            Action::Cargo { args, env } => process::display(&command(&root, args, env)),
            Action::Tidy => "cargo xtask tidy (in this process)".to_owned(),
            Action::Gate => {
                "SLAM_REQUIRE_DATA=1 cargo xtask gate --self-test (in this process)".to_owned()
            }
            Action::Script { path } => format!("bash {path}"),
        };
        eprintln!("\n==> ci step {}/{} `{}`: {shown}", index + 1, STEPS.len(), step.name);
        let step_started = Instant::now();
        let outcome = run_step(&root, step);
        let elapsed = step_started.elapsed();
        match outcome {
            Ok(()) => eprintln!("<== ci step `{}` passed in {}", step.name, seconds(elapsed)),
            Err(err) => {
                eprintln!("<== ci step `{}` FAILED after {}", step.name, seconds(elapsed));
                return Err(err.context(format!("ci step `{}` failed: `{shown}`", step.name)));
            }
        }
        timings.push((step.name, elapsed));
    }
    eprintln!("\nci passed in {}:", seconds(started.elapsed()));
    for (name, elapsed) in timings {
        eprintln!("  {name:<8} {}", seconds(elapsed));
    }
    Ok(())
}

/// Runs one step; an error when it fails.
fn run_step(root: &Path, step: &Step) -> Result<()> {
    match step.action {
        Action::Cargo { args, env } => {
            let status = command(root, args, env).status().context("could not start it")?;
            if !status.success() {
                bail!("{status}");
            }
            Ok(())
        }
        Action::Tidy => crate::tidy::run(),
        Action::Gate => crate::gate::run(&crate::gate::Args::ci(), true),
        Action::Script { path } => {
            let status = Command::new("bash")
                .arg(root.join(path))
                .current_dir(root)
                .status()
                .context("could not start bash")?;
            if !status.success() {
                bail!("{status}");
            }
            Ok(())
        }
    }
}

/// The command of a cargo step, run in `root` with stdout and stderr passed through.
fn command(root: &Path, args: &[&str], env: &[(&str, &str)]) -> Command {
    let mut command = process::cargo(root, args);
    for (key, value) in env {
        command.env(key, value);
    }
    command
}

/// A duration as seconds with one decimal, e.g. `12.3 s`.
fn seconds(duration: Duration) -> String {
    format!("{:.1} s", duration.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_run_in_the_documented_order() {
        let names: Vec<_> = STEPS.iter().map(|step| step.name).collect();
        assert_eq!(names, ["sysdeps", "fmt", "clippy", "test", "gate", "doc", "tidy"]);
        let root = Path::new("/ws");
        let shown: Vec<_> = STEPS
            .iter()
            .filter_map(|step| match step.action {
                Action::Cargo { args, env } => Some(process::display(&command(root, args, env))),
                Action::Tidy | Action::Gate | Action::Script { .. } => None,
            })
            .collect();
        assert_eq!(
            shown,
            [
                "cargo fmt --all -- --check",
                "cargo clippy --workspace --all-targets --all-features --locked -- -D warnings",
                "SLAM_REQUIRE_DATA=1 cargo test --workspace --locked",
                "RUSTDOCFLAGS='-D warnings' cargo doc --workspace --no-deps --locked",
            ]
        );
    }
}
