//! A seeded generator of Vo et al.'s linear scenario (12 targets, gen_truth.m's births and
//! deaths, noiseless truth) with a chosen `p_D` and clutter rate, for the filter's tests.
#![allow(dead_code, unreachable_pub)]

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rfs_cbmember::gaussian::standard_normal;
use rfs_cbmember::nalgebra::{Matrix4, Vector2, Vector4};

/// (x0, birth step, death step) as in gen_truth.m (death 101 = alive to the end).
pub const TARGETS: [([f64; 4], usize, usize); 12] = [
    ([0.0, 0.0, 0.0, -10.0], 1, 70),
    ([400.0, -10.0, -600.0, 5.0], 1, 101),
    ([-800.0, 20.0, -200.0, -5.0], 1, 70),
    ([400.0, -7.0, -600.0, -4.0], 20, 101),
    ([400.0, -2.5, -600.0, 10.0], 20, 101),
    ([0.0, 7.5, 0.0, -5.0], 20, 101),
    ([-800.0, 12.0, -200.0, 7.0], 40, 101),
    ([-200.0, 15.0, 800.0, -10.0], 40, 101),
    ([-800.0, 3.0, -200.0, 15.0], 60, 101),
    ([-200.0, -3.0, 800.0, -15.0], 60, 101),
    ([0.0, -20.0, 0.0, -15.0], 80, 101),
    ([-200.0, 15.0, 800.0, -5.0], 80, 101),
];

/// Truth and measurements of steps `1..=k` (index 0 unused and empty).
pub struct Scenario {
    pub truth: Vec<Vec<Vector4<f64>>>,
    pub measurements: Vec<Vec<Vector2<f64>>>,
}

pub fn linear_scenario(seed: u64, k_max: usize, p_d: f64, clutter_rate: f64) -> Scenario {
    let f = Matrix4::new(
        1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0,
    );
    let mut truth = vec![Vec::new(); k_max + 1];
    for (x0, tb, td) in TARGETS {
        let mut x = Vector4::from(x0);
        for k in tb..=td.min(k_max) {
            x = f * x;
            truth[k].push(x);
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut measurements = vec![Vec::new(); k_max + 1];
    for k in 1..=k_max {
        for x in &truth[k] {
            if rng.random::<f64>() < p_d {
                measurements[k].push(Vector2::new(
                    x[0] + 10.0 * standard_normal(&mut rng),
                    x[2] + 10.0 * standard_normal(&mut rng),
                ));
            }
        }
        for _ in 0..poisson(&mut rng, clutter_rate) {
            measurements[k].push(Vector2::new(
                rng.random_range(-1000.0..1000.0),
                rng.random_range(-1000.0..1000.0),
            ));
        }
    }
    Scenario { truth, measurements }
}

/// A Poisson draw (Knuth's product of uniforms; fine for the small rates used here).
pub fn poisson(rng: &mut ChaCha8Rng, rate: f64) -> usize {
    let limit = (-rate).exp();
    let mut n = 0;
    let mut p = rng.random::<f64>();
    while p > limit {
        n += 1;
        p *= rng.random::<f64>();
    }
    n
}
