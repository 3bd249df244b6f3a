//! `cargo xtask gate`: the accuracy gate. Runs `slam run` on every case of the limits file
//! (`tools/accuracy-gate/limits.toml`), scores it (`slam eval relations`, or the ATE of `slam
//! run` on a simulated world), and fails when a metric is over its committed limit.
//!
//! With `--self-test` (as `cargo xtask ci` runs it) it first plants a fault: the case
//! [`SELF_TEST_CASE`] with the degraded front end of `tools/accuracy-gate/degraded.toml`, which
//! the gate must report over its limit, else the gate itself is broken. The pure parts (limits,
//! comparison, tables, the README block) are in the submodules and tested without slam.

mod compare;
mod limits;
mod readme;
mod report;

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context as _, Result, bail};
use serde_json::Value;

use crate::process;
use compare::Measured;
use limits::Case;
use report::{CaseReport, Report, RunFacts, SelfTest, Status};

/// The committed limits, relative to the workspace root.
pub(crate) const LIMITS_FILE: &str = "tools/accuracy-gate/limits.toml";

/// The planted fault: a `slam run --config` file that degrades the front end.
pub(crate) const DEGRADED_FILE: &str = "tools/accuracy-gate/degraded.toml";

/// The case the self-test runs with [`DEGRADED_FILE`].
pub(crate) const SELF_TEST_CASE: &str = "office";

/// The committed results whose table the README shows.
pub(crate) const RESULTS_FILE: &str = "docs/results/gate.json";

/// The README that may hold the generated table.
pub(crate) const README_FILE: &str = "README.md";

/// The default `--out`, relative to the workspace root.
const DEFAULT_OUT: &str = "target/accuracy-gate";

/// A parsed `cargo xtask gate` command line.
#[derive(Debug, PartialEq)]
pub(crate) enum Args {
    /// Run the gate with these options.
    Run(RunArgs),
    /// `table FILE.json`: print the README table of a `gate.json`.
    Table(PathBuf),
    /// `--write-readme`: rewrite the README's generated block from [`RESULTS_FILE`].
    WriteReadme,
}

/// The options of a gate run.
#[derive(Debug, Default, PartialEq)]
pub(crate) struct RunArgs {
    /// Print the report as the last stdout line.
    json: bool,
    /// The limits file (default [`LIMITS_FILE`]).
    limits: Option<PathBuf>,
    /// Where the runs and `gate.json` go (default [`DEFAULT_OUT`]).
    out: Option<PathBuf>,
    /// A `slam run --config` file for every case.
    config: Option<PathBuf>,
    /// Run only these cases (all when empty).
    only: Vec<String>,
    /// Use this slam binary instead of building one.
    slam: Option<PathBuf>,
    /// Run the planted fault first.
    self_test: bool,
}

impl Args {
    /// Parses the arguments after `cargo xtask gate`.
    pub(crate) fn parse(args: &[String]) -> Result<Self> {
        match args.first().map(String::as_str) {
            Some("table") => {
                return match &args[1..] {
                    [file] if !file.starts_with('-') => Ok(Self::Table(PathBuf::from(file))),
                    _ => bail!(
                        "`cargo xtask gate table` takes one gate.json file, got {:?}",
                        &args[1..]
                    ),
                };
            }
            Some("--write-readme") => {
                if args.len() > 1 {
                    bail!("`--write-readme` takes no other arguments, got {:?}", &args[1..]);
                }
                return Ok(Self::WriteReadme);
            }
            None | Some(_) => {}
        }
        let mut parsed = RunArgs::default();
        let mut args = args.iter();
        while let Some(arg) = args.next() {
            let (option, inline) = match arg.split_once('=') {
                Some((option, value)) if option.starts_with("--") => (option, Some(value)),
                _ => (arg.as_str(), None),
            };
            let mut value = |what: &str| -> Result<String> {
                match inline {
                    Some(value) => Ok(value.to_owned()),
                    None => {
                        args.next().cloned().with_context(|| format!("`{option}` needs {what}"))
                    }
                }
            };
            match option {
                "--json" if inline.is_none() => parsed.json = true,
                "--self-test" if inline.is_none() => parsed.self_test = true,
                "--limits" => parsed.limits = Some(value("a file")?.into()),
                "--out" => parsed.out = Some(value("a folder")?.into()),
                "--config" => parsed.config = Some(value("a file")?.into()),
                "--slam" => parsed.slam = Some(value("the path of a slam binary")?.into()),
                "--only" => parsed.only.push(value("a case name")?),
                "--write-readme" => bail!("`--write-readme` takes no other arguments"),
                other => bail!("unknown argument `{other}` for `cargo xtask gate`"),
            }
        }
        Ok(Self::Run(parsed))
    }

