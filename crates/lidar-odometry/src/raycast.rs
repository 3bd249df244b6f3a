//! A small 2-D ray caster over line segments: synthetic laser scans of hand-made worlds for
//! tests, examples and documentation (no sensor noise; add it yourself with a seeded RNG).

use nalgebra::{Point2, Vector2};
use slam_core::Se2;

/// A wall from `a` to `b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// One end.
    pub a: Point2<f64>,
    /// The other end.
    pub b: Point2<f64>,
}

/// A world of walls.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct World {
    segments: Vec<Segment>,
}

impl World {
    /// An empty world.
    pub fn new() -> Self {
        Self::default()
    }
    /// Adds one wall.
    pub fn add_segment(&mut self, a: Point2<f64>, b: Point2<f64>) -> &mut Self {
        self.segments.push(Segment { a, b });
        self
    }
    /// Adds the closed polygon through `vertices`.
    pub fn add_polygon(&mut self, vertices: &[Point2<f64>]) -> &mut Self {
        for i in 0..vertices.len() {
            let j = (i + 1) % vertices.len();
            self.add_segment(vertices[i], vertices[j]);
        }
        self
    }
    /// Adds an axis-aligned box with corners `(x0, y0)` and `(x1, y1)`.
    pub fn add_box(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) -> &mut Self {
        self.add_polygon(&[
            Point2::new(x0, y0),
            Point2::new(x1, y0),
            Point2::new(x1, y1),
            Point2::new(x0, y1),
        ])
    }
    /// The walls.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }
    /// The distance along the ray from `origin` in direction `dir` (unit) to the nearest wall,
    /// if any is hit within `max_range_m`.
    pub fn ray(&self, origin: &Point2<f64>, dir: &Vector2<f64>, max_range_m: f64) -> Option<f64> {
        let cross = |u: &Vector2<f64>, v: &Vector2<f64>| u.x * v.y - u.y * v.x;
        let mut best: Option<f64> = None;
        for s in &self.segments {
            let e = s.b - s.a;
            let denom = cross(dir, &e);
            if denom.abs() < 1e-15 {
                continue;
            }
            let w = s.a - origin;
            let t = cross(&w, &e) / denom;
            let u = cross(&w, dir) / denom;
            if t > 1e-9 && (0.0..=1.0).contains(&u) && t <= max_range_m {
                best = Some(best.map_or(t, |b: f64| b.min(t)));
            }
        }
        best
    }
    /// A scan from `world_from_sensor`: `beams` beams evenly spread over `fov_rad` centred on
    /// the sensor's x axis (the ends included when `fov_rad` < 2π; over a full turn they start
    /// at −π), returns within `max_range_m` only, in the sensor frame.
    pub fn scan(
        &self,
        world_from_sensor: &Se2,
        beams: usize,
        fov_rad: f64,
        max_range_m: f64,
    ) -> Vec<Point2<f64>> {
        let full = fov_rad >= std::f64::consts::TAU - 1e-9;
        let step = if full { fov_rad / beams as f64 } else { fov_rad / (beams.max(2) - 1) as f64 };
        let origin = Point2::from(*world_from_sensor.translation());
        (0..beams)
            .filter_map(|i| {
                let a = -0.5 * fov_rad + step * i as f64;
                let local = Vector2::new(a.cos(), a.sin());
                let dir = world_from_sensor.rotation().act(&local);
                self.ray(&origin, &dir, max_range_m).map(|r| Point2::from(local * r))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_hits_the_nearest_wall() {
        let mut w = World::new();
        w.add_box(-1.0, -1.0, 3.0, 1.0);
        let r = w.ray(&Point2::origin(), &Vector2::new(1.0, 0.0), 10.0).unwrap();
        assert!((r - 3.0).abs() < 1e-12);
        let pts = w.scan(&Se2::new(0.0, 0.0, 0.0), 4, std::f64::consts::TAU, 10.0);
        assert_eq!(pts.len(), 4);
        assert!((pts[0].x + 1.0).abs() < 1e-12, "{:?}", pts[0]);
    }
}
