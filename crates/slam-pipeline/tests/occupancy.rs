//! The occupancy grid: a square room seen from inside has occupied walls, free inside and
//! unknown outside.

use slam_core::Se2;
use slam_pipeline::{OccupancyConfig, OccupancyMap};

/// Ranges from `pose` to the walls of the square `[-2, 2]²`, one beam per degree.
fn room_scan(pose: &Se2) -> Vec<[f32; 2]> {
    let o = pose.translation();
    (0..360)
        .map(|k| {
            let b = (k as f64).to_radians();
            let d = (b + pose.angle_rad()).sin_cos();
            let (dy, dx) = d;
            let tx = if dx.abs() > 1e-9 { ((2.0 * dx.signum()) - o.x) / dx } else { f64::INFINITY };
            let ty = if dy.abs() > 1e-9 { ((2.0 * dy.signum()) - o.y) / dy } else { f64::INFINITY };
            let r = tx.min(ty);
            [(r * b.cos()) as f32, (r * b.sin()) as f32]
        })
        .collect()
}

#[test]
fn walls_are_occupied_the_inside_free_and_the_outside_unknown() {
    let poses = [Se2::new(0.0, 0.0, 0.0), Se2::new(0.5, -0.3, 1.0), Se2::new(-0.7, 0.4, -2.0)];
    let scans: Vec<(Se2, Vec<[f32; 2]>)> = poses.iter().map(|p| (*p, room_scan(p))).collect();
    let config = OccupancyConfig::default();
    let map = OccupancyMap::from_scans(scans.iter().map(|(p, s)| (*p, s.as_slice())), &config)
        .expect("map");
    // Walls, just inside the boundary (the hit cell of a point on x = 2 holds x ∈ [2, 2.05)
    // or the cell before it).
    // Walls: the most occupied cell within one cell of a point on the boundary.
    for (x, y) in [(2.0_f64, 0.3_f64), (-2.0, -0.5), (0.7, 2.0), (-1.2, -2.0)] {
        let mut p = 0.0_f64;
        for dx in [-0.05, 0.0, 0.05] {
            for dy in [-0.05, 0.0, 0.05] {
                if let Some(q) = map.probability_at(x + dx, y + dy).filter(|q| !q.is_nan()) {
                    p = p.max(q);
                }
            }
        }
        assert!(p > 0.7, "wall at ({x}, {y}): {p}");
    }
    for (x, y) in [(0.0, 0.0), (1.0, 1.0), (-1.5, 0.2), (0.3, -1.6)] {
        let p = map.probability_at(x, y).expect("inside");
        assert!(p < 0.3, "free at ({x}, {y}): {p}");
    }
    let outside = map.probability_at(2.3, 2.3).expect("in the margin");
    assert!(outside.is_nan(), "unknown outside: {outside}");
    let probs = map.probabilities();
    assert_eq!(probs.len(), map.width * map.height);
}

#[test]
fn no_scans_is_an_error() {
    let none: Vec<(Se2, &[[f32; 2]])> = Vec::new();
    assert!(OccupancyMap::from_scans(none, &OccupancyConfig::default()).is_err());
}
