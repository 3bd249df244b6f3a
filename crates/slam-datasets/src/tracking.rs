//! The multi-target tracking scenario format (truth and measurements per step), as written by
//! `../shared/tools/reference/cbmember_stonesoup.py --scenario-out` and read by `slam track`.
//!
//! One JSON object:
//!
//! | key | meaning |
//! |---|---|
//! | `seed` | the generator's seed |
//! | `K` | number of steps; steps are `1..=K`, index 0 is empty |
//! | `clutter_rate` | mean clutter measurements per scan `λ_c` (Poisson) |
//! | `region` | `[lo, hi]`: clutter uniform on `[lo, hi]²` (the measurement space) |
//! | `sigma_v`, `sigma_z` | process noise σ_v (m/s²) and measurement noise σ (m) |
//! | `p_d`, `p_s` | detection and survival probabilities |
//! | `birth` | `{weight, means, cov_diag}`: birth existence/weight, means, diagonal covariance |
//! | `state_order` | the state's components, e.g. `"[px, vx, py, vy]"` |
//! | `truth` | `K + 1` lists of `{id, x}`: each live target's id and state at that step |
//! | `measurements` | `K + 1` lists of `{z, clutter, target?}`: the measurement, whether it is clutter, and the target id for a detection |
//!
//! Every state has the length of the birth means, every measurement the same length, every
//! number is finite; errors name the file and what is wrong (serde's errors name line and column).

use std::path::Path;

use serde::Deserialize;

/// Why a tracking scenario could not be read.
#[derive(Debug, thiserror::Error)]
pub enum TrackingError {
    /// The file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The JSON does not have the format (serde names line and column).
    #[error("{file}: not a tracking scenario: {source}")]
    Json {
        /// The file.
        file: String,
        /// The parse error.
        source: serde_json::Error,
    },
    /// A value is inconsistent with the format.
    #[error("{file}: {message}")]
    Invalid {
        /// The file.
        file: String,
        /// What is wrong, with the offending step and value.
        message: String,
    },
}

/// The birth model of a scenario.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioBirth {
    /// Existence (CBMeMBer) or weight (PHD) of each birth term.
    pub weight: f64,
    /// The birth means.
    pub means: Vec<Vec<f64>>,
    /// The diagonal of the (shared) birth covariance.
    pub cov_diag: Vec<f64>,
}

/// A live target at one step.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthState {
    /// The target's id.
    pub id: u64,
    /// Its state.
    pub x: Vec<f64>,
}

/// One measurement of a scan.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioMeasurement {
    /// The measurement.
    pub z: Vec<f64>,
    /// Whether it is clutter.
    pub clutter: bool,
    /// The target that made it (absent for clutter).
    #[serde(default)]
    pub target: Option<u64>,
}

/// A whole scenario (module docs).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackingScenario {
    /// The generator's seed.
    pub seed: u64,
    /// Number of steps `K`.
    #[serde(rename = "K")]
    pub steps: usize,
    /// Mean clutter per scan.
    pub clutter_rate: f64,
    /// Clutter region `[lo, hi]` per measurement axis.
    pub region: [f64; 2],
    /// Process noise σ_v (m/s²).
    pub sigma_v: f64,
    /// Measurement noise σ (m).
    pub sigma_z: f64,
    /// Detection probability.
    pub p_d: f64,
    /// Survival probability.
    pub p_s: f64,
    /// Birth model.
    pub birth: ScenarioBirth,
    /// The state's components.
    pub state_order: String,
    /// Truth per step (`K + 1` entries).
    pub truth: Vec<Vec<TruthState>>,
    /// Measurements per step (`K + 1` entries).
    pub measurements: Vec<Vec<ScenarioMeasurement>>,
}

impl TrackingScenario {
    /// The state dimension (length of the birth means).
    pub fn state_dim(&self) -> usize {
        self.birth.means.first().map_or(0, Vec::len)
    }
}

