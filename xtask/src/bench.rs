//! `cargo xtask bench`: the benchmark runner of architecture.md §8.
//!
//! Each benchmark is a `[[bench]]` target with `harness = false` in some workspace crate. Run
//! with the argument `--json`, its binary performs one measurement run and prints one JSON
//! object as the last line of its stdout. The runner builds it in the bench profile (release),
//! runs it once as a warm-up, then `--runs` times, and prints the median of every value.

mod aggregate;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context as _, Result, bail};
use serde_json::{Map, Value, json};

use crate::process;
use aggregate::aggregate;

/// One registered benchmark.
#[derive(Debug)]
struct Bench {
    /// The name given to `cargo xtask bench`.
    name: &'static str,
    /// The workspace package that holds it.
    package: &'static str,
    /// Its `[[bench]]` target name.
    target: &'static str,
    /// What it measures.
    about: &'static str,
}

/// Every benchmark `cargo xtask bench` knows, in the order `bench` without names runs them.
const BENCHES: &[Bench] = &[
    Bench {
        name: "lie",
        package: "slam-core",
        target: "lie",
        about: "slam-core Lie groups: ns per exp, log, compose and Jacobians",
    },
    Bench {
        name: "pgo",
        package: "pgo-core",
        target: "pgo",
        about: "pgo-core Levenberg-Marquardt on every g2o file under $SLAM_DATA/g2o",
    },
    Bench {
        name: "pgo-incremental",
        package: "pgo-core",
        target: "incremental",
        about: "pgo-core's incremental optimiser on the 2-D g2o files replayed pose by pose (as tools/isam2-reference runs GTSAM's iSAM2)",
    },
    Bench {
        name: "imu",
        package: "imu-preint",
        target: "imu",
        about: "imu-preint: ns per integrated IMU sample, with covariance and bias Jacobians and mean only",
    },
    // In slam-cli, the composition root: its IMU rows deskew with imu-preint's motion, and
    // deskew may not depend on imu-preint.
    Bench {
        name: "deskew",
        package: "slam-cli",
        target: "deskew",
        about: "deskew: points per second, constant-velocity and IMU pose tables, 2-D and 3-D, one and all threads",
    },
    // In slam-cli, where the scenario reader (slam-datasets) and the filter meet.
    Bench {
        name: "track",
        package: "slam-cli",
        target: "track",
        about: "rfs-cbmember: ms per step of the GM-CBMeMBer on Vo et al.'s linear scenario, clutter 10 and 30",
    },
    Bench {
        name: "slam",
        package: "slam-cli",
        target: "slam",
        about: "slam run (lloa-pgo) on every shared CARMEN log: wall time and real-time factor",
    },
];

/// The default number of measured runs.
const DEFAULT_RUNS: usize = 5;

/// The number of warm-up runs (discarded).
const WARMUP_RUNS: usize = 1;

/// The keys the runner writes before the benchmark's own (see [`header`]).
const RESERVED_KEYS: &[&str] = &["bench", "runs", "warmup", "threads_available", "git_commit"];

/// The arguments of `cargo xtask bench`.
#[derive(Debug, PartialEq)]
pub(crate) struct Args {
    /// The benchmarks to run; all when empty.
    names: Vec<String>,
    /// Print only the JSON lines (no readable table on stderr).
    json: bool,
    /// The number of measured runs.
    runs: usize,
    /// List the known benchmarks instead of running any.
    list: bool,
}

impl Args {
    /// Parses `[NAME...] [--json] [--runs N] [--list]`.
    pub(crate) fn parse(args: &[String]) -> Result<Self> {
        let mut parsed = Self { names: Vec::new(), json: false, runs: DEFAULT_RUNS, list: false };
        let mut args = args.iter();
        while let Some(arg) = args.next() {
            match arg.as_str() {
                "--json" => parsed.json = true,
                "--list" => parsed.list = true,
                "--runs" => {
                    let value = args.next().context("`--runs` needs a number")?;
                    parsed.runs = parse_runs(value)?;
                }
                other => {
                    if let Some(value) = other.strip_prefix("--runs=") {
                        parsed.runs = parse_runs(value)?;
                    } else if other.starts_with('-') {
                        bail!("unknown option `{other}` for `cargo xtask bench`");
                    } else {
                        parsed.names.push(other.to_owned());
                    }
                }
            }
        }
        Ok(parsed)
    }
}

