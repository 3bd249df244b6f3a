//! The limits file of the accuracy gate (`tools/accuracy-gate/limits.toml`): which cases run and
//! the largest value each of their metrics may take.

use std::collections::BTreeMap;

use anyhow::{Context as _, Result, bail};
use serde::Deserialize;

/// Where a metric's value comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Source {
    /// `slam --json eval relations REL OUT/trajectory.tum` (the case needs `relations`).
    Relations,
    /// `slam --json run DATASET` itself.
    Run,
}

/// A metric the gate can limit.
#[derive(Debug, PartialEq)]
pub(crate) struct Metric {
    /// Its name in the limits file and in `gate.json`.
    pub(crate) name: &'static str,
    /// Where its value comes from.
    pub(crate) source: Source,
    /// Its key in that JSON.
    pub(crate) key: &'static str,
    /// The column header of the README table.
    pub(crate) header: &'static str,
}

/// Every metric the gate knows, in the order the tables show them.
pub(crate) const METRICS: &[Metric] = &[
    Metric {
        name: "trans_mean_m",
        source: Source::Relations,
        key: "trans_mean",
        header: "relations trans (m)",
    },
    Metric {
        name: "rot_mean_deg",
        source: Source::Relations,
        key: "rot_mean_deg",
        header: "relations rot (°)",
    },
    Metric { name: "ate_rmse_m", source: Source::Run, key: "ate_rmse_m", header: "ATE RMSE (m)" },
];

/// The metric called `name`, if the gate knows it.
pub(crate) fn metric(name: &str) -> Option<&'static Metric> {
    METRICS.iter().find(|m| m.name == name)
}

/// The limit of one metric.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Limit {
    /// The largest value that passes (inclusive).
    pub(crate) max: f64,
    /// The value measured when the limit was set.
    pub(crate) measured: f64,
    /// When and on what the limit was set.
    #[serde(default)]
    pub(crate) note: Option<String>,
}

/// One case of the gate: a dataset run with `slam run`, scored by its limited metrics.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Case {
    /// A short name (letters, digits, `-`, `_`): the folder of its run under the gate's `--out`.
    pub(crate) name: String,
    /// A path relative to `$SLAM_DATA`, or a built-in scenario `sim:NAME`.
    pub(crate) dataset: String,
    /// A relations file relative to `$SLAM_DATA`, scored with `slam eval relations`.
    pub(crate) relations: Option<String>,
    /// The limited metrics, in the order of [`METRICS`].
    pub(crate) limits: Vec<(&'static Metric, Limit)>,
}

impl Case {
    /// Whether the dataset is a built-in scenario (no file needed).
    pub(crate) fn is_simulated(&self) -> bool {
        self.dataset.starts_with("sim:")
    }
}

/// The file as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    /// The `[[case]]` tables.
    case: Vec<CaseTable>,
}

/// One `[[case]]` table as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseTable {
    /// See [`Case::name`].
    name: String,
    /// See [`Case::dataset`].
    dataset: String,
    /// See [`Case::relations`].
    #[serde(default)]
    relations: Option<String>,
    /// Metric name -> limit.
    limits: BTreeMap<String, Limit>,
}

/// Parses the limits file `text`, read from `file` (used in messages). Errors name the file, the
/// case and the key: unknown keys, missing fields, unknown metrics, relations metrics without
/// `relations`, numbers that are not finite and non-negative, repeated or malformed names.
pub(crate) fn parse(text: &str, file: &str) -> Result<Vec<Case>> {
    let parsed: File = toml::from_str(text).with_context(|| format!("{file}: invalid limits"))?;
    if parsed.case.is_empty() {
        bail!("{file}: no `[[case]]`");
    }
    let mut cases: Vec<Case> = Vec::with_capacity(parsed.case.len());
    for table in parsed.case {
        let name = table.name;
        let at = format!("{file}: case `{name}`");
        if name.is_empty()
            || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            bail!("{at}: `name` must be letters, digits, `-` and `_` only (it names a folder)");
        }
        if cases.iter().any(|c| c.name == name) {
            bail!("{at}: `name` is repeated; each case needs its own");
        }
        if table.dataset.is_empty() {
            bail!("{at}: `dataset` is empty");
        }
        if table.limits.is_empty() {
            bail!("{at}: `[case.limits]` is empty; a case limits at least one metric");
        }
        let mut limits = Vec::with_capacity(table.limits.len());
        for (key, limit) in table.limits {
            let Some(metric) = metric(&key) else {
                let known: Vec<&str> = METRICS.iter().map(|m| m.name).collect();
                bail!("{at}: unknown metric `limits.{key}`; known metrics: {}", known.join(", "));
            };
            if metric.source == Source::Relations && table.relations.is_none() {
                bail!(
                    "{at}: `limits.{key}` is scored with `slam eval relations`, but the case has \
                     no `relations` file"
                );
            }
            for (field, value) in [("max", limit.max), ("measured", limit.measured)] {
                if !value.is_finite() || value < 0.0 {
                    bail!(
                        "{at}: `limits.{key}.{field}` = {value} is not a finite non-negative \
                         number"
                    );
                }
            }
            limits.push((metric, limit));
        }
        limits.sort_by_key(|(metric, _)| METRICS.iter().position(|m| m == *metric));
        cases.push(Case { name, dataset: table.dataset, relations: table.relations, limits });
    }
    Ok(cases)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A valid file with a relations case and a simulated one.
    const GOOD: &str = r#"