    /// What the `gate` step of `cargo xtask ci` runs: the self-test, then every case.
    pub(crate) fn ci() -> Self {
        Self::Run(RunArgs { self_test: true, ..RunArgs::default() })
    }
}

/// Whether `SLAM_REQUIRE_DATA` is set (to anything but `0`), which makes a missing dataset an
/// error instead of a skipped case.
pub(crate) fn data_required_by_env() -> bool {
    std::env::var_os("SLAM_REQUIRE_DATA").is_some_and(|v| v != "0")
}

/// Runs `cargo xtask gate`; `require_data` makes a missing dataset an error.
pub(crate) fn run(args: &Args, require_data: bool) -> Result<()> {
    let root = process::workspace_root();
    match args {
        Args::Run(run_args) => run_gate(&root, run_args, require_data),
        Args::Table(file) => {
            let report = read_report(file)?;
            print!("{}", report::markdown_table(&report));
            Ok(())
        }
        Args::WriteReadme => write_readme(&root),
    }
}

/// Everything a case's run needs.
struct Context {
    /// The workspace root (slam runs there).
    root: PathBuf,
    /// The slam binary.
    slam: PathBuf,
    /// `$SLAM_DATA`.
    data: PathBuf,
    /// Whether a missing dataset is an error.
    require_data: bool,
}

/// The gate proper.
fn run_gate(root: &Path, args: &RunArgs, require_data: bool) -> Result<()> {
    let limits_path = args.limits.clone().unwrap_or_else(|| root.join(LIMITS_FILE));
    let limits_shown = shown(root, &limits_path);
    let text = std::fs::read_to_string(&limits_path)
        .with_context(|| format!("could not read the limits file {limits_shown}"))?;
    let cases = limits::parse(&text, &limits_shown)?;
    let selected = select(&cases, &args.only)?;
    let out = args.out.clone().unwrap_or_else(|| root.join(DEFAULT_OUT));
    let slam = match &args.slam {
        Some(slam) => slam.clone(),
        None => build_slam(root).context("could not build slam")?,
    };
    let context = Context { root: root.to_path_buf(), slam, data: data_root(root), require_data };
    let started = Instant::now();
    let self_test = if args.self_test { Some(self_test(&context, &cases, &out)?) } else { None };
    let config = args.config.as_deref();
    let reports: Vec<CaseReport> = selected
        .iter()
        .map(|case| run_case(&context, case, config, &out.join(&case.name)))
        .collect();
    let mut failures = Vec::new();
    for case in &reports {
        match case.status {
            Status::Pass | Status::Skipped => {}
            Status::Over => failures.extend(
                case.metrics
                    .iter()
                    .filter(|(_, m)| !m.ok)
                    .map(|(name, m)| over_message(&case.name, name, m)),
            ),
            Status::Error => failures.push(format!(
                "accuracy gate: case `{}` failed: {}",
                case.name,
                case.message.as_deref().unwrap_or("(no message)")
            )),
        }
    }
    let report = Report {
        git_commit: process::git_commit(root),
        limits_file: limits_shown,
        config: config.map(|c| shown(root, c)),
        passed: failures.is_empty(),
        wall_s: started.elapsed().as_secs_f64(),
        self_test,
        cases: reports,
    };
    std::fs::create_dir_all(&out).with_context(|| format!("could not create {}", out.display()))?;
    let gate_json = out.join("gate.json");
    let pretty = serde_json::to_string_pretty(&report).context("could not write the report")?;
    std::fs::write(&gate_json, format!("{pretty}\n"))
        .with_context(|| format!("could not write {}", gate_json.display()))?;
    eprint!("{}", report::text_table(&report));
    eprintln!("report: {}", gate_json.display());
    if args.json {
        println!("{}", serde_json::to_string(&report).context("could not write the report")?);
    }
    if !failures.is_empty() {
        bail!("{}", failures.join("\n"));
    }
    Ok(())
}

/// The message of a metric over its limit, from the report.
fn over_message(case: &str, name: &str, m: &report::MetricReport) -> String {
    let metric = limits::metric(name).expect("the report holds only known metrics");
    let limit = limits::Limit { max: m.max, measured: m.measured, note: m.note.clone() };
    Measured { metric, value: m.value, limit }.over_message(case)
}

