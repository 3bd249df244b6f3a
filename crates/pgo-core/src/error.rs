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
    /// The graph given to an incremental update does not extend the previous update's: it has
    /// fewer factors, or the factor at this index has other keys.
    #[error(
        "the graph does not extend the one of the previous incremental update at factor \
         {factor}: an incremental optimiser only takes appended factors"
    )]
    GraphNotExtended {
        /// The first factor that differs (or the graph's length, when it is shorter).
        factor: usize,
    },
    /// A variable's information is not positive definite in an incremental update.
    #[error(
        "the information on variable {key} is not positive definite: it is not determined by \
         its factors (is the gauge free? fix a variable or add a prior)"
    )]
    IndefiniteVariable {
        /// The variable.
        key: KeyId,
    },
    /// The input graph is inconsistent (names the line of the file where there is one).
    #[error("{0}")]
    Input(String),
    /// The sparse linear solver failed.
    #[error("sparse linear solver: {0}")]
    LinearSolver(String),
}
