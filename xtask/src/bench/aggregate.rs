//! Combining the JSON outputs of several runs of one benchmark into one.

use anyhow::{Result, bail};
use serde_json::{Map, Number, Value};

/// Combines the outputs of `runs` (at least one), value by value:
///
/// - numbers: the median across runs (for an even number of runs, the mean of the two middle
///   values); integers that are identical in every run stay integers, everything else becomes a
///   float;
/// - arrays: element by element (every run must have the same length);
/// - objects: key by key (every run must have the same keys);
/// - strings, booleans and nulls: must be equal in every run.
///
/// Errors name the path of the value (`files[2].final_cost`) and the runs that disagree.
pub(crate) fn aggregate(runs: &[Value]) -> Result<Value> {
    let values: Vec<&Value> = runs.iter().collect();
    if values.is_empty() {
        bail!("no runs to aggregate");
    }
    aggregate_at("", &values)
}

/// [`aggregate`] of the values at `path` (one per run, at least one).
fn aggregate_at(path: &str, values: &[&Value]) -> Result<Value> {
    let first = values[0];
    if let Some((run, other)) =
        values.iter().enumerate().find(|(_, v)| type_name(v) != type_name(first))
    {
        bail!(
            "{}: a {} in run 1 but a {} in run {}",
            shown(path),
            type_name(first),
            type_name(other),
            run + 1
        );
    }
    match first {
        Value::Number(_) => median_number(values),
        Value::Array(items) => {
            let mut out = Vec::with_capacity(items.len());
            for (run, value) in values.iter().enumerate() {
                let len = value.as_array().map_or(0, Vec::len);
                if len != items.len() {
                    bail!(
                        "{}: an array of {} items in run 1 but of {len} in run {}",
                        shown(path),
                        items.len(),
                        run + 1
                    );
                }
            }
            for index in 0..items.len() {
                let column: Vec<&Value> = values.iter().map(|v| &v[index]).collect();
                out.push(aggregate_at(&format!("{path}[{index}]"), &column)?);
            }
            Ok(Value::Array(out))
        }
        Value::Object(fields) => {
            for (run, value) in values.iter().enumerate() {
                let other = value.as_object().map_or_else(Vec::new, |o| o.keys().collect());
                let keys: Vec<&String> = fields.keys().collect();
                if other != keys {
                    bail!(
                        "{}: keys {keys:?} in run 1 but {other:?} in run {}",
                        shown(path),
                        run + 1
                    );
                }
            }
            let mut out = Map::new();
            for key in fields.keys() {
                let column: Vec<&Value> = values.iter().map(|v| &v[key]).collect();
                let child = if path.is_empty() { key.clone() } else { format!("{path}.{key}") };
                out.insert(key.clone(), aggregate_at(&child, &column)?);
            }
            Ok(Value::Object(out))
        }
        Value::String(_) | Value::Bool(_) | Value::Null => {
            if let Some((run, other)) = values.iter().enumerate().find(|(_, v)| **v != first) {
                bail!("{}: {first} in run 1 but {other} in run {}", shown(path), run + 1);
            }
            Ok(first.clone())
        }
    }
}

/// The median of numbers; the integer itself when every run gave the same integer.
fn median_number(values: &[&Value]) -> Result<Value> {
    let first = values[0];
    if (first.is_i64() || first.is_u64()) && values.iter().all(|v| v == &first) {
        return Ok(first.clone());
    }
    let mut numbers: Vec<f64> = values.iter().filter_map(|v| v.as_f64()).collect();
    numbers.sort_by(f64::total_cmp);
    let median = median(&numbers);
    Number::from_f64(median)
        .map(Value::Number)
        .ok_or_else(|| anyhow::anyhow!("the median {median} is not a finite number"))
}

/// The median of sorted, non-empty `numbers`: the middle one, or the mean of the two middle
/// ones for an even count.
fn median(numbers: &[f64]) -> f64 {
    let mid = numbers.len() / 2;
    if numbers.len() % 2 == 1 { numbers[mid] } else { 0.5 * (numbers[mid - 1] + numbers[mid]) }
}

/// The JSON type of a value, for messages.
fn type_name(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "boolean",
        Value::Number(_) => "number",
        Value::String(_) => "string",
        Value::Array(_) => "array",
        Value::Object(_) => "object",
    }
}