/// The cases named by `--only` (in the file's order), or all of them.
fn select<'a>(cases: &'a [Case], only: &[String]) -> Result<Vec<&'a Case>> {
    for name in only {
        if !cases.iter().any(|c| &c.name == name) {
            let known: Vec<&str> = cases.iter().map(|c| c.name.as_str()).collect();
            bail!("unknown case `{name}`; the limits file has: {}", known.join(", "));
        }
    }
    Ok(cases.iter().filter(|c| only.is_empty() || only.contains(&c.name)).collect())
}

/// The planted fault: [`SELF_TEST_CASE`] with [`DEGRADED_FILE`] must be over its limit.
fn self_test(context: &Context, cases: &[Case], out: &Path) -> Result<SelfTest> {
    let case = cases.iter().find(|c| c.name == SELF_TEST_CASE).with_context(|| {
        format!("the self-test needs the case `{SELF_TEST_CASE}` in the limits file")
    })?;
    eprintln!(
        "gate: self-test: case `{}` with the degraded front end of {DEGRADED_FILE}, which the \
         gate must report over its limit",
        case.name
    );
    let degraded = context.root.join(DEGRADED_FILE);
    let report = run_case(context, case, Some(&degraded), &out.join("self-test").join(&case.name));
    let values: Vec<String> = report
        .metrics
        .iter()
        .map(|(name, m)| format!("{name} = {:.5} (limit {:.4})", m.value, m.max))
        .collect();
    match report.status {
        Status::Over => {
            eprintln!("gate: self-test passed: the degraded run is over: {}", values.join(", "));
            Ok(SelfTest { config: DEGRADED_FILE.to_owned(), noticed: true, case: report })
        }
        Status::Pass => bail!(
            "the gate did not notice a degraded front end: case `{}` with {DEGRADED_FILE} \
             measured {}, within its limits",
            case.name,
            values.join(", ")
        ),
        Status::Error | Status::Skipped => bail!(
            "the self-test run of case `{}` with {DEGRADED_FILE} failed: {}",
            case.name,
            report.message.as_deref().unwrap_or("(no message)")
        ),
    }
}

/// Runs one case into `out` (emptied first) and scores it; failures are recorded in the report,
/// not returned.
fn run_case(context: &Context, case: &Case, config: Option<&Path>, out: &Path) -> CaseReport {
    let mut report = CaseReport {
        name: case.name.clone(),
        dataset: case.dataset.clone(),
        relations: case.relations.clone(),
        status: Status::Pass,
        message: None,
        metrics: Default::default(),
        run: None,
    };
    let dataset: OsString = if case.is_simulated() {
        case.dataset.clone().into()
    } else {
        context.data.join(&case.dataset).into()
    };
    let relations = case.relations.as_ref().map(|r| context.data.join(r));
    let mut missing: Vec<&str> = Vec::new();
    if !case.is_simulated() && !Path::new(&dataset).is_file() {
        missing.push(&case.dataset);
    }
    if let (Some(path), Some(name)) = (&relations, &case.relations)
        && !path.is_file()
    {
        missing.push(name);
    }
    if !missing.is_empty() {
        let message = format!(
            "no {} under {} (set SLAM_DATA)",
            missing.join(" and "),
            context.data.display()
        );
        if context.require_data {
            report.status = Status::Error;
            report.message = Some(format!("{message}; SLAM_REQUIRE_DATA is set"));
        } else {
            eprintln!("gate: skipping case `{}`: {message}", case.name);
            report.status = Status::Skipped;
            report.message = Some(message);
        }
        return report;
    }
    eprintln!("gate: case `{}`", case.name);
    let started = Instant::now();
    let mut run_json = None;
    let outcome =
        measure_case(context, case, &dataset, relations.as_deref(), config, out, &mut run_json);
    if let Some(run) = &run_json {
        report.run = Some(RunFacts::from_run(run, started.elapsed().as_secs_f64()));
    }
    match outcome {
        Ok(measured) => {
            report.status =
                if measured.iter().all(Measured::ok) { Status::Pass } else { Status::Over };
            report.metrics =
                measured.iter().map(|m| (m.metric.name.to_owned(), m.into())).collect();
        }
        Err(err) => {
            report.status = Status::Error;
            report.message = Some(format!("{err:#}"));
        }
    }
    report
}

