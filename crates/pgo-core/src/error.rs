//! The errors of pgo-core's optimiser.

use slam_core::graph::KeyId;
use slam_core::{FactorError, ValuesError};

/// Why optimisation could not run or had to stop.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PgoError {
    /// A factor could not be evaluated (missing variable, wrong type, non-finite residual).
    #[error("factor evaluation failed: {0}")]
    Factor(#[from] FactorError),
    /// A variable operation failed.
    #[error(transparent)]
    Values(#[from] ValuesError),
    /// A variable marked fixed is not in the values.
    #[error("fixed variable {key} is not in the values")]
    UnknownFixedVariable {
        /// The key.
        key: KeyId,
    },
    /// A factor names the same variable twice.
    #[error("factor {factor} names the same variable twice")]
    RepeatedKey {
        /// Index of the factor in the graph.
        factor: usize,
    },
    /// Nothing to optimise.
    #[error("no free variables: every variable is fixed or the values are empty")]
    NothingToOptimize,
    /// The cost is not finite at the initial values.
    #[error(
        "the initial cost is not finite ({0}); check the initial guess and the information matrices"
    )]
    NonFiniteInitialCost(f64),
    /// The normal equations are singular without damping (Gauss–Newton, dogleg).
    #[error(
        "the normal equations are not positive definite at iteration {iteration}; the gauge is \
         probably free (fix a pose or add a prior) or a variable is unconstrained; \
         Levenberg–Marquardt damps this"
    )]
    NotPositiveDefinite {
        /// Iteration at which factorisation failed.
        iteration: usize,
    },
    /// The input graph is inconsistent (names the line of the file where there is one).
    #[error("{0}")]
    Input(String),
    /// The sparse linear solver failed.
    #[error("sparse linear solver: {0}")]
    LinearSolver(String),
}
