#![doc = include_str!("../README.md")]

mod bench;
mod ci;
mod gate;
mod process;
mod tidy;

use std::process::ExitCode;

/// The usage text printed for `cargo xtask help`, no command or an unknown one.
const USAGE: &str = "\
usage: cargo xtask <command> [args]

commands:
  ci                      fmt --check, clippy -D warnings, test, gate --self-test, doc -D warnings,
                          tidy (in order, stopping at the first failure)
  tidy                    check the architecture invariants; lists every violation, exits 1 if any
  bench [NAME...] [--json] [--runs N] [--list]
                          build the named benchmarks (all if none) in release, run each once as a
                          warm-up and then N times (default 5), and print one JSON line of medians
                          per benchmark as the last lines of stdout; --list prints the known names;
                          --json leaves out the readable table (which goes to stderr)
  gate [--json] [--limits FILE] [--out DIR] [--config FILE.toml] [--only NAME]... [--slam PATH]
       [--self-test]
                          the accuracy gate: build slam in release (unless --slam), run every case
                          of tools/accuracy-gate/limits.toml (or --only NAME) with `slam run` into
                          DIR/NAME (default target/accuracy-gate), score it, print a table on
                          stderr, write DIR/gate.json (--json: also as the last stdout line) and
                          exit 1 naming each metric over its limit; --self-test first requires the
                          office case with tools/accuracy-gate/degraded.toml to be reported over
  gate table FILE.json    print the README's Markdown table of a gate.json
  gate --write-readme     rewrite the README block between the accuracy-gate markers from
                          docs/results/gate.json
  help                    print this text
";

/// A parsed command line.
#[derive(Debug, PartialEq)]
enum Command {
    /// `cargo xtask ci`.
    Ci,
    /// `cargo xtask tidy`.
    Tidy,
    /// `cargo xtask bench ...`.
    Bench(bench::Args),
    /// `cargo xtask gate ...`.
    Gate(gate::Args),
    /// `cargo xtask help`.
    Help,
}

impl Command {
    /// Parses the arguments after `cargo xtask`; an `Err` is a usage error.
    fn parse(args: &[String]) -> anyhow::Result<Self> {
        let Some((command, rest)) = args.split_first() else {
            anyhow::bail!("no command given");
        };
        let no_args = |command: Self| {
            if rest.is_empty() {
                Ok(command)
            } else {
                Err(anyhow::anyhow!("`cargo xtask {}` takes no arguments, got {rest:?}", args[0]))
            }
        };
        match command.as_str() {
            "ci" => no_args(Self::Ci),
            "tidy" => no_args(Self::Tidy),
            "bench" => Ok(Self::Bench(bench::Args::parse(rest)?)),
            "gate" => Ok(Self::Gate(gate::Args::parse(rest)?)),
            "help" | "-h" | "--help" => Ok(Self::Help),
            other => anyhow::bail!("unknown command `{other}`"),
        }
    }
}

/// Parses the command line and runs the command. Exit code 0 on success, 1 on failure (the error
/// chain is printed on stderr), 2 on a usage error (with the usage text).
fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let command = match Command::parse(&args) {
        Ok(command) => command,
        Err(err) => {
            eprintln!("error: {err:#}\n\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    let result = match command {
        Command::Ci => ci::run(),
        Command::Tidy => tidy::run(),
        Command::Bench(bench_args) => bench::run(&bench_args),
        Command::Gate(gate_args) => gate::run(&gate_args, gate::data_required_by_env()),
        Command::Help => {
            print!("{USAGE}");
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Turns string literals into an argument vector.
    fn args(items: &[&str]) -> Vec<String> {
        items.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn parses_commands_and_rejects_unknown_ones() {
        assert_eq!(Command::parse(&args(&["ci"])).unwrap(), Command::Ci);
        assert_eq!(Command::parse(&args(&["tidy"])).unwrap(), Command::Tidy);
        assert_eq!(Command::parse(&args(&["--help"])).unwrap(), Command::Help);
        assert!(matches!(Command::parse(&args(&["bench", "lie"])).unwrap(), Command::Bench(_)));
        assert!(matches!(Command::parse(&args(&["gate", "--json"])).unwrap(), Command::Gate(_)));
        assert!(Command::parse(&args(&["gate", "--fast"])).is_err());
        assert!(Command::parse(&args(&[])).is_err());
        assert!(Command::parse(&args(&["build"])).is_err());
        assert!(Command::parse(&args(&["tidy", "--fix"])).is_err());
    }
}
