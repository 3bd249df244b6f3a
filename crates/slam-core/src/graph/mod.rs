//! The factor-graph interface: typed variable keys, variables, values, noise models, robust
//! kernels and the [`Factor`] trait.
//!
//! **API boundary.** This is what `pgo-core` optimises and what other crates implement: an IMU
//! factor in `imu-preint` or a landmark factor anywhere implements [`Factor`] against
//! [`Values`], and the optimiser needs nothing else from it. The cost convention
//! (architecture.md §4) is `cost = ½ Σ ρ(rᵀ Ω r)` with `r` the *unwhitened* residual, `Ω` the
//! information of the factor's [`NoiseModel`] and `ρ` its [`RobustKernel`] (identity by
//! default); `χ² = 2 · cost`.

mod factor;
mod keys;
mod noise;
mod robust;
mod values;
mod variable;

pub use factor::{Factor, FactorGraph, Linearization, cost, residual};
pub use keys::{Key, KeyId};
pub use noise::NoiseModel;
pub use robust::{RobustKernel, RobustKernelKind};
pub use values::Values;
pub use variable::{DynVariable, Variable};