/// Parses the value of `--runs`: a whole number of at least 1.
fn parse_runs(value: &str) -> Result<usize> {
    match value.parse::<usize>() {
        Ok(runs) if runs >= 1 => Ok(runs),
        _ => bail!("`--runs` needs a whole number of at least 1, got `{value}`"),
    }
}

/// The benchmarks named (in that order, without repeats), or all when none is named.
fn select(names: &[String]) -> Result<Vec<&'static Bench>> {
    if names.is_empty() {
        return Ok(BENCHES.iter().collect());
    }
    let mut selected: Vec<&'static Bench> = Vec::new();
    for name in names {
        let Some(bench) = BENCHES.iter().find(|b| b.name == name) else {
            let known: Vec<&str> = BENCHES.iter().map(|b| b.name).collect();
            bail!("unknown benchmark `{name}`; known benchmarks: {}", known.join(", "));
        };
        if !selected.iter().any(|b| b.name == bench.name) {
            selected.push(bench);
        }
    }
    Ok(selected)
}

/// Runs `cargo xtask bench` with `args`.
pub(crate) fn run(args: &Args) -> Result<()> {
    let selected = select(&args.names)?;
    if args.list {
        for bench in selected {
            println!(
                "{:<10} {:<34} {}",
                bench.name,
                format!("crates/{}/benches/{}.rs", bench.package, bench.target),
                bench.about
            );
        }
        return Ok(());
    }
    let root = process::workspace_root();
    let mut built = Vec::with_capacity(selected.len());
    for bench in &selected {
        let executable = build(&root, bench)
            .with_context(|| format!("could not build benchmark `{}`", bench.name))?;
        built.push((*bench, executable));
    }
    let context = RunContext {
        threads_available: std::thread::available_parallelism().map(|n| n.get()).ok(),
        git_commit: process::git_commit(&root),
    };
    for (bench, executable) in built {
        let aggregated = measure(bench, &executable, args.runs)
            .with_context(|| format!("benchmark `{}` failed", bench.name))?;
        let own = own_keys(bench.name, aggregated)?;
        let line = output_line(bench.name, args.runs, &context, &own);
        if !args.json {
            eprint!("{}", table(bench.name, args.runs, &context, &own));
        }
        println!("{line}");
    }
    Ok(())
}

/// Facts about the machine and the checkout written into every output line.
struct RunContext {
    /// `std::thread::available_parallelism`, if known.
    threads_available: Option<usize>,
    /// `git rev-parse HEAD`, if in a git repository with a commit.
    git_commit: Option<String>,
}

/// A built benchmark binary and the directory to run it in (its package's, as `cargo bench`
/// does).
struct Executable {
    /// The binary.
    path: PathBuf,
    /// Its package's directory.
    package_dir: PathBuf,
}

/// Builds `bench` in the bench profile and returns its binary.
fn build(root: &Path, bench: &Bench) -> Result<Executable> {
    let mut command = process::cargo(
        root,
        [
            "bench",
            "--package",
            bench.package,
            "--bench",
            bench.target,
            "--no-run",
            "--locked",
            "--message-format=json-render-diagnostics",
        ],
    );
    eprintln!("==> {}", process::display(&command));
    let messages = process::stdout_of(&mut command)?;
    let mut found = None;
    for line in messages.lines() {
        let Ok(message) = serde_json::from_str::<Value>(line) else {
            continue;
        };
        let is_bench = message["target"]["kind"]
            .as_array()
            .is_some_and(|kinds| kinds.iter().any(|kind| kind == "bench"));
        if message["reason"] == "compiler-artifact"
            && is_bench
            && message["target"]["name"] == bench.target
            && let Some(path) = message["executable"].as_str()
        {
            let package_dir = message["manifest_path"]
                .as_str()
                .and_then(|manifest| Path::new(manifest).parent())
                .map_or_else(|| root.to_path_buf(), Path::to_path_buf);
            found = Some(Executable { path: PathBuf::from(path), package_dir });
        }
    }
    found.with_context(|| {
        format!(
            "cargo reported no executable for bench target `{}` of `{}`: it needs a `[[bench]]` \
             with `name = \"{}\"` and `harness = false` in that package's Cargo.toml",
            bench.target, bench.package, bench.target
        )
    })
}

