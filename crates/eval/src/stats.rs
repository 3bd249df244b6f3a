//! Summary statistics of an error sequence, as evo computes them.

use serde::Serialize;

use crate::error::EvalError;

/// evo's statistics of errors `e₁ … e_n`: `rmse = √(Σe²/n)`, `mean`, `median` (the mean of the
/// two middle values for even `n`, as numpy), `std` the **population** standard deviation
/// `√(Σ(e − mean)²/n)` (numpy's default `ddof = 0`, which evo uses), `min`, `max`, and
/// `sse = Σe²`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Statistics {
    /// Root mean square.
    pub rmse: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Smallest error.
    pub min: f64,
    /// Largest error.
    pub max: f64,
    /// Sum of squared errors.
    pub sse: f64,
    /// Number of errors.
    pub n: usize,
}

impl Statistics {
    /// The statistics of `errors`; errors when empty or when a value is not finite.
    pub fn from_errors(errors: &[f64]) -> Result<Self, EvalError> {
        if errors.is_empty() {
            return Err(EvalError::TooFewPoses { what: "statistics", required: 1, found: 0 });
        }
        if let Some(index) = errors.iter().position(|e| !e.is_finite()) {
            return Err(EvalError::NonFinite { what: "errors", index });
        }
        let n = errors.len();
        let nf = n as f64;
        let sum: f64 = errors.iter().sum();
        let mean = sum / nf;
        let sse: f64 = errors.iter().map(|e| e * e).sum();
        let var = errors.iter().map(|e| (e - mean) * (e - mean)).sum::<f64>() / nf;
        let mut sorted = errors.to_vec();
        sorted.sort_by(f64::total_cmp);
        let median =
            if n % 2 == 1 { sorted[n / 2] } else { (sorted[n / 2 - 1] + sorted[n / 2]) / 2.0 };
        Ok(Self {
            rmse: (sse / nf).sqrt(),
            mean,
            median,
            std: var.sqrt(),
            min: sorted[0],
            max: sorted[n - 1],
            sse,
            n,
        })
    }
}

/// Population mean and standard deviation of `values` (`(0, 0)` for none).
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (0.0, 0.0);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}
