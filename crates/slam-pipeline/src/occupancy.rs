//! A 2-D occupancy grid from scans at their final poses, by log-odds ray casting.
//!
//! For every scan point, the cells crossed by the ray from the sensor to the point (integer
//! DDA / Bresenham over cell centres) get `miss_log_odds` added and the point's cell gets
//! `hit_log_odds`; each cell's log-odds stay within `[min_log_odds, max_log_odds]`. A ray
//! longer than `max_ray_m` marks free space only up to that length and no hit. The probability
//! is `1 − 1/(1 + exp(l))`; a cell no ray touched is unknown (NaN). The grid covers every
//! endpoint and sensor position plus `margin_cells`.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};
use slam_core::Se2;

use crate::error::PipelineError;

/// The grid's parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OccupancyConfig {
    /// Cell size (m). Default 0.05.
    pub resolution_m: f64,
    /// Log-odds added to the cell of a return. Default 0.85 (p = 0.7).
    pub hit_log_odds: f64,
    /// Log-odds added to every cell a ray crosses before its return. Default −0.4 (p ≈ 0.4).
    pub miss_log_odds: f64,
    /// Lower clamp. Default −2.0.
    pub min_log_odds: f64,
    /// Upper clamp. Default 3.5.
    pub max_log_odds: f64,
    /// Rays longer than this (m) only clear free space up to it. Default 40.
    pub max_ray_m: f64,
    /// Empty cells around the mapped area. Default 10.
    pub margin_cells: usize,
    /// Largest number of cells (width × height) the grid may have. Default 40 000 000.
    pub max_cells: usize,
}

impl Default for OccupancyConfig {
    fn default() -> Self {
        Self {
            resolution_m: 0.05,
            hit_log_odds: 0.85,
            miss_log_odds: -0.4,
            min_log_odds: -2.0,
            max_log_odds: 3.5,
            max_ray_m: 40.0,
            margin_cells: 10,
            max_cells: 40_000_000,
        }
    }
}

impl OccupancyConfig {
    /// Checks the values; the error names the key.
    pub fn validate(&self) -> Result<(), PipelineError> {
        let bad = |key, value: f64, expected| {
            Err(PipelineError::Config { key, value: value.to_string(), expected })
        };
        if !(self.resolution_m.is_finite() && self.resolution_m > 0.0) {
            return bad("occupancy.resolution_m", self.resolution_m, "positive and finite");
        }
        if !(self.hit_log_odds.is_finite() && self.hit_log_odds > 0.0) {
            return bad("occupancy.hit_log_odds", self.hit_log_odds, "positive and finite");
        }
        if !(self.miss_log_odds.is_finite() && self.miss_log_odds < 0.0) {
            return bad("occupancy.miss_log_odds", self.miss_log_odds, "negative and finite");
        }
        if !(self.min_log_odds.is_finite() && self.min_log_odds < 0.0) {
            return bad("occupancy.min_log_odds", self.min_log_odds, "negative and finite");
        }
        if !(self.max_log_odds.is_finite() && self.max_log_odds > 0.0) {
            return bad("occupancy.max_log_odds", self.max_log_odds, "positive and finite");
        }
        if !(self.max_ray_m.is_finite() && self.max_ray_m > 0.0) {
            return bad("occupancy.max_ray_m", self.max_ray_m, "positive and finite");
        }
        Ok(())
    }
}

/// An occupancy grid: `log_odds[row * width + col]` for the cell whose lower-left corner is
/// `origin_m + (col, row) · resolution_m` (row 0 at the bottom).
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyMap {
    /// Cells per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Cell size (m).
    pub resolution_m: f64,
    /// World position of the lower-left corner of cell (0, 0) (m).
    pub origin_m: (f64, f64),
    /// Log-odds per cell.
    pub log_odds: Vec<f32>,
    /// Whether any ray touched the cell.
    pub observed: Vec<bool>,
}

