//! What the gate writes: `gate.json` (the [`Report`]), the readable table on stderr and the
//! Markdown table of the README.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use super::compare::Measured;
use super::limits::METRICS;

/// The whole of `gate.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Report {
    /// `git rev-parse HEAD` of the checkout measured (null outside git).
    pub(crate) git_commit: Option<String>,
    /// The limits file, relative to the workspace root when inside it.
    pub(crate) limits_file: String,
    /// The `--config` file of the cases' runs, if any.
    pub(crate) config: Option<String>,
    /// Whether every case that ran is within its limits and none failed.
    pub(crate) passed: bool,
    /// Seconds the gate took, the self-test included, the build of slam excluded.
    pub(crate) wall_s: f64,
    /// The planted fault (`--self-test`), if it ran.
    pub(crate) self_test: Option<SelfTest>,
    /// The cases, in the limits file's order.
    pub(crate) cases: Vec<CaseReport>,
}

/// The planted-fault run: the self-test case with the degraded configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct SelfTest {
    /// The degraded `slam run --config` file.
    pub(crate) config: String,
    /// Whether the gate reported the degraded run over a limit (it must).
    pub(crate) noticed: bool,
    /// The degraded run.
    pub(crate) case: CaseReport,
}

/// The outcome of one case.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum Status {
    /// Every metric within its limit.
    Pass,
    /// Some metric over its limit.
    Over,
    /// slam failed or printed something the gate cannot read.
    Error,
    /// The dataset is missing (and `SLAM_REQUIRE_DATA` is not set).
    Skipped,
}

impl Status {
    /// The word shown in the tables.
    fn word(self) -> &'static str {
        match self {
            Self::Pass => "ok",
            Self::Over => "OVER",
            Self::Error => "ERROR",
            Self::Skipped => "skipped",
        }
    }
}

/// One case in `gate.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct CaseReport {
    /// The case's name.
    pub(crate) name: String,
    /// Its dataset as the limits file writes it.
    pub(crate) dataset: String,
    /// Its relations file as the limits file writes it.
    pub(crate) relations: Option<String>,
    /// The outcome.
    pub(crate) status: Status,
    /// Why it was skipped or failed.
    pub(crate) message: Option<String>,
    /// The limited metrics that were measured, by name.
    pub(crate) metrics: BTreeMap<String, MetricReport>,
    /// Facts of the `slam run` (not limited), when it ran.
    pub(crate) run: Option<RunFacts>,
}

/// One measured metric in `gate.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct MetricReport {
    /// The value measured now.
    pub(crate) value: f64,
    /// Its limit.
    pub(crate) max: f64,
    /// The value measured when the limit was set.
    pub(crate) measured: f64,
    /// When and on what the limit was set.
    pub(crate) note: Option<String>,
    /// `value <= max`.
    pub(crate) ok: bool,
}

impl From<&Measured> for MetricReport {
    fn from(m: &Measured) -> Self {
        Self {
            value: m.value,
            max: m.limit.max,
            measured: m.limit.measured,
            note: m.limit.note.clone(),
            ok: m.ok(),
        }
    }
}

/// What `slam --json run` printed about the run itself (not limited; any may be missing).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct RunFacts {
    /// The pipeline's wall time (s) as slam measured it.
    pub(crate) wall_s: Option<f64>,
    /// Seconds of data per second of wall time.
    pub(crate) realtime_factor: Option<f64>,
    /// Loop closures accepted.
    pub(crate) loop_closures: Option<u64>,
    /// Keyframes.
    pub(crate) keyframes: Option<u64>,
    /// Scans.
    pub(crate) scans: Option<u64>,
    /// Seconds the gate spent on the case: `slam run` and `slam eval` together, start-up and
    /// output files included.
    pub(crate) elapsed_s: f64,
}

impl RunFacts {
    /// The facts in the JSON of `slam --json run`.
    pub(crate) fn from_run(run: &serde_json::Value, elapsed_s: f64) -> Self {
        Self {
            wall_s: run.get("wall_s").and_then(serde_json::Value::as_f64),
            realtime_factor: run.get("realtime_factor").and_then(serde_json::Value::as_f64),
            loop_closures: run.get("loop_closures").and_then(serde_json::Value::as_u64),
            keyframes: run.get("keyframes").and_then(serde_json::Value::as_u64),
            scans: run.get("scans").and_then(serde_json::Value::as_u64),
            elapsed_s,
        }
    }
}

/// An optional number for a table, with `decimals` decimals, `-` when missing.
fn optional<T: std::fmt::Display>(value: Option<T>, decimals: usize) -> String {
    value.map_or_else(|| "-".to_owned(), |v| format!("{v:.decimals$}"))
}

