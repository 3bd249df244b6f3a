#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod data;
pub mod fd;
pub mod scenario;
pub mod strategies;

pub use data::{Skip, data_root, dataset};
pub use fd::{
    JacobianMismatch, check_factor_jacobians, compare_jacobians, numerical_jacobian,
    numerical_jacobian_manifold,
};
pub use scenario::{AcceleratingScenario, ConstantTwistScenario, Scenario, SinusoidScenario};

/// A seeded ChaCha8 generator: the only source of randomness tests should use.
pub fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    use rand::SeedableRng;
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}
