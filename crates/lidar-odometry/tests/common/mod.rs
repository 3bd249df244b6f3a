//! Hand-made worlds and noise for the tests.
#![allow(dead_code, unreachable_pub)]

use lidar_odometry::World;
use nalgebra::{Point2, Vector2};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// An irregular room, 10 m × 6 m, with a pillar and an alcove: every pose is constrained.
pub fn room() -> World {
    let mut w = World::new();
    w.add_polygon(&[
        Point2::new(-4.0, -3.0),
        Point2::new(6.0, -3.0),
        Point2::new(6.0, 1.0),
        Point2::new(5.0, 1.0),
        Point2::new(5.0, 3.0),
        Point2::new(-2.0, 3.0),
        Point2::new(-4.0, 1.5),
    ]);
    w.add_box(1.0, 0.5, 1.6, 1.1);
    w.add_polygon(&[Point2::new(-2.5, -1.5), Point2::new(-1.8, -1.2), Point2::new(-2.3, -0.8)]);
    w
}

/// A straight corridor along x, 2 m wide and 400 m long: nothing fixes x within 30 m range.
pub fn corridor() -> World {
    let mut w = World::new();
    w.add_segment(Point2::new(-200.0, -1.0), Point2::new(200.0, -1.0));
    w.add_segment(Point2::new(-200.0, 1.0), Point2::new(200.0, 1.0));
    w
}

/// Adds Gaussian range-like noise (isotropic, σ in m) to each point.
pub fn noisy(points: &[Point2<f64>], sigma_m: f64, rng: &mut ChaCha8Rng) -> Vec<Point2<f64>> {
    points
        .iter()
        .map(|p| {
            // Box-Muller, so that only `rand`'s uniform sampling is needed
            let u1: f64 = rng.random::<f64>().max(1e-300);
            let u2: f64 = rng.random();
            let r = (-2.0 * u1.ln()).sqrt() * sigma_m;
            let a = std::f64::consts::TAU * u2;
            p + Vector2::new(r * a.cos(), r * a.sin())
        })
        .collect()
}
