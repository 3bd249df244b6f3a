//! Correlative scan matching (Olson 2009, "Real-time correlative scan matching", ICRA) with
//! the two-level branch and bound of its §IV-B: an exhaustive search over a window of poses of
//! the mean likelihood of the scan's points in a likelihood grid, bounded by a max-pooled
//! grid.
//!
//! **Likelihood grid**: each cell holds `L(c) = max_j exp(−‖c − m_j‖² / 2σ²)` over the submap
//! points `m_j` (cell centres; points farther than 3σ contribute 0). **Score** of a pose `T`:
//! `s(T) = (1/N) Σᵢ L(cell(T pᵢ))`, in `[0, 1]`. **Search**: headings `θ̂ + kδθ` (`|kδθ| ≤ w_θ`),
//! translations `t̂ + (i, j)·res` (`|i|, |j| ≤ ⌈w/res⌉`). **Bound**: translations are grouped in
//! blocks of `F×F` cells; with the max-pooled grid `L_F(c) = max_{0≤a,b<F} L(c + (a, b))`,
//! `s_F = (1/N) Σᵢ L_F(cell(T pᵢ) + block origin)` bounds the score of every translation in the
//! block from above. Blocks are visited in decreasing `s_F` (ties by index, so the result is
//! reproducible) and the search stops when `s_F` cannot beat the best fine score: the result is
//! the exhaustive search's maximum.

use nalgebra::{Point2, Vector2};
use slam_core::{Se2, So2};

/// A likelihood grid of points (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct LikelihoodGrid {
    origin: Point2<f64>,
    resolution_m: f64,
    width: usize,
    height: usize,
    cells: Vec<f32>,
    /// The max-pooled grid of the last block size asked for (computed once per grid, so that
    /// a grid searched by many scans pools once).
    pooled: std::sync::OnceLock<(usize, Vec<f32>)>,
}

impl LikelihoodGrid {
    /// The grid of `points` with cells of `resolution_m` and the Gaussian's `sigma_m`, covering
    /// their bounding box grown by `margin_m`.
    pub fn new(points: &[Point2<f64>], resolution_m: f64, sigma_m: f64, margin_m: f64) -> Self {
        let (mut lo, mut hi) = (Point2::new(f64::MAX, f64::MAX), Point2::new(f64::MIN, f64::MIN));
        for p in points {
            lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
        }
        if points.is_empty() {
            lo = Point2::origin();
            hi = Point2::origin();
        }
        let pad = margin_m + 3.0 * sigma_m + resolution_m;
        let origin = Point2::new(lo.x - pad, lo.y - pad);
        let width = (((hi.x - lo.x) + 2.0 * pad) / resolution_m).ceil() as usize + 1;
        let height = (((hi.y - lo.y) + 2.0 * pad) / resolution_m).ceil() as usize + 1;
        let mut cells = vec![0.0f32; width * height];
        let reach = (3.0 * sigma_m / resolution_m).ceil() as i64;
        let inv2s2 = 1.0 / (2.0 * sigma_m * sigma_m);
        // the Gaussian is separable: exp(−(dx² + dy²)/2σ²) = exp(−dx²/2σ²) · exp(−dy²/2σ²),
        // so each point costs 2(2·reach + 1) exponentials instead of (2·reach + 1)²
        let side = (2 * reach + 1) as usize;
        let (mut gx, mut gy) = (vec![0.0f64; side], vec![0.0f64; side]);
        for p in points {
            let cx = ((p.x - origin.x) / resolution_m).floor() as i64;
            let cy = ((p.y - origin.y) / resolution_m).floor() as i64;
            for (k, (vx, vy)) in gx.iter_mut().zip(gy.iter_mut()).enumerate() {
                let o = k as i64 - reach;
                let xc = origin.x + ((cx + o) as f64 + 0.5) * resolution_m;
                let yc = origin.y + ((cy + o) as f64 + 0.5) * resolution_m;
                *vx = (-(xc - p.x).powi(2) * inv2s2).exp();
                *vy = (-(yc - p.y).powi(2) * inv2s2).exp();
            }
            for iy in (cy - reach).max(0)..=(cy + reach).min(height as i64 - 1) {
                let wy = gy[(iy - cy + reach) as usize];
                for ix in (cx - reach).max(0)..=(cx + reach).min(width as i64 - 1) {
                    let v = (gx[(ix - cx + reach) as usize] * wy) as f32;
                    let c = &mut cells[iy as usize * width + ix as usize];
                    if v > *c {
                        *c = v;
                    }
                }
            }
        }
        Self { origin, resolution_m, width, height, cells, pooled: std::sync::OnceLock::new() }
    }
    /// Cell side (m).
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }
    /// The likelihood at a point (0 outside the grid).
    pub fn at(&self, p: &Point2<f64>) -> f64 {
        let ix = ((p.x - self.origin.x) / self.resolution_m).floor() as i64;
        let iy = ((p.y - self.origin.y) / self.resolution_m).floor() as i64;
        f64::from(self.cell(&self.cells, ix, iy))
    }
    fn cell(&self, cells: &[f32], ix: i64, iy: i64) -> f32 {
        if ix < 0 || iy < 0 || ix >= self.width as i64 || iy >= self.height as i64 {
            0.0
        } else {
            cells[iy as usize * self.width + ix as usize]
        }
    }
    /// `L_F(c) = max_{0≤a,b<F} L(c + (a, b))`, separably and by doubling: the max over
    /// `[x, x + 2k)` is the max of those over `[x, x + k)` and `[x + k, x + 2k)`, so `F` is
    /// rounded up to a power of two (a larger window still bounds the block).
    fn max_pooled(&self, f: usize) -> Vec<f32> {
        let (w, h) = (self.width, self.height);
        let mut cur = self.cells.clone();
        let mut next = vec![0.0f32; w * h];
        let mut k = 1;
        while k < f {
            for y in 0..h {
                let row = y * w;
                for x in 0..w {
                    let b = if x + k < w { cur[row + x + k] } else { 0.0 };
                    next[row + x] = cur[row + x].max(b);
                }
            }
            std::mem::swap(&mut cur, &mut next);
            k *= 2;
        }
        let mut k = 1;
        while k < f {
            for y in 0..h {
                for x in 0..w {
                    let b = if y + k < h { cur[(y + k) * w + x] } else { 0.0 };
                    next[y * w + x] = cur[y * w + x].max(b);
                }
            }
            std::mem::swap(&mut cur, &mut next);
            k *= 2;
        }
        cur
    }
}

