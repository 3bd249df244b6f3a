//! Vo et al.'s nonlinear multi-target example (theory.md §C.8), seeded: targets moving by the
//! coordinated-turn model on `[p_x, v_x, p_y, v_y, ω]` (T = 1 s, noiseless truth as the
//! toolbox's `gen_truth`), seen by a range-bearing sensor at the origin that measures
//! `z = [atan2(p_x, p_y), √(p_x² + p_y²)]` — bearing first, from the y axis — with noise
//! σ = (2π/180 rad, 10 m), detection probability `p_d`, and Poisson clutter of rate
//! `clutter_rate` uniform on `[−π/2, π/2] × [0, 2000 m]`.
//!
//! The truth is ours (the toolbox's exact start states are not public in this project): ten
//! targets born near the four birth terms of the filter's model at steps 1–60, with
//! speeds 10–30 m/s and turn rates up to ±3°/s, dying at steps 60–101.

use rand::Rng;

use crate::noise::{gaussian, poisson, stream, uniform};

/// A live target at one step: its id and state `[p_x, v_x, p_y, v_y, ω]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TurnTarget {
    /// Target id (1-based).
    pub id: u64,
    /// State `[p_x, v_x, p_y, v_y, ω]` (m, m/s, rad/s).
    pub x: [f64; 5],
}

/// One range-bearing measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeBearingMeasurement {
    /// `[bearing from the y axis (rad), range (m)]`.
    pub z: [f64; 2],
    /// The target that made it, `None` for clutter.
    pub target: Option<u64>,
}

/// Truth and measurements of steps `1..=steps` (index 0 empty).
#[derive(Clone, Debug, PartialEq)]
pub struct NonlinearTracking {
    /// Live targets per step.
    pub truth: Vec<Vec<TurnTarget>>,
    /// Measurements per step.
    pub measurements: Vec<Vec<RangeBearingMeasurement>>,
}

/// One coordinated-turn step of `T` seconds (the limit `ω → 0` is the constant velocity).
pub fn coordinated_turn(x: &[f64; 5], t: f64) -> [f64; 5] {
    let w = x[4];
    let a = w * t;
    let (s, c1) = if a.abs() < 1e-9 {
        (t, 0.5 * a * t)
    } else {
        (a.sin() / w, 2.0 * (0.5 * a).sin().powi(2) / w)
    };
    let (sin, cos) = a.sin_cos();
    [
        x[0] + s * x[1] - c1 * x[3],
        cos * x[1] - sin * x[3],
        x[2] + c1 * x[1] + s * x[3],
        sin * x[1] + cos * x[3],
        w,
    ]
}

/// The example for `seed`: `steps` scans (100 in the paper), detection probability `p_d`
/// (0.98) and clutter rate `clutter_rate` (10 per scan). Same seed, same output.
pub fn nonlinear_tracking(
    seed: u64,
    steps: usize,
    p_d: f64,
    clutter_rate: f64,
) -> NonlinearTracking {
    let deg = std::f64::consts::PI / 180.0;
    // (birth position, birth step, death step), births near the filter's four birth terms.
    let births: [([f64; 2], usize, usize); 10] = [
        ([1000.0, 1500.0], 1, 101),
        ([-250.0, 1000.0], 10, 101),
        ([-1500.0, 250.0], 10, 101),
        ([250.0, 750.0], 10, 66),
        ([-250.0, 1000.0], 20, 80),
        ([-1500.0, 250.0], 40, 101),
        ([1000.0, 1500.0], 40, 101),
        ([250.0, 750.0], 40, 80),
        ([1000.0, 1500.0], 60, 101),
        ([-250.0, 1000.0], 60, 101),
    ];
    let mut layout = stream(seed, 0x7a11);
    let mut truth = vec![Vec::new(); steps + 1];
    for (i, (p, tb, td)) in births.iter().enumerate() {
        // Head roughly towards the sensor's half-plane centre (0, 800).
        let heading = (800.0 - p[1]).atan2(-p[0]) + uniform(&mut layout, -0.6, 0.6);
        let speed = uniform(&mut layout, 10.0, 30.0);
        let omega = uniform(&mut layout, -3.0, 3.0) * deg;
        let mut x = [p[0], speed * heading.cos(), p[1], speed * heading.sin(), omega];
        for k in *tb..=(*td).min(steps) {
            x = coordinated_turn(&x, 1.0);
            truth[k].push(TurnTarget { id: i as u64 + 1, x });
        }
    }
    let mut rng = stream(seed, 0x5e45);
    let mut measurements = vec![Vec::new(); steps + 1];
    for k in 1..=steps {
        for t in &truth[k] {
            if rng.random::<f64>() < p_d {
                let (px, py) = (t.x[0], t.x[2]);
                let z = [
                    px.atan2(py) + 2.0 * deg * gaussian(&mut rng),
                    px.hypot(py) + 10.0 * gaussian(&mut rng),
                ];
                measurements[k].push(RangeBearingMeasurement { z, target: Some(t.id) });
            }
        }
        for _ in 0..poisson(&mut rng, clutter_rate) {
            let z = [
                uniform(&mut rng, -std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2),
                uniform(&mut rng, 0.0, 2000.0),
            ];
            measurements[k].push(RangeBearingMeasurement { z, target: None });
        }
    }
    NonlinearTracking { truth, measurements }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeded_and_consistent() {
        let a = nonlinear_tracking(3, 100, 0.98, 10.0);
        assert_eq!(a, nonlinear_tracking(3, 100, 0.98, 10.0));
        assert_ne!(a, nonlinear_tracking(4, 100, 0.98, 10.0));
        assert_eq!(a.truth.len(), 101);
        assert_eq!(a.truth[1].len(), 1);
        assert_eq!(a.truth[100].len(), 7);
        // Every detection is the noisy range-bearing of its target (within 6σ).
        for k in 1..=100 {
            for m in &a.measurements[k] {
                if let Some(id) = m.target {
                    let t = a.truth[k].iter().find(|t| t.id == id).expect("live target");
                    assert!((m.z[1] - t.x[0].hypot(t.x[2])).abs() < 60.0);
                }
            }
        }
        // A full turn at ω returns to the start.
        let w = 2.0 * std::f64::consts::PI / 36.0;
        let mut x = [10.0, 5.0, -3.0, 2.0, w];
        for _ in 0..36 {
            x = coordinated_turn(&x, 1.0);
        }
        assert!((x[0] - 10.0).abs() < 1e-9 && (x[2] + 3.0).abs() < 1e-9);
    }
}