/// Runs `executable` once as a warm-up and then `runs` times; the aggregate of the measured runs.
fn measure(bench: &Bench, executable: &Executable, runs: usize) -> Result<Map<String, Value>> {
    for warmup in 1..=WARMUP_RUNS {
        eprintln!("bench `{}`: warm-up {warmup}/{WARMUP_RUNS}", bench.name);
        run_once(executable).with_context(|| format!("warm-up run {warmup}"))?;
    }
    let mut outputs = Vec::with_capacity(runs);
    for run in 1..=runs {
        eprintln!("bench `{}`: run {run}/{runs}", bench.name);
        let output = run_once(executable).with_context(|| format!("run {run} of {runs}"))?;
        outputs.push(Value::Object(output));
    }
    match aggregate(&outputs).context("the runs disagree")? {
        Value::Object(aggregated) => Ok(aggregated),
        other => bail!("the aggregate is not a JSON object: {other}"),
    }
}

/// Runs `executable --json` once; the JSON object on the last line of its stdout (earlier
/// lines are passed on to stderr).
fn run_once(executable: &Executable) -> Result<Map<String, Value>> {
    let mut command = Command::new(&executable.path);
    command.arg("--json").current_dir(&executable.package_dir);
    let shown = process::display(&command);
    let output = command
        .stdin(Stdio::null())
        .stderr(Stdio::inherit())
        .output()
        .with_context(|| format!("could not start `{}`", executable.path.display()))?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    if !output.status.success() {
        eprint!("{stdout}");
        bail!("`{shown}` failed ({})", output.status);
    }
    let mut lines: Vec<&str> = stdout.lines().filter(|line| !line.trim().is_empty()).collect();
    let last = lines.pop().with_context(|| format!("`{shown}` printed nothing on stdout"))?;
    for line in lines {
        eprintln!("{line}");
    }
    parse_output(last).with_context(|| format!("the last stdout line of `{shown}`"))
}

/// Parses the last stdout line of a benchmark: one JSON object.
fn parse_output(line: &str) -> Result<Map<String, Value>> {
    match serde_json::from_str::<Value>(line.trim()) {
        Ok(Value::Object(object)) => Ok(object),
        Ok(other) => bail!("is not a JSON object: {other}"),
        Err(err) => Err(err).with_context(|| format!("is not JSON: {line}")),
    }
}