/// The readable table of `report` for stderr: one row per metric (one per case that did not
/// measure), then the runs' facts.
pub(crate) fn text_table(report: &Report) -> String {
    let mut rows: Vec<[String; 6]> =
        vec![["case", "metric", "value", "limit", "when set", "result"].map(str::to_owned)];
    let cases = report
        .self_test
        .iter()
        .map(|s| (&s.case, true))
        .chain(report.cases.iter().map(|c| (c, false)));
    for (case, degraded) in cases.clone() {
        let name = if degraded { format!("{} (degraded)", case.name) } else { case.name.clone() };
        if case.metrics.is_empty() {
            let why = case.message.as_deref().unwrap_or_default();
            rows.push([
                name,
                "-".to_owned(),
                "-".to_owned(),
                "-".to_owned(),
                "-".to_owned(),
                format!("{}: {}", case.status.word(), why.lines().next().unwrap_or_default()),
            ]);
            continue;
        }
        for metric in METRICS {
            if let Some(m) = case.metrics.get(metric.name) {
                rows.push([
                    name.clone(),
                    metric.name.to_owned(),
                    format!("{:.5}", m.value),
                    format!("{:.4}", m.max),
                    format!("{:.4}", m.measured),
                    if m.ok { "ok" } else { "OVER" }.to_owned(),
                ]);
            }
        }
    }
    let mut out = String::new();
    let commit = report.git_commit.as_deref().map_or("no commit", |c| &c[..c.len().min(12)]);
    let _ = writeln!(out, "\naccuracy gate ({}, {commit}):", report.limits_file);
    write_columns(&mut out, &rows);
    let mut facts: Vec<[String; 6]> = vec![
        ["case", "slam wall_s", "realtime", "keyframes", "loops", "elapsed_s"].map(str::to_owned),
    ];
    for (case, degraded) in cases {
        if let Some(run) = &case.run {
            let name =
                if degraded { format!("{} (degraded)", case.name) } else { case.name.clone() };
            facts.push([
                name,
                optional(run.wall_s, 2),
                optional(run.realtime_factor, 1),
                optional(run.keyframes, 0),
                optional(run.loop_closures, 0),
                format!("{:.1}", run.elapsed_s),
            ]);
        }
    }
    if facts.len() > 1 {
        out.push('\n');
        write_columns(&mut out, &facts);
    }
    let verdict = if report.passed { "passed" } else { "FAILED" };
    let skipped = report.cases.iter().filter(|c| c.status == Status::Skipped).count();
    let skipped = if skipped > 0 { format!(", {skipped} case(s) skipped") } else { String::new() };
    let _ = writeln!(
        out,
        "\naccuracy gate {verdict} in {:.1} s (the build excluded{skipped})",
        report.wall_s
    );
    out
}

/// Writes `rows` as left-aligned columns, two spaces apart, indented by two.
fn write_columns<const N: usize>(out: &mut String, rows: &[[String; N]]) {
    let mut widths = [0; N];
    for row in rows {
        for (width, cell) in widths.iter_mut().zip(row) {
            *width = (*width).max(cell.chars().count());
        }
    }
    for row in rows {
        let mut line = String::from(" ");
        for (width, cell) in widths.iter().zip(row) {
            let _ = write!(line, " {cell:<width$} ");
        }
        let _ = writeln!(out, "{}", line.trim_end());
    }
}

/// A table cell: `|` escaped, line breaks made spaces.
fn cell(text: &str) -> String {
    text.replace('|', "\\|").replace('\n', " ")
}