[[case]]
name = "intel"
dataset = "carmen/intel.clf.bz2"
relations = "carmen/intel.relations"
[case.limits]
trans_mean_m = { max = 0.0135, measured = 0.0133, note = "set on 2025-01-01" }
rot_mean_deg = { max = 0.40, measured = 0.206 }

[[case]]
name = "office"
dataset = "sim:office"
[case.limits]
ate_rmse_m = { max = 0.05, measured = 0.045 }
"#;

    /// The error chain of parsing `text` as `limits.toml`.
    fn error(text: &str) -> String {
        format!("{:#}", parse(text, "limits.toml").unwrap_err())
    }

    #[test]
    fn parses_a_good_file_in_metric_order() {
        let cases = parse(GOOD, "limits.toml").unwrap();
        assert_eq!(cases.len(), 2);
        let intel = &cases[0];
        assert_eq!(intel.name, "intel");
        assert_eq!(intel.relations.as_deref(), Some("carmen/intel.relations"));
        assert!(!intel.is_simulated());
        let names: Vec<&str> = intel.limits.iter().map(|(m, _)| m.name).collect();
        assert_eq!(names, ["trans_mean_m", "rot_mean_deg"]);
        assert_eq!(intel.limits[0].1.max, 0.0135);
        assert_eq!(intel.limits[0].1.note.as_deref(), Some("set on 2025-01-01"));
        assert_eq!(intel.limits[1].1.note, None);
        assert!(cases[1].is_simulated());
        assert_eq!(cases[1].limits[0].0.key, "ate_rmse_m");
    }

    #[test]
    fn the_committed_limits_file_parses() {
        let path = crate::process::workspace_root().join(super::super::LIMITS_FILE);
        let text = std::fs::read_to_string(&path).unwrap();
        let cases = parse(&text, super::super::LIMITS_FILE).unwrap();
        let names: Vec<&str> = cases.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["intel", "aces", "office", "crowd"]);
        assert!(names.contains(&super::super::SELF_TEST_CASE));
    }

    #[test]
    fn unknown_keys_are_refused_with_file_and_key() {
        let message = error(&GOOD.replace("relations = \"carmen", "relation = \"carmen"));
        assert!(message.contains("limits.toml"), "{message}");
        assert!(message.contains("relation"), "{message}");
        let message = error(&GOOD.replace("note = ", "comment = "));
        assert!(message.contains("unknown field `comment`"), "{message}");
        let message = error(&GOOD.replace("ate_rmse_m =", "ate_m ="));
        assert!(message.contains("case `office`: unknown metric `limits.ate_m`"), "{message}");
    }

    #[test]
    fn a_missing_max_is_refused() {
        let message = error(&GOOD.replace("max = 0.05, ", ""));
        assert!(message.contains("limits.toml"), "{message}");
        assert!(message.contains("missing field `max`"), "{message}");
        assert!(message.contains("ate_rmse_m"), "{message}");
    }

    #[test]
    fn non_finite_and_negative_numbers_are_refused() {
        for (bad, key) in [
            ("max = nan", "limits.trans_mean_m.max"),
            ("max = inf", "limits.trans_mean_m.max"),
            ("max = -0.1", "limits.trans_mean_m.max"),
        ] {
            let message = error(&GOOD.replace("max = 0.0135", bad));
            assert!(message.contains(&format!("limits.toml: case `intel`: `{key}`")), "{message}");
        }
        let message = error(&GOOD.replace("measured = 0.045", "measured = -inf"));
        assert!(message.contains("`limits.ate_rmse_m.measured` = -inf"), "{message}");
    }

    #[test]
    fn malformed_cases_are_refused() {
        let message = error(&GOOD.replace("name = \"office\"", "name = \"intel\""));
        assert!(message.contains("case `intel`: `name` is repeated"), "{message}");
        let message = error(&GOOD.replace("name = \"office\"", "name = \"../x\""));
        assert!(message.contains("names a folder"), "{message}");
        let message = error(&GOOD.replace("ate_rmse_m =", "trans_mean_m ="));
        assert!(message.contains("no `relations` file"), "{message}");
        assert!(error("case = []").contains("no `[[case]]`"));
    }
}
