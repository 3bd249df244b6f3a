//! Reading a case's metrics out of slam's JSON and comparing them to their limits.

use anyhow::{Result, bail};
use serde_json::Value;

use super::limits::{Case, Limit, Metric, Source};

/// One metric of a case as measured, with its limit.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Measured {
    /// The metric.
    pub(crate) metric: &'static Metric,
    /// Its value in this run.
    pub(crate) value: f64,
    /// Its limit.
    pub(crate) limit: Limit,
}

impl Measured {
    /// Whether the value is within the limit (a value equal to `max` passes).
    pub(crate) fn ok(&self) -> bool {
        self.value <= self.limit.max
    }

    /// The failure message of a value over its limit, naming the case and the metric.
    pub(crate) fn over_message(&self, case: &str) -> String {
        format!(
            "accuracy gate: {case} {} = {:.5} is over its limit {:.4} ({:.4} when the limit was \
             set)",
            self.metric.name, self.value, self.limit.max, self.limit.measured
        )
    }
}

/// The value of `metric` in the JSON of `slam --json run` (`run`) or of `slam --json eval
/// relations` (`relations`, when the case has a relations file): an error naming the metric and
/// the key when it is missing, null or not a number.
pub(crate) fn value_of(metric: &Metric, run: &Value, relations: Option<&Value>) -> Result<f64> {
    let (json, printed_by) = match metric.source {
        Source::Run => (Some(run), "slam run"),
        Source::Relations => (relations, "slam eval relations"),
    };
    let Some(json) = json else {
        bail!("metric `{}` needs `slam eval relations`, which did not run", metric.name);
    };
    match json.get(metric.key) {
        Some(value) => match value.as_f64() {
            Some(number) => Ok(number),
            None if value.is_null() => bail!(
                "metric `{}`: {printed_by} printed `{}` as null (slam run has an ATE only for a \
                 dataset with ground truth, sim:NAME or a slam sim folder)",
                metric.name,
                metric.key
            ),
            None => bail!(
                "metric `{}`: {printed_by} printed `{}` = {value}, not a number",
                metric.name,
                metric.key
            ),
        },
        None => {
            bail!("metric `{}`: the JSON of {printed_by} has no key `{}`", metric.name, metric.key)
        }
    }
}

/// Every limited metric of `case`, measured; the first metric that cannot be read is an error.
pub(crate) fn measure(
    case: &Case,
    run: &Value,
    relations: Option<&Value>,
) -> Result<Vec<Measured>> {
    case.limits
        .iter()
        .map(|(metric, limit)| {
            Ok(Measured { metric, value: value_of(metric, run, relations)?, limit: limit.clone() })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::super::limits::{METRICS, metric};
    use super::*;

    /// A relations case limiting both relations metrics.
    fn case() -> Case {
        let limit = |max, measured| Limit { max, measured, note: None };
        Case {
            name: "aces".to_owned(),
            dataset: "carmen/aces.clf.bz2".to_owned(),
            relations: Some("carmen/aces.relations".to_owned()),
            limits: vec![(&METRICS[0], limit(0.034, 0.0348)), (&METRICS[1], limit(0.4, 0.3))],
        }
    }

    #[test]
    fn a_value_over_its_limit_fails_with_the_message() {
        let relations = json!({"n": 10, "trans_mean": 0.035689, "rot_mean_deg": 0.3182});
        let measured = measure(&case(), &json!({}), Some(&relations)).unwrap();
        assert!(!measured[0].ok());
        assert_eq!(
            measured[0].over_message("aces"),
            "accuracy gate: aces trans_mean_m = 0.03569 is over its limit 0.0340 (0.0348 when \
             the limit was set)"
        );
        assert!(measured[1].ok());
        assert_eq!(measured[1].value, 0.3182);
    }

    #[test]
    fn a_value_equal_to_its_limit_passes() {
        let relations = json!({"trans_mean": 0.034, "rot_mean_deg": 0.4});
        let measured = measure(&case(), &json!({}), Some(&relations)).unwrap();
        assert!(measured.iter().all(Measured::ok), "{measured:?}");
    }

    #[test]
    fn a_missing_metric_is_an_error_naming_it() {
        let relations = json!({"trans_mean": 0.03});
        let message = format!("{:#}", measure(&case(), &json!({}), Some(&relations)).unwrap_err());
        assert!(message.contains("metric `rot_mean_deg`"), "{message}");
        assert!(message.contains("has no key `rot_mean_deg`"), "{message}");

        let ate = metric("ate_rmse_m").unwrap();
        let message =
            format!("{:#}", value_of(ate, &json!({"ate_rmse_m": null}), None).unwrap_err());
        assert!(message.contains("`ate_rmse_m` as null"), "{message}");
        let message =
            format!("{:#}", value_of(ate, &json!({"ate_rmse_m": "x"}), None).unwrap_err());
        assert!(message.contains("not a number"), "{message}");
        assert_eq!(value_of(ate, &json!({"ate_rmse_m": 0.05}), None).unwrap(), 0.05);

        let message = format!("{:#}", measure(&case(), &json!({}), None).unwrap_err());
        assert!(message.contains("did not run"), "{message}");
    }
}