impl OccupancyMap {
    /// Casts every scan: `(world_from_sensor, points in the sensor frame)`.
    pub fn from_scans<'a>(
        scans: impl IntoIterator<Item = (Se2, &'a [[f32; 2]])> + Clone,
        config: &OccupancyConfig,
    ) -> Result<Self, PipelineError> {
        config.validate()?;
        let res = config.resolution_m;
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let mut any = false;
        for (pose, points) in scans.clone() {
            let o = pose.translation();
            for p in std::iter::once(Point2::new(o.x, o.y))
                .chain(points.iter().map(|q| clip(&pose, q, config.max_ray_m).0))
            {
                any = true;
                lo = [lo[0].min(p.x), lo[1].min(p.y)];
                hi = [hi[0].max(p.x), hi[1].max(p.y)];
            }
        }
        if !any || !lo.iter().chain(hi.iter()).all(|v| v.is_finite()) {
            return Err(PipelineError::NoScans);
        }
        let m = config.margin_cells as f64 * res;
        let origin_m = (((lo[0] - m) / res).floor() * res, ((lo[1] - m) / res).floor() * res);
        let width = ((hi[0] + m - origin_m.0) / res).ceil() as usize + 1;
        let height = ((hi[1] + m - origin_m.1) / res).ceil() as usize + 1;
        if width.saturating_mul(height) > config.max_cells {
            return Err(PipelineError::Config {
                key: "occupancy.max_cells",
                value: format!("{} (the map needs {width} × {height})", config.max_cells),
                expected: "at least the map's size: raise it or coarsen occupancy.resolution_m",
            });
        }
        let mut map = Self {
            width,
            height,
            resolution_m: res,
            origin_m,
            log_odds: vec![0.0; width * height],
            observed: vec![false; width * height],
        };
        let (lmin, lmax) = (config.min_log_odds as f32, config.max_log_odds as f32);
        let (hit, miss) = (config.hit_log_odds as f32, config.miss_log_odds as f32);
        for (pose, points) in scans {
            let o = pose.translation();
            let c0 = map.cell(o.x, o.y);
            for q in points {
                let (p, is_hit) = clip(&pose, q, config.max_ray_m);
                let c1 = map.cell(p.x, p.y);
                let mut add = |idx: usize, d: f32| {
                    map.log_odds[idx] = (map.log_odds[idx] + d).clamp(lmin, lmax);
                    map.observed[idx] = true;
                };
                for (idx, last) in line(c0, c1, width) {
                    add(idx, if last && is_hit { hit } else { miss });
                }
            }
        }
        Ok(map)
    }

    fn cell(&self, x: f64, y: f64) -> (i64, i64) {
        (
            ((x - self.origin_m.0) / self.resolution_m).floor() as i64,
            ((y - self.origin_m.1) / self.resolution_m).floor() as i64,
        )
    }

    /// Occupancy probabilities per cell, NaN for a cell no ray touched (eval's
    /// `OccupancyGrid` convention).
    pub fn probabilities(&self) -> Vec<f64> {
        self.log_odds
            .iter()
            .zip(&self.observed)
            .map(|(&l, &seen)| if seen { 1.0 - 1.0 / (1.0 + f64::from(l).exp()) } else { f64::NAN })
            .collect()
    }

    /// The probability of the cell containing world point `(x, y)`; `None` outside the grid,
    /// NaN if unobserved.
    pub fn probability_at(&self, x: f64, y: f64) -> Option<f64> {
        let (c, r) = self.cell(x, y);
        if c < 0 || r < 0 || c as usize >= self.width || r as usize >= self.height {
            return None;
        }
        let i = r as usize * self.width + c as usize;
        Some(if self.observed[i] {
            1.0 - 1.0 / (1.0 + f64::from(self.log_odds[i]).exp())
        } else {
            f64::NAN
        })
    }
}

/// The world point of a scan point, shortened to `max_ray_m` from the sensor (then not a hit).
fn clip(pose: &Se2, q: &[f32; 2], max_ray_m: f64) -> (Point2<f64>, bool) {
    let (x, y) = (f64::from(q[0]), f64::from(q[1]));
    let r = x.hypot(y);
    let (x, y, hit) =
        if r > max_ray_m { (x * max_ray_m / r, y * max_ray_m / r, false) } else { (x, y, true) };
    (pose.transform_point(&Point2::new(x, y)), hit)
}

/// The cells from `c0` to `c1` (both included, Bresenham), as linear indices with a flag for
/// the last one. The grid contains both ends by construction.
fn line(c0: (i64, i64), c1: (i64, i64), width: usize) -> impl Iterator<Item = (usize, bool)> {
    let (dx, dy) = ((c1.0 - c0.0).abs(), -(c1.1 - c0.1).abs());
    let (sx, sy) = ((c1.0 - c0.0).signum(), (c1.1 - c0.1).signum());
    let mut err = dx + dy;
    let (mut x, mut y) = c0;
    let mut finished = false;
    std::iter::from_fn(move || {
        if finished {
            return None;
        }
        let idx = y as usize * width + x as usize;
        if (x, y) == c1 {
            finished = true;
            return Some((idx, true));
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
        Some((idx, false))
    })
}