/// `slam run` (and `slam eval relations`) of one case; the run's JSON goes to `run_json` as soon
/// as it is there.
fn measure_case(
    context: &Context,
    case: &Case,
    dataset: &OsString,
    relations: Option<&Path>,
    config: Option<&Path>,
    out: &Path,
    run_json: &mut Option<Value>,
) -> Result<Vec<Measured>> {
    if out.exists() {
        std::fs::remove_dir_all(out)
            .with_context(|| format!("could not empty {} before the run", out.display()))?;
    }
    let mut command = Command::new(&context.slam);
    command.arg("--json").arg("run").arg(dataset).arg("--out").arg(out);
    if let Some(config) = config {
        command.arg("--config").arg(config);
    }
    let run = slam_json(&context.root, &mut command)?;
    *run_json = Some(run.clone());
    let relations_json = match relations {
        Some(relations) => {
            let mut command = Command::new(&context.slam);
            command
                .args(["--json", "eval", "relations"])
                .arg(relations)
                .arg(out.join("trajectory.tum"));
            Some(slam_json(&context.root, &mut command)?)
        }
        None => None,
    };
    compare::measure(case, &run, relations_json.as_ref())
}

/// Runs a slam command in `root` and returns the JSON object on the last line of its stdout; on
/// failure its stderr is shown and the error names the command.
fn slam_json(root: &Path, command: &mut Command) -> Result<Value> {
    let shown = process::display(command);
    eprintln!("  {shown}");
    let output = command
        .current_dir(root)
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("could not start `{shown}`"))?;
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        eprintln!("--- stderr of `{shown}` ---\n{}\n--- end of stderr ---", stderr.trim_end());
        bail!("`{shown}` failed ({}); its stderr is above", output.status);
    }
    let stdout = String::from_utf8_lossy(&output.stdout);
    let last = stdout
        .lines()
        .rev()
        .find(|line| !line.trim().is_empty())
        .with_context(|| format!("`{shown}` printed nothing on stdout"))?;
    match serde_json::from_str::<Value>(last) {
        Ok(value @ Value::Object(_)) => Ok(value),
        _ => bail!("the last stdout line of `{shown}` is not a JSON object: {last}"),
    }
}

/// Builds slam in release and returns its binary.
fn build_slam(root: &Path) -> Result<PathBuf> {
    let mut command = process::cargo(
        root,
        [
            "build",
            "--release",
            "--locked",
            "-p",
            "slam-cli",
            "--bin",
            "slam",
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
        let is_bin = message["target"]["kind"]
            .as_array()
            .is_some_and(|kinds| kinds.iter().any(|kind| kind == "bin"));
        if message["reason"] == "compiler-artifact"
            && is_bin
            && message["target"]["name"] == "slam"
            && let Some(path) = message["executable"].as_str()
        {
            found = Some(PathBuf::from(path));
        }
    }
    found.context("cargo reported no executable for the `slam` binary of slam-cli")
}

/// `$SLAM_DATA`, else `../shared/datasets` beside the workspace root.
fn data_root(root: &Path) -> PathBuf {
    let dir = match std::env::var_os("SLAM_DATA") {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => root.join("..").join("shared").join("datasets"),
    };
    // Without `..` in the messages, when it exists.
    std::fs::canonicalize(&dir).unwrap_or(dir)
}

/// `path` relative to `root` (with `/`) when inside it, else as given.
fn shown(root: &Path, path: &Path) -> String {
    let absolute = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir().map_or_else(|_| path.to_path_buf(), |dir| dir.join(path))
    };
    match absolute.strip_prefix(root) {
        Ok(relative) => relative.to_string_lossy().replace('\\', "/"),
        Err(_) => path.display().to_string(),
    }
}

/// Reads a `gate.json`.
fn read_report(file: &Path) -> Result<Report> {
    let text = std::fs::read_to_string(file)
        .with_context(|| format!("could not read {}", file.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("{} is not a gate.json of `cargo xtask gate`", file.display()))
}

/// `--write-readme`: the README's generated block rewritten from [`RESULTS_FILE`].
fn write_readme(root: &Path) -> Result<()> {
    let report = read_report(&root.join(RESULTS_FILE))?;
    let path = root.join(README_FILE);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("could not read {}", path.display()))?;
    let new = readme::rewrite(&text, &report::markdown_table(&report)).context(README_FILE)?;
    if new == text {
        eprintln!("{README_FILE}: the accuracy table is already that of {RESULTS_FILE}");
    } else {
        std::fs::write(&path, new)
            .with_context(|| format!("could not write {}", path.display()))?;
        eprintln!("{README_FILE}: the accuracy table rewritten from {RESULTS_FILE}");
    }
    Ok(())
}

