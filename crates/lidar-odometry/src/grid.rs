//! Voxel (grid-cell) downsampling of 2-D points.

use std::collections::HashSet;

use nalgebra::Point2;

/// The grid cell of `p` for cells of side `voxel_m` (floor of the coordinates over the side).
pub fn voxel_of(p: &Point2<f64>, voxel_m: f64) -> (i64, i64) {
    ((p.x / voxel_m).floor() as i64, (p.y / voxel_m).floor() as i64)
}

/// Keeps the first point of each `voxel_m`-sided grid cell, in input order (so the result
/// depends only on the input, never on hashing). `voxel_m <= 0` keeps every point.
pub fn voxel_downsample(points: &[Point2<f64>], voxel_m: f64) -> Vec<Point2<f64>> {
    if voxel_m <= 0.0 || !voxel_m.is_finite() {
        return points.to_vec();
    }
    let mut seen = HashSet::with_capacity(points.len());
    points.iter().filter(|p| seen.insert(voxel_of(p, voxel_m))).copied().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_first_point_per_cell_in_order() {
        let pts = [
            Point2::new(0.01, 0.01),
            Point2::new(0.02, 0.03),
            Point2::new(-0.01, 0.0),
            Point2::new(0.5, 0.0),
        ];
        let out = voxel_downsample(&pts, 0.1);
        assert_eq!(out, vec![pts[0], pts[2], pts[3]]);
        assert_eq!(voxel_downsample(&pts, 0.0).len(), 4);
    }
}
