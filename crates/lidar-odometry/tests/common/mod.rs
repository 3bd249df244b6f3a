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

/// A 20 m × 12 m hall around a central island, with pillars and alcoves on the outer walls.
pub fn hall() -> World {
    let mut w = World::new();
    w.add_polygon(&[
        Point2::new(-10.0, -6.0),
        Point2::new(-2.0, -6.0),
        Point2::new(-2.0, -7.0),
        Point2::new(0.5, -7.0),
        Point2::new(0.5, -6.0),
        Point2::new(10.0, -6.0),
        Point2::new(10.0, 6.0),
        Point2::new(3.0, 6.0),
        Point2::new(2.0, 6.8),
        Point2::new(-10.0, 6.8),
    ]);
    w.add_box(-4.0, -1.5, 4.0, 1.5);
    w.add_box(-8.5, -5.0, -8.0, -4.5);
    w.add_box(8.0, 3.0, 8.6, 3.4);
    w.add_polygon(&[Point2::new(6.0, -5.0), Point2::new(7.0, -5.2), Point2::new(6.4, -4.4)]);
    w.add_box(-6.5, 4.5, -6.0, 5.5);
    w
}

/// A closed loop around the hall's island, counter-clockwise from (−7, −4): straight legs in
/// steps of `step_m` with a slight weave, turning on the spot at the corners in 16 smooth steps.
pub fn loop_path(step_m: f64) -> Vec<slam_core::Se2> {
    use slam_core::Se2;
    let corners = [(-7.0, -4.0), (7.0, -4.0), (7.0, 4.0), (-7.0, 4.0)];
    let mut poses = Vec::new();
    for k in 0..4 {
        let (x0, y0) = corners[k];
        let (x1, y1) = corners[(k + 1) % 4];
        let heading = f64::atan2(y1 - y0, x1 - x0);
        let len = f64::hypot(x1 - x0, y1 - y0);
        let n = (len / step_m).round() as usize;
        for i in 0..n {
            let s = i as f64 / n as f64;
            let weave = 0.05 * (s * std::f64::consts::TAU * 2.0).sin();
            poses.push(Se2::new(x0 + s * (x1 - x0), y0 + s * (y1 - y0), heading + weave));
        }
        // a smooth-step turn: the turn rate ramps up and down, at most 0.15 rad per step
        for j in 0..16 {
            let s = j as f64 / 16.0;
            let a = heading + std::f64::consts::FRAC_PI_2 * s * s * (3.0 - 2.0 * s);
            poses.push(Se2::new(x1, y1, a));
        }
    }
    poses
}