/// The runner's own keys, written first in every output line.
fn header(name: &str, runs: usize, context: &RunContext) -> [(&'static str, Value); 5] {
    [
        ("bench", json!(name)),
        ("runs", json!(runs)),
        ("warmup", json!(WARMUP_RUNS)),
        ("threads_available", json!(context.threads_available)),
        ("git_commit", json!(context.git_commit)),
    ]
}

/// The benchmark's own keys of `aggregated`: a `bench` key with the benchmark's own name is
/// dropped (the runner writes it), any other key of [`header`] is an error.
fn own_keys(name: &str, aggregated: Map<String, Value>) -> Result<Map<String, Value>> {
    let mut own = Map::new();
    for (key, value) in aggregated {
        if key == "bench" && value == name {
            continue;
        }
        if RESERVED_KEYS.contains(&key.as_str()) {
            bail!(
                "benchmark `{name}` writes the key `{key}` = {value}, which the runner reserves \
                 (reserved keys: {})",
                RESERVED_KEYS.join(", ")
            );
        }
        own.insert(key, value);
    }
    Ok(own)
}

/// The output line: the [`header`] keys, then the benchmark's own keys (in key order).
fn output_line(name: &str, runs: usize, context: &RunContext, own: &Map<String, Value>) -> String {
    let header = header(name, runs, context);
    let fields: Vec<String> = header
        .iter()
        .map(|(key, value)| (*key, value))
        .chain(own.iter().map(|(key, value)| (key.as_str(), value)))
        .map(|(key, value)| format!("{}:{value}", Value::from(key)))
        .collect();
    format!("{{{}}}", fields.join(","))
}

/// A readable table of the aggregated values, one row per leaf (`files[0].final_cost`).
fn table(name: &str, runs: usize, context: &RunContext, aggregated: &Map<String, Value>) -> String {
    let mut rows = Vec::new();
    for (key, value) in aggregated {
        flatten(key, value, &mut rows);
    }
    let width = rows.iter().map(|(key, _)| key.len()).max().unwrap_or(0);
    let threads = context.threads_available.map_or_else(|| "?".to_owned(), |n| n.to_string());
    let commit = context.git_commit.as_deref().map_or("no commit", |c| &c[..c.len().min(12)]);
    let mut out = format!(
        "\nbench {name}: median of {runs} run(s) after {WARMUP_RUNS} warm-up, {threads} thread(s) \
         available, {commit}\n"
    );
    for (key, value) in rows {
        out.push_str(&format!("  {key:<width$}  {value}\n"));
    }
    out
}

/// Adds the leaves of `value` at `path` to `rows` as (path, text).
fn flatten(path: &str, value: &Value, rows: &mut Vec<(String, String)>) {
    match value {
        Value::Object(fields) => {
            for (key, child) in fields {
                flatten(&format!("{path}.{key}"), child, rows);
            }
        }
        Value::Array(items) => {
            for (index, child) in items.iter().enumerate() {
                flatten(&format!("{path}[{index}]"), child, rows);
            }
        }
        Value::String(text) => rows.push((path.to_owned(), text.clone())),
        other => rows.push((path.to_owned(), other.to_string())),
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
    fn parses_names_and_options() {
        let parsed = Args::parse(&args(&["lie", "--runs", "3", "--json"])).unwrap();
        assert_eq!(parsed, Args { names: args(&["lie"]), json: true, runs: 3, list: false });
        let parsed = Args::parse(&args(&["--runs=7", "--list"])).unwrap();
        assert_eq!(parsed, Args { names: vec![], json: false, runs: 7, list: true });
        assert_eq!(Args::parse(&[]).unwrap().runs, DEFAULT_RUNS);
        for bad in [&["--runs"][..], &["--runs", "0"], &["--runs", "x"], &["--fast"]] {
            assert!(Args::parse(&args(bad)).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn selects_known_benchmarks_and_lists_them_on_error() {
        assert_eq!(select(&[]).unwrap().len(), BENCHES.len());
        let selected = select(&args(&["lie", "lie"])).unwrap();
        assert_eq!(selected.iter().map(|b| b.name).collect::<Vec<_>>(), ["lie"]);
        let message = format!("{:#}", select(&args(&["nope"])).unwrap_err());
        assert!(message.contains("unknown benchmark `nope`"), "{message}");
        assert!(message.contains("lie"), "{message}");
    }

    #[test]
    fn registry_names_are_unique() {
        for (index, bench) in BENCHES.iter().enumerate() {
            assert!(BENCHES[index + 1..].iter().all(|b| b.name != bench.name), "{}", bench.name);
        }
    }

    #[test]
    fn output_line_puts_the_runner_keys_first() {
        let context = RunContext { threads_available: Some(2), git_commit: Some("abc".to_owned()) };
        let aggregated = parse_output(r#"{"bench": "lie", "ns_per_exp": 12.5, "n": 3}"#).unwrap();
        let own = own_keys("lie", aggregated).unwrap();
        let line = output_line("lie", 5, &context, &own);
        assert_eq!(
            line,
            r#"{"bench":"lie","runs":5,"warmup":1,"threads_available":2,"git_commit":"abc","n":3,"ns_per_exp":12.5}"#
        );
        let parsed: Value = serde_json::from_str(&line).unwrap();
        assert_eq!(parsed["ns_per_exp"], json!(12.5));

        let context = RunContext { threads_available: None, git_commit: None };
        let keys: Vec<&str> = header("lie", 1, &context).iter().map(|(key, _)| *key).collect();
        assert_eq!(keys, RESERVED_KEYS);
        let line = output_line("lie", 1, &context, &Map::new());
        assert!(line.contains(r#""threads_available":null,"git_commit":null"#), "{line}");

        for clash in [r#"{"runs": 3}"#, r#"{"bench": "other"}"#, r#"{"git_commit": null}"#] {
            assert!(own_keys("lie", parse_output(clash).unwrap()).is_err(), "{clash}");
        }
    }

    #[test]
    fn bench_output_must_be_a_json_object() {
        assert!(parse_output("[1, 2]").is_err());
        assert!(parse_output("12 ns").is_err());
        assert_eq!(parse_output(" {\"a\": 1} ").unwrap()["a"], json!(1));
    }

    #[test]
    fn table_flattens_nested_values() {
        let context = RunContext { threads_available: Some(2), git_commit: None };
        let aggregated =
            parse_output(r#"{"files": [{"file": "a.g2o", "final_cost": 1.5}], "n": 2}"#).unwrap();
        let table = table("pgo", 5, &context, &aggregated);
        assert!(table.contains("files[0].file        a.g2o\n"), "{table}");
        assert!(table.contains("files[0].final_cost  1.5\n"), "{table}");
        assert!(table.contains("n                    2\n"), "{table}");
    }
}