/// Parses a scenario from JSON text; `file` names it in errors.
pub fn parse_tracking_scenario(text: &str, file: &str) -> Result<TrackingScenario, TrackingError> {
    let sc: TrackingScenario = serde_json::from_str(text)
        .map_err(|source| TrackingError::Json { file: file.to_owned(), source })?;
    let invalid = |message: String| TrackingError::Invalid { file: file.to_owned(), message };
    if sc.truth.len() != sc.steps + 1 || sc.measurements.len() != sc.steps + 1 {
        return Err(invalid(format!(
            "K = {} but {} truth and {} measurement lists; there must be K + 1 of each (step 0 empty)",
            sc.steps,
            sc.truth.len(),
            sc.measurements.len()
        )));
    }
    let finite = |v: f64| v.is_finite();
    for (what, v) in [
        ("clutter_rate", sc.clutter_rate),
        ("sigma_v", sc.sigma_v),
        ("sigma_z", sc.sigma_z),
        ("birth.weight", sc.birth.weight),
    ] {
        if !(finite(v) && v >= 0.0) {
            return Err(invalid(format!("{what} = {v} must be finite and ≥ 0")));
        }
    }
    for (what, v) in [("p_d", sc.p_d), ("p_s", sc.p_s)] {
        if !(0.0..=1.0).contains(&v) {
            return Err(invalid(format!("{what} = {v} must be a probability in [0, 1]")));
        }
    }
    if !(sc.region[0].is_finite() && sc.region[1].is_finite() && sc.region[0] < sc.region[1]) {
        return Err(invalid(format!("region = {:?} must be [lo, hi] with lo < hi", sc.region)));
    }
    let nx = sc.state_dim();
    if nx == 0 || sc.birth.means.iter().any(|m| m.len() != nx || !m.iter().all(|v| v.is_finite())) {
        return Err(invalid("birth.means must be non-empty, finite and all of one length".into()));
    }
    if sc.birth.cov_diag.len() != nx || !sc.birth.cov_diag.iter().all(|v| v.is_finite() && *v > 0.0)
    {
        return Err(invalid(format!(
            "birth.cov_diag {:?} must hold {nx} positive variances",
            sc.birth.cov_diag
        )));
    }
    for (k, step) in sc.truth.iter().enumerate() {
        for t in step {
            if t.x.len() != nx || !t.x.iter().all(|v| v.is_finite()) {
                return Err(invalid(format!(
                    "truth[{k}] target {}: x = {:?} is not {nx} finite numbers",
                    t.id, t.x
                )));
            }
        }
    }
    let nz = sc.measurements.iter().flatten().next().map_or(0, |m| m.z.len());
    for (k, step) in sc.measurements.iter().enumerate() {
        for (i, m) in step.iter().enumerate() {
            if m.z.len() != nz || nz == 0 || !m.z.iter().all(|v| v.is_finite()) {
                return Err(invalid(format!(
                    "measurements[{k}][{i}]: z = {:?} is not {nz} finite numbers",
                    m.z
                )));
            }
        }
    }
    Ok(sc)
}

/// Reads a scenario file.
pub fn read_tracking_scenario(path: &Path) -> Result<TrackingScenario, TrackingError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|source| TrackingError::Io { file: file.clone(), source })?;
    parse_tracking_scenario(&text, &file)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = r#"{"seed": 0, "K": 1, "clutter_rate": 1.0, "region": [-1, 1], "sigma_v": 5.0,
        "sigma_z": 10.0, "p_d": 0.98, "p_s": 0.99,
        "birth": {"weight": 0.03, "means": [[0, 0, 0, 0]], "cov_diag": [100, 100, 100, 100]},
        "state_order": "[px, vx, py, vy]",
        "truth": [[], [{"id": 1, "x": [1, 0, 2, 0]}]],
        "measurements": [[], [{"z": [1.1, 2.1], "clutter": false, "target": 1}, {"z": [0.5, 0.5], "clutter": true}]]}"#;

    #[test]
    fn reads_the_format_and_rejects_bad_values() {
        let sc = parse_tracking_scenario(TINY, "tiny.json").expect("valid");
        assert_eq!(sc.steps, 1);
        assert_eq!(sc.state_dim(), 4);
        assert_eq!(sc.measurements[1][0].target, Some(1));
        assert_eq!(sc.measurements[1][1].target, None);
        let bad = TINY.replace("\"K\": 1", "\"K\": 2");
        let e = parse_tracking_scenario(&bad, "tiny.json").unwrap_err().to_string();
        assert!(e.contains("tiny.json") && e.contains("K + 1"), "{e}");
        let bad = TINY.replace("[1.1, 2.1]", "[1.1]");
        let e = parse_tracking_scenario(&bad, "tiny.json").unwrap_err().to_string();
        assert!(e.contains("measurements[1][1]"), "{e}");
        let bad = TINY.replace("\"seed\": 0", "\"seed\": 0, \"extra\": 1");
        assert!(matches!(parse_tracking_scenario(&bad, "t"), Err(TrackingError::Json { .. })));
        let bad = TINY.replace("\"p_d\": 0.98", "\"p_d\": 1.5");
        assert!(parse_tracking_scenario(&bad, "t").unwrap_err().to_string().contains("p_d"));
    }
}