/// The search window of [`correlative_match`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchWindow {
    /// Half-width in x and y (m).
    pub linear_m: f64,
    /// Half-width in heading (rad).
    pub angular_rad: f64,
    /// Heading step (rad).
    pub angular_step_rad: f64,
    /// Fine cells per coarse block side.
    pub coarse_factor: usize,
}

/// The best pose of a correlative search and its score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CorrelativeMatch {
    /// `grid_from_scan`.
    pub pose: Se2,
    /// Mean likelihood of the scan's points, in `[0, 1]`.
    pub score: f64,
}

/// Searches the window around `prior` (`grid_from_scan`) for the pose that maximises the
/// score of `points` (scan frame) in `grid`; `None` for an empty scan.
pub fn correlative_match(
    grid: &LikelihoodGrid,
    points: &[Point2<f64>],
    prior: &Se2,
    window: &SearchWindow,
) -> Option<CorrelativeMatch> {
    correlative_match_with_runner_up(grid, points, prior, window, None).map(|(best, _)| best)
}

/// [`correlative_match`], and with `separation_m` also the runner-up: the best pose of the
/// window whose translation is more than `separation_m` from the best one's (any heading), by
/// the same branch and bound (so it is the exhaustive search's maximum over that part of the
/// window; `None` when the window has no such pose). A runner-up that scores nearly as well as
/// the best is a second explanation of the scan (a corridor's repeated doors, two look-alike
/// rooms): the match is ambiguous.
pub fn correlative_match_with_runner_up(
    grid: &LikelihoodGrid,
    points: &[Point2<f64>],
    prior: &Se2,
    window: &SearchWindow,
    separation_m: Option<f64>,
) -> Option<(CorrelativeMatch, Option<CorrelativeMatch>)> {
    if points.is_empty() {
        return None;
    }
    let res = grid.resolution_m;
    let f = window.coarse_factor.max(1) as i64;
    let w = (window.linear_m / res).ceil() as i64;
    let k_max = (window.angular_rad / window.angular_step_rad).floor() as i64;
    let owned;
    let pooled: &[f32] = match grid.pooled.get_or_init(|| (f as usize, grid.max_pooled(f as usize)))
    {
        (pf, p) if *pf == f as usize => p,
        _ => {
            owned = grid.max_pooled(f as usize);
            &owned
        }
    };
    let n = points.len() as f64;
    let t0 = prior.translation();
    // integer cells of the rotated scan, per heading
    let headings: Vec<(f64, Vec<(i64, i64)>)> = (-k_max..=k_max)
        .map(|k| {
            let theta = prior.angle_rad() + k as f64 * window.angular_step_rad;
            let r = So2::from_angle(theta);
            let cells = points
                .iter()
                .map(|p| {
                    let q = r.act(&p.coords) + t0;
                    (
                        ((q.x - grid.origin.x) / res).floor() as i64,
                        ((q.y - grid.origin.y) / res).floor() as i64,
                    )
                })
                .collect();
            (theta, cells)
        })
        .collect();
    // coarse blocks: (bound, heading index, block origin offsets)
    let mut blocks: Vec<(f64, usize, i64, i64)> = Vec::new();
    for (hi, (_, cells)) in headings.iter().enumerate() {
        let mut dy = -w;
        while dy <= w {
            let mut dx = -w;
            while dx <= w {
                let s: f64 = cells
                    .iter()
                    .map(|&(x, y)| f64::from(grid.cell(pooled, x + dx, y + dy)))
                    .sum::<f64>()
                    / n;
                blocks.push((s, hi, dx, dy));
                dx += f;
            }
            dy += f;
        }
    }
    blocks.sort_by(|a, b| {
        b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)).then(a.3.cmp(&b.3))
    });
    // the branch and bound over the blocks, skipping the offsets `skip` refuses
    let search = |skip: &dyn Fn(i64, i64) -> bool| {
        let mut best: Option<(f64, usize, i64, i64)> = None;
        for &(bound, hi, bx, by) in &blocks {
            if best.is_some_and(|b| bound <= b.0) {
                break;
            }
            let cells = &headings[hi].1;
            for dy in by..(by + f).min(w + 1) {
                for dx in bx..(bx + f).min(w + 1) {
                    if skip(dx, dy) {
                        continue;
                    }
                    let s: f64 = cells
                        .iter()
                        .map(|&(x, y)| f64::from(grid.cell(&grid.cells, x + dx, y + dy)))
                        .sum::<f64>()
                        / n;
                    if best.is_none_or(|b| s > b.0) {
                        best = Some((s, hi, dx, dy));
                    }
                }
            }
        }
        best.map(|(score, hi, dx, dy)| CorrelativeMatch {
            pose: Se2::from_parts(
                So2::from_angle(headings[hi].0),
                t0 + Vector2::new(dx as f64 * res, dy as f64 * res),
            ),
            score,
        })
    };
    let best = search(&|_, _| false)?;
    let runner_up = separation_m.and_then(|sep| {
        let centre = (best.pose.translation() - t0) / res;
        let sep2 = (sep / res) * (sep / res);
        search(&|dx, dy| (dx as f64 - centre.x).powi(2) + (dy as f64 - centre.y).powi(2) <= sep2)
    });
    Some((best, runner_up))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn max_pooling_bounds_every_offset_in_its_block() {
        let pts: Vec<_> =
            (0..50).map(|i| Point2::new(0.1 * i as f64, (0.3 * i as f64).sin())).collect();
        let g = LikelihoodGrid::new(&pts, 0.05, 0.05, 0.5);
        let pooled = g.max_pooled(4);
        for y in 0..g.height as i64 {
            for x in 0..g.width as i64 {
                for b in 0..4 {
                    for a in 0..4 {
                        assert!(g.cell(&g.cells, x + a, y + b) <= g.cell(&pooled, x, y));
                    }
                }
            }
        }
    }

    #[test]
    fn a_corridor_with_repeated_doors_has_a_runner_up_as_good_as_the_best() {
        // two walls with a door post every 2 m: shifted by 2 m along the walls the scan
        // fits as well as at the true pose
        let mut map = Vec::new();
        for i in -200..=200 {
            let x = 0.05 * i as f64;
            map.push(Point2::new(x, 1.0));
            map.push(Point2::new(x, -1.0));
        }
        for k in -5..=5 {
            for j in 0..6 {
                map.push(Point2::new(2.0 * k as f64, 1.0 - 0.05 * j as f64));
            }
        }
        let scan: Vec<_> = map.iter().filter(|p| p.x.abs() <= 3.0).copied().collect();
        let g = LikelihoodGrid::new(&map, 0.1, 0.1, 3.0);
        let window = SearchWindow {
            linear_m: 2.5,
            angular_rad: 0.1,
            angular_step_rad: 0.02,
            coarse_factor: 4,
        };
        let prior = Se2::new(0.3, 0.0, 0.0);
        let (best, second) =
            correlative_match_with_runner_up(&g, &scan, &prior, &window, Some(0.5)).unwrap();
        let second = second.unwrap();
        // both at a whole number of post spacings from the truth, which one wins is a tie
        let on_a_post = |p: &Se2| {
            let t = p.translation();
            (t.x / 2.0 - (t.x / 2.0).round()).abs() * 2.0 < 0.11 && t.y.abs() < 0.11
        };
        assert!(on_a_post(&best.pose), "{:?}", best.pose);
        assert!(on_a_post(&second.pose), "{:?}", second.pose);
        assert!((second.pose.translation() - best.pose.translation()).norm() > 1.5);
        assert!(second.score > 0.9 * best.score, "{} vs {}", second.score, best.score);
        // without the posts' repetition (one post only) the runner-up is clearly worse
        let single: Vec<_> =
            map.iter().filter(|p| p.y.abs() > 0.99 || p.x.abs() < 0.01).copied().collect();
        let g = LikelihoodGrid::new(&single, 0.1, 0.1, 3.0);
        let scan: Vec<_> = single.iter().filter(|p| p.x.abs() <= 3.0).copied().collect();
        let (best, second) =
            correlative_match_with_runner_up(&g, &scan, &prior, &window, Some(0.5)).unwrap();
        assert!(best.pose.translation().norm() < 0.11, "{:?}", best.pose);
        assert!(second.unwrap().score < best.score);
        // the plain search is the same best match
        let plain = correlative_match(&g, &scan, &prior, &window).unwrap();
        assert_eq!(plain, best);
    }
}