/// The README's Markdown table of `report`: one row per case (the self-test is left out), a
/// column per metric that any case limits (`value ≤ limit`, or `**value > limit**`), the case's
/// result and the notes of its limits.
pub(crate) fn markdown_table(report: &Report) -> String {
    let metrics: Vec<_> = METRICS
        .iter()
        .filter(|m| report.cases.iter().any(|c| c.metrics.contains_key(m.name)))
        .collect();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "`cargo xtask gate` (limits in `{}`; the numbers of `docs/results/gate.json`, written \
         by `cargo xtask gate --write-readme`): `value ≤ limit` per metric, release `slam run` \
         with the default configuration.",
        report.limits_file
    );
    out.push('\n');
    out.push_str("| case | dataset |");
    for metric in &metrics {
        let _ = write!(out, " {} |", metric.header);
    }
    out.push_str(" loop closures | × real time | gate |\n|---|---|");
    for _ in &metrics {
        out.push_str("---|");
    }
    out.push_str("---|---|---|\n");
    for case in &report.cases {
        let dataset = match &case.relations {
            Some(relations) => format!("`{}` (relations `{}`)", case.dataset, relations),
            None => format!("`{}`", case.dataset),
        };
        let _ = write!(out, "| {} | {} |", cell(&case.name), cell(&dataset));
        for metric in &metrics {
            let text = match case.metrics.get(metric.name) {
                Some(m) if m.ok => format!("{:.4} ≤ {:.4}", m.value, m.max),
                Some(m) => format!("**{:.4} > {:.4}**", m.value, m.max),
                None => "-".to_owned(),
            };
            let _ = write!(out, " {text} |");
        }
        let run = case.run.as_ref();
        let _ = writeln!(
            out,
            " {} | {} | {} |",
            optional(run.and_then(|r| r.loop_closures), 0),
            optional(run.and_then(|r| r.realtime_factor), 1),
            case.status.word()
        );
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A report with a passing relations case, an over one, a skipped one and a self-test.
    pub(crate) fn sample() -> Report {
        let metric = |value: f64, max: f64, measured, note: Option<&str>| MetricReport {
            value,
            max,
            measured,
            note: note.map(str::to_owned),
            ok: value <= max,
        };
        let run = RunFacts {
            wall_s: Some(30.5),
            realtime_factor: Some(90.2),
            loop_closures: Some(12),
            keyframes: Some(500),
            scans: Some(13000),
            elapsed_s: 32.0,
        };
        let intel = CaseReport {
            name: "intel".to_owned(),
            dataset: "carmen/intel.clf.bz2".to_owned(),
            relations: Some("carmen/intel.relations".to_owned()),
            status: Status::Pass,
            message: None,
            metrics: BTreeMap::from([
                ("trans_mean_m".to_owned(), metric(0.0133, 0.0135, 0.0133, Some("set | now"))),
                ("rot_mean_deg".to_owned(), metric(0.206, 0.4, 0.206, Some("set | now"))),
            ]),
            run: Some(run.clone()),
        };
        let aces = CaseReport {
            name: "aces".to_owned(),
            dataset: "carmen/aces.clf.bz2".to_owned(),
            relations: Some("carmen/aces.relations".to_owned()),
            status: Status::Over,
            message: None,
            metrics: BTreeMap::from([(
                "trans_mean_m".to_owned(),
                metric(0.03569, 0.034, 0.0357, None),
            )]),
            run: Some(run.clone()),
        };
        let crowd = CaseReport {
            name: "crowd".to_owned(),
            dataset: "carmen/crowd.clf".to_owned(),
            relations: None,
            status: Status::Skipped,
            message: Some("no carmen/crowd.clf under /data".to_owned()),
            metrics: BTreeMap::new(),
            run: None,
        };
        let degraded = CaseReport {
            name: "office".to_owned(),
            dataset: "sim:office".to_owned(),
            relations: None,
            status: Status::Over,
            message: None,
            metrics: BTreeMap::from([("ate_rmse_m".to_owned(), metric(0.2, 0.05, 0.045, None))]),
            run: Some(run),
        };
        Report {
            git_commit: Some("0123456789abcdef".to_owned()),
            limits_file: "tools/accuracy-gate/limits.toml".to_owned(),
            config: None,
            passed: false,
            wall_s: 100.0,
            self_test: Some(SelfTest {
                config: "tools/accuracy-gate/degraded.toml".to_owned(),
                noticed: true,
                case: degraded,
            }),
            cases: vec![intel, aces, crowd],
        }
    }

    #[test]
    fn markdown_table_has_a_row_per_case_and_a_column_per_metric() {
        let table = markdown_table(&sample());
        let lines: Vec<&str> = table.lines().collect();
        assert!(!lines[0].contains("0123456789ab"), "no commit in the table: {table}");
        assert_eq!(lines[1], "");
        assert_eq!(
            lines[2],
            "| case | dataset | relations trans (m) | relations rot (°) | loop closures | \
             × real time | gate |"
        );
        assert_eq!(lines[3], "|---|---|---|---|---|---|---|");
        assert_eq!(
            lines[4],
            "| intel | `carmen/intel.clf.bz2` (relations `carmen/intel.relations`) | \
             0.0133 ≤ 0.0135 | 0.2060 ≤ 0.4000 | 12 | 90.2 | ok |"
        );
        assert_eq!(
            lines[5],
            "| aces | `carmen/aces.clf.bz2` (relations `carmen/aces.relations`) | \
             **0.0357 > 0.0340** | - | 12 | 90.2 | OVER |"
        );
        assert_eq!(lines[6], "| crowd | `carmen/crowd.clf` | - | - | - | - | skipped |");
        assert_eq!(lines.len(), 7, "the self-test is not a row: {table}");
    }

    #[test]
    fn text_table_lists_every_metric_and_the_run_facts() {
        let text = text_table(&sample());
        assert!(
            text.contains("office (degraded)  ate_rmse_m    0.20000  0.0500  0.0450    OVER"),
            "{text}"
        );
        assert!(
            text.contains("aces               trans_mean_m  0.03569  0.0340  0.0357    OVER"),
            "{text}"
        );
        assert!(text.contains("crowd              -"), "{text}");
        assert!(text.contains("skipped: no carmen/crowd.clf under /data"), "{text}");
        assert!(text.contains("30.50"), "{text}");
        let verdict = "accuracy gate FAILED in 100.0 s (the build excluded, 1 case(s) skipped)";
        assert!(text.contains(verdict), "{text}");
    }

    #[test]
    fn report_round_trips_through_json() {
        let report = sample();
        let text = serde_json::to_string_pretty(&report).unwrap();
        assert!(text.contains("\"status\": \"over\""), "{text}");
        let back: Report = serde_json::from_str(&text).unwrap();
        assert_eq!(back, report);
    }
}