/// A value path for messages (``key `files[2].file` ``), or `the output` for the top level.
fn shown(path: &str) -> String {
    if path.is_empty() { "the output".to_owned() } else { format!("key `{path}`") }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    /// The error message of aggregating `runs`.
    fn error(runs: &[Value]) -> String {
        format!("{:#}", aggregate(runs).expect_err("runs that disagree"))
    }

    #[test]
    fn median_of_an_odd_number_of_runs_is_the_middle_value() {
        let runs = [json!({"t": 3.0}), json!({"t": 1.0}), json!({"t": 2.5})];
        assert_eq!(aggregate(&runs).unwrap(), json!({"t": 2.5}));
        let runs = [json!({"n": 7}), json!({"n": 9}), json!({"n": 8})];
        assert_eq!(aggregate(&runs).unwrap(), json!({"n": 8.0}));
    }

    #[test]
    fn median_of_an_even_number_of_runs_is_the_mean_of_the_middle_two() {
        let runs = [json!({"t": 4.0}), json!({"t": 1.0}), json!({"t": 2.0}), json!({"t": 10.0})];
        assert_eq!(aggregate(&runs).unwrap(), json!({"t": 3.0}));
        let runs = [json!({"n": 1}), json!({"n": 2})];
        assert_eq!(aggregate(&runs).unwrap(), json!({"n": 1.5}));
    }

    #[test]
    fn identical_integers_stay_integers() {
        let runs = [json!({"n": 12, "big": u64::MAX}), json!({"n": 12, "big": u64::MAX})];
        let out = aggregate(&runs).unwrap();
        assert!(out["n"].is_i64() && out["big"].is_u64(), "{out}");
        assert_eq!(out, runs[0]);
        // An integer in one run and the same value as a float in another is a float.
        assert!(aggregate(&[json!(3), json!(3.0)]).unwrap().is_f64());
    }

    #[test]
    fn one_run_is_its_own_aggregate() {
        let run = json!({"x": [1, 2.5, {"a": "b"}], "ok": true, "none": null});
        assert_eq!(aggregate(std::slice::from_ref(&run)).unwrap(), run);
    }

    #[test]
    fn nested_arrays_of_objects_are_aggregated_element_and_key_wise() {
        let run = |cost: f64, secs: f64, rss: f64| {
            json!({"files": [
                {"file": "a.g2o", "vertices": 100, "final_cost": cost, "optimize_s": secs,
                 "peak_rss_mb": rss, "converged": true},
                {"file": "b.g2o", "vertices": 200, "final_cost": 2.0 * cost, "optimize_s": secs,
                 "peak_rss_mb": rss, "converged": false},
            ], "per_iteration_s": [secs, 2.0 * secs]})
        };
        let runs = [run(1.0, 0.3, 10.0), run(1.0, 0.1, 12.0), run(1.0, 0.2, 11.0)];
        let expected = json!({"files": [
            {"file": "a.g2o", "vertices": 100, "final_cost": 1.0, "optimize_s": 0.2,
             "peak_rss_mb": 11.0, "converged": true},
            {"file": "b.g2o", "vertices": 200, "final_cost": 2.0, "optimize_s": 0.2,
             "peak_rss_mb": 11.0, "converged": false},
        ], "per_iteration_s": [0.2, 0.4]});
        assert_eq!(aggregate(&runs).unwrap(), expected);
    }

    #[test]
    fn mismatches_are_errors_naming_the_key() {
        let files = |name: &str| json!({"files": [{"file": "a"}, {"file": name}]});
        let message = error(&[files("b"), files("b"), files("c")]);
        assert!(message.contains("key `files[1].file`") && message.contains("run 3"), "{message}");

        let message = error(&[json!({"x": [1, 2]}), json!({"x": [1]})]);
        assert!(message.contains("key `x`") && message.contains("array of 2 items"), "{message}");

        let message = error(&[json!({"a": 1, "b": 2}), json!({"a": 1, "c": 2})]);
        assert!(message.contains("the output") && message.contains("keys"), "{message}");

        let message = error(&[json!({"v": {"ok": true}}), json!({"v": {"ok": false}})]);
        assert!(message.contains("key `v.ok`"), "{message}");

        let message = error(&[json!({"n": 1}), json!({"n": "1"})]);
        assert!(message.contains("a number in run 1 but a string in run 2"), "{message}");

        assert!(aggregate(&[]).is_err());
    }
}
