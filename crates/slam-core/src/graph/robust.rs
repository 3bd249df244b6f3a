//! Robust kernels ρ(s) on the squared Mahalanobis norm `s = rᵀ Ω r` (g2o's convention,
//! theory.md §E.4).

use core::fmt;
use core::str::FromStr;

use crate::error::RobustKernelError;

/// Which kernel, with its parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RobustKernelKind {
    /// `ρ(s) = s`.
    None,
    /// Huber with threshold `delta` on `√s` (g2o's `RobustKernelHuber`).
    Huber {
        /// Threshold on the whitened residual norm `√s`.
        delta: f64,
    },
    /// Cauchy with scale `delta` on `√s`.
    Cauchy {
        /// Scale on `√s`.
        delta: f64,
    },
    /// Geman–McClure with parameter `delta` on `s` (g2o's).
    GemanMcClure {
        /// Parameter on `s`.
        delta: f64,
    },
    /// Dynamic covariance scaling (Agarwal et al., ICRA 2013) with `phi` on `s`.
    Dcs {
        /// Φ, on `s`.
        phi: f64,
    },
}

/// A robust kernel `ρ` applied to `s = rᵀ Ω r`; the factor's cost is `½ ρ(s)`.
///
/// | kernel | `ρ(s)` | weight `w(s)` multiplying `Ω` in the normal equations |
/// |---|---|---|
/// | none | `s` | 1 |
/// | Huber(δ) | `s` if `s ≤ δ²`, else `2δ√s − δ²` | 1 or `δ/√s` |
/// | Cauchy(δ) | `δ² ln(1 + s/δ²)` | `1/(1 + s/δ²)` |
/// | Geman–McClure(δ) | `δ s/(δ + s)` | `δ²/(δ + s)²` |
/// | DCS(Φ) | `σ² s`, `σ = min(1, 2Φ/(Φ + s))` | `σ²` |
///
/// For all but DCS the weight is `ρ'(s)` (the IRLS weight; the `ρ''` term is dropped, as g2o
/// does). DCS is defined by its scaling: the error is scaled by σ, so the weight is `σ²`
/// (g2o's `RobustKernelDCS`), not the derivative of `σ² s`.
///
/// Parameter semantics differ between libraries: g2o's Huber δ is on `√s` (GTSAM's
/// `mEstimator::Huber(k)` has the same threshold but half the cost scale); DCS's Φ is on `s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobustKernel {
    kind: RobustKernelKind,
}

fn check(p: f64) -> Result<f64, RobustKernelError> {
    if p.is_finite() && p > 0.0 { Ok(p) } else { Err(RobustKernelError::BadParameter(p)) }
}

impl Default for RobustKernel {
    fn default() -> Self {
        Self::none()
    }
}

impl RobustKernel {
    /// The identity kernel (plain least squares).
    pub const fn none() -> Self {
        Self { kind: RobustKernelKind::None }
    }
    /// Huber; `delta` positive and finite.
    pub fn huber(delta: f64) -> Result<Self, RobustKernelError> {
        Ok(Self { kind: RobustKernelKind::Huber { delta: check(delta)? } })
    }
    /// Cauchy; `delta` positive and finite.
    pub fn cauchy(delta: f64) -> Result<Self, RobustKernelError> {
        Ok(Self { kind: RobustKernelKind::Cauchy { delta: check(delta)? } })
    }
    /// Geman–McClure; `delta` positive and finite.
    pub fn geman_mcclure(delta: f64) -> Result<Self, RobustKernelError> {
        Ok(Self { kind: RobustKernelKind::GemanMcClure { delta: check(delta)? } })
    }
    /// Dynamic covariance scaling; `phi` positive and finite.
    pub fn dcs(phi: f64) -> Result<Self, RobustKernelError> {
        Ok(Self { kind: RobustKernelKind::Dcs { phi: check(phi)? } })
    }
    /// The kernel and its parameter.
    pub fn kind(&self) -> RobustKernelKind {
        self.kind
    }
    /// Whether this is the identity kernel.
    pub fn is_none(&self) -> bool {
        matches!(self.kind, RobustKernelKind::None)
    }

    /// `ρ(s)` for `s ≥ 0`.
    pub fn rho(&self, s: f64) -> f64 {
        match self.kind {
            RobustKernelKind::None => s,
            RobustKernelKind::Huber { delta } => {
                if s <= delta * delta {
                    s
                } else {
                    2.0 * delta * s.sqrt() - delta * delta
                }
            }
            RobustKernelKind::Cauchy { delta } => {
                let d2 = delta * delta;
                d2 * (s / d2).ln_1p()
            }
            RobustKernelKind::GemanMcClure { delta } => delta * s / (delta + s),
            RobustKernelKind::Dcs { phi } => {
                let sigma = dcs_scale(phi, s);
                sigma * sigma * s
            }
        }
    }

    /// The weight `w(s)` that multiplies `Ω` in the normal equations (see the table above).
    pub fn weight(&self, s: f64) -> f64 {
        match self.kind {
            RobustKernelKind::None => 1.0,
            RobustKernelKind::Huber { delta } => {
                if s <= delta * delta {
                    1.0
                } else {
                    delta / s.sqrt()
                }
            }
            RobustKernelKind::Cauchy { delta } => 1.0 / (1.0 + s / (delta * delta)),
            RobustKernelKind::GemanMcClure { delta } => {
                let d = delta + s;
                delta * delta / (d * d)
            }
            RobustKernelKind::Dcs { phi } => {
                let sigma = dcs_scale(phi, s);
                sigma * sigma
            }
        }
    }
}

/// `σ = min(1, 2Φ/(Φ + s))`.
fn dcs_scale(phi: f64, s: f64) -> f64 {
    (2.0 * phi / (phi + s)).min(1.0)
}

/// `none`, `huber:K`, `cauchy:K`, `geman-mcclure:K`, `dcs:K` (the `--robust` flag's syntax).
impl fmt::Display for RobustKernel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            RobustKernelKind::None => write!(f, "none"),
            RobustKernelKind::Huber { delta } => write!(f, "huber:{delta}"),
            RobustKernelKind::Cauchy { delta } => write!(f, "cauchy:{delta}"),
            RobustKernelKind::GemanMcClure { delta } => write!(f, "geman-mcclure:{delta}"),
            RobustKernelKind::Dcs { phi } => write!(f, "dcs:{phi}"),
        }
    }
}

impl FromStr for RobustKernel {
    type Err = RobustKernelError;
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let bad = || RobustKernelError::Parse(text.to_owned());
        if text.trim() == "none" {
            return Ok(Self::none());
        }
        let (name, param) = text.trim().split_once(':').ok_or_else(bad)?;
        let p: f64 = param.trim().parse().map_err(|_| bad())?;
        match name.trim() {
            "huber" => Self::huber(p),
            "cauchy" => Self::cauchy(p),
            "geman-mcclure" | "gm" => Self::geman_mcclure(p),
            "dcs" => Self::dcs(p),
            _ => Err(bad()),
        }
    }
}
