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

/// The seed of [`proptest_config`].
pub const PROPTEST_SEED: u64 = 0x5eed_51a3;

/// A proptest configuration with `cases` cases and a fixed seed ([`PROPTEST_SEED`]), so that a
/// property test draws the same cases on every run and machine (the workspace's rule: seeded
/// randomness only). Use it as `#![proptest_config(slam_testkit::proptest_config(64))]`.
pub fn proptest_config(cases: u32) -> proptest::test_runner::Config {
    proptest::test_runner::Config {
        cases,
        rng_seed: proptest::test_runner::RngSeed::Fixed(PROPTEST_SEED),
        ..proptest::test_runner::Config::default()
    }
}