/// The README table of a `gate.json` text (read from `file`, for messages).
pub(crate) fn table_of(results: &str, file: &str) -> Result<String> {
    let report: Report = serde_json::from_str(results)
        .with_context(|| format!("{file} is not a gate.json of `cargo xtask gate`"))?;
    Ok(report::markdown_table(&report))
}

/// The tidy check of the README: if `readme` has the generated block, it must be the table of
/// `results` (the text of [`RESULTS_FILE`], `None` when it does not exist).
pub(crate) fn check_readme(readme: &str, results: Option<&str>) -> Result<()> {
    if !readme.contains(readme::BEGIN) && !readme.contains(readme::END) {
        return Ok(());
    }
    let results = results.with_context(|| {
        format!("has the accuracy-gate block but {RESULTS_FILE} does not exist")
    })?;
    readme::check(readme, &table_of(results, RESULTS_FILE)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Turns string literals into an argument vector.
    fn args(items: &[&str]) -> Vec<String> {
        items.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn parses_the_command_line() {
        assert_eq!(Args::parse(&[]).unwrap(), Args::Run(RunArgs::default()));
        let parsed = Args::parse(&args(&[
            "--json",
            "--limits",
            "l.toml",
            "--out=o",
            "--config",
            "c.toml",
            "--only",
            "intel",
            "--only=aces",
            "--slam",
            "/bin/slam",
            "--self-test",
        ]))
        .unwrap();
        assert_eq!(
            parsed,
            Args::Run(RunArgs {
                json: true,
                limits: Some("l.toml".into()),
                out: Some("o".into()),
                config: Some("c.toml".into()),
                only: args(&["intel", "aces"]),
                slam: Some("/bin/slam".into()),
                self_test: true,
            })
        );
        assert_eq!(Args::parse(&args(&["table", "g.json"])).unwrap(), Args::Table("g.json".into()));
        assert_eq!(Args::parse(&args(&["--write-readme"])).unwrap(), Args::WriteReadme);
        assert_eq!(Args::ci(), Args::Run(RunArgs { self_test: true, ..RunArgs::default() }));
        for bad in [
            &["--limits"][..],
            &["--fast"],
            &["--json=1"],
            &["table"],
            &["table", "a", "b"],
            &["--write-readme", "--json"],
            &["--json", "--write-readme"],
            &["intel"],
        ] {
            assert!(Args::parse(&args(bad)).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn only_selects_known_cases() {
        let text = std::fs::read_to_string(process::workspace_root().join(LIMITS_FILE)).unwrap();
        let cases = limits::parse(&text, LIMITS_FILE).unwrap();
        assert_eq!(select(&cases, &[]).unwrap().len(), cases.len());
        let picked = select(&cases, &args(&["crowd", "intel"])).unwrap();
        let names: Vec<&str> = picked.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["intel", "crowd"]);
        let message = format!("{:#}", select(&cases, &args(&["nope"])).unwrap_err());
        assert!(message.contains("unknown case `nope`") && message.contains("aces"), "{message}");
    }

    #[test]
    fn readme_check_compares_the_block_with_the_results() {
        let report = report::tests::sample();
        let results = serde_json::to_string(&report).unwrap();
        let table = report::markdown_table(&report);
        let good = format!("# x\n{}\n{table}{}\n", readme::BEGIN, readme::END);
        check_readme(&good, Some(&results)).unwrap();
        check_readme("# no block\n", None).unwrap();
        let message = format!("{:#}", check_readme(&good, None).unwrap_err());
        assert!(message.contains("docs/results/gate.json does not exist"), "{message}");
        let planted = good.replace("0.0133 ≤ 0.0135", "0.0120 ≤ 0.0135");
        let message = format!("{:#}", check_readme(&planted, Some(&results)).unwrap_err());
        assert!(message.contains("not the table of docs/results/gate.json"), "{message}");
    }

    #[test]
    fn the_committed_results_render() {
        let report = read_report(&process::workspace_root().join(RESULTS_FILE)).unwrap();
        let table = report::markdown_table(&report);
        for case in &report.cases {
            assert!(table.contains(&format!("| {} |", case.name)), "{table}");
        }
        assert!(report.self_test.is_some_and(|s| s.noticed), "the results come from --self-test");
    }

    #[test]
    fn over_messages_come_from_the_report() {
        let report = report::tests::sample();
        let aces = &report.cases[1];
        let message = over_message(&aces.name, "trans_mean_m", &aces.metrics["trans_mean_m"]);
        assert_eq!(
            message,
            "accuracy gate: aces trans_mean_m = 0.03569 is over its limit 0.0340 (0.0357 when \
             the limit was set)"
        );
    }
}
