//! Correlative scan matching (Olson 2009, "Real-time correlative scan matching", ICRA) with
//! the multi-level branch and bound of its §IV-B (and of Hess et al. 2016, Cartographer): an
//! exhaustive search over a window of poses of the mean likelihood of the scan's points in a
//! likelihood grid, bounded by max-pooled grids.
//!
//! **Likelihood grid**: each cell holds `L(c) = max_j exp(−‖c − m_j‖² / 2σ²)` over the submap
//! points `m_j` (cell centres; points farther than 3σ contribute 0). **Score** of a pose `T`:
//! `s(T) = (1/N) Σᵢ L(cell(T pᵢ))`, in `[0, 1]`. **Search**: headings `θ̂ + kδθ` (`|kδθ| ≤ w_θ`),
//! translations `t̂ + (i, j)·res` (`|i|, |j| ≤ ⌈w/res⌉`). **Bound**: translations are grouped in
//! blocks of `F×F` cells; with the max-pooled grid `L_F(c) = max_{0≤a,b<F} L(c + (a, b))`,
//! `s_F = (1/N) Σᵢ L_F(cell(T pᵢ) + block origin)` bounds the score of every translation in the
//! block from above. The blocks form a quadtree per heading, from `4F` (the roots) through `2F`
//! to `F` (`F` the window's `coarse_factor`), whose leaves are the translations. Nodes are
//! expanded best first over all headings (a max-heap on the bound; ties by level, heading and
//! block, so the result is reproducible) and the search stops when the best bound left cannot
//! beat the best fine score: the result is the exhaustive search's maximum, at a fraction of
//! its bound evaluations (a node's children are bounded only when its own bound is still in
//! the running).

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
    /// The max-pooled grids `L_F, L_2F, …` of the first search (its block size and as many
    /// levels as its window needed), computed once per grid, so that a grid searched by many
    /// scans pools once.
    pooled: std::sync::OnceLock<(usize, Vec<Vec<f32>>)>,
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
            pool_x(&cur, &mut next, w, k);
            std::mem::swap(&mut cur, &mut next);
            k *= 2;
        }
        let mut k = 1;
        while k < f {
            pool_y(&cur, &mut next, w, h, k);
            std::mem::swap(&mut cur, &mut next);
            k *= 2;
        }
        cur
    }

    /// `L_{2F}` from `L_F`: the max over the four `F`-blocks of each `2F`-block.
    fn pooled_twice(&self, lf: &[f32], f: usize) -> Vec<f32> {
        let (w, h) = (self.width, self.height);
        let mut tmp = vec![0.0f32; w * h];
        let mut out = vec![0.0f32; w * h];
        pool_x(lf, &mut tmp, w, f);
        pool_y(&tmp, &mut out, w, h, f);
        out
    }

    /// `[L_F, L_2F, …]`, `levels` of them (`F` a power of two).
    fn pyramid(&self, f: usize, levels: usize) -> Vec<Vec<f32>> {
        let mut out = vec![self.max_pooled(f)];
        let mut side = f;
        while out.len() < levels {
            let next = self.pooled_twice(&out[out.len() - 1], side);
            out.push(next);
            side *= 2;
        }
        out
    }
}

/// `dst[y][x] = max(src[y][x], src[y][x + k])` (cells outside the grid are 0, and every
/// likelihood is at least 0), row by row over slices so that it vectorises.
fn pool_x(src: &[f32], dst: &mut [f32], w: usize, k: usize) {
    for (s, d) in src.chunks_exact(w).zip(dst.chunks_exact_mut(w)) {
        let split = w.saturating_sub(k);
        for ((o, a), b) in d[..split].iter_mut().zip(&s[..split]).zip(&s[k..]) {
            *o = a.max(*b);
        }
        d[split..].copy_from_slice(&s[split..]);
    }
}

/// `dst[y][x] = max(src[y][x], src[y + k][x])` (0 outside the grid).
fn pool_y(src: &[f32], dst: &mut [f32], w: usize, h: usize, k: usize) {
    for y in 0..h {
        let d = &mut dst[y * w..(y + 1) * w];
        let a = &src[y * w..(y + 1) * w];
        if y + k < h {
            let b = &src[(y + k) * w..(y + k + 1) * w];
            for ((o, a), b) in d.iter_mut().zip(a).zip(b) {
                *o = a.max(*b);
            }
        } else {
            d.copy_from_slice(a);
        }
    }
}

/// Levels of the branch and bound's quadtree above the translations: blocks of `F`, `2F`, `4F`.
const MAX_LEVELS: usize = 3;

/// A node of the branch and bound: `(bound, level, heading, block x, block y)`, ordered for a
/// max-heap by bound, then (for reproducible ties) finer level, lower heading, lower block.
#[derive(Clone, Copy, Debug)]
struct Node(f64, usize, usize, i64, i64);

impl PartialEq for Node {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == std::cmp::Ordering::Equal
    }
}
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Node {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0
            .total_cmp(&other.0)
            .then(other.1.cmp(&self.1))
            .then(other.2.cmp(&self.2))
            .then(other.3.cmp(&self.3))
            .then(other.4.cmp(&self.4))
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
    let rival = separation_m.map(|separation_m| Rival::Best { separation_m });
    let (best, runner_up) = branch_and_bound(grid, points, prior, window, None, rival)?;
    Some((best?, runner_up))
}

/// What [`correlative_match_unambiguous`] found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AmbiguityTest {
    /// The best pose, if it scores at least `min_score`.
    pub best: Option<CorrelativeMatch>,
    /// A rival of the best, if there is one.
    pub rival: Option<CorrelativeMatch>,
}

/// [`correlative_match`] for a match that must score at least `min_score`, then the
/// ambiguity test as a decision. The search prunes every block whose bound is below
/// `min_score` (a best below it is not returned: nothing of the window qualifies); a *rival*
/// of the best is a pose more than `separation_m` from the best's translation that scores
/// above `max_ratio` times the best's score, and the second branch and bound looks for one
/// with every bound at or below that threshold pruned, stopping at the first it finds (so
/// it need not be the runner-up, the best such pose). The decisions are those of
/// [`correlative_match_with_runner_up`]'s best and runner-up scores against the same
/// thresholds, at a fraction of their cost. `None` for an empty scan.
pub fn correlative_match_unambiguous(
    grid: &LikelihoodGrid,
    points: &[Point2<f64>],
    prior: &Se2,
    window: &SearchWindow,
    min_score: f64,
    separation_m: f64,
    max_ratio: f64,
) -> Option<AmbiguityTest> {
    let rival = Rival::Above { separation_m, max_ratio };
    let (best, rival) =
        branch_and_bound(grid, points, prior, window, Some(min_score), Some(rival))?;
    Some(AmbiguityTest { best, rival })
}

/// The second search of [`branch_and_bound`].
#[derive(Clone, Copy)]
enum Rival {
    /// The best pose beyond `separation_m`.
    Best { separation_m: f64 },
    /// Any pose beyond `separation_m` above `max_ratio` times the best's score.
    Above { separation_m: f64, max_ratio: f64 },
}

fn branch_and_bound(
    grid: &LikelihoodGrid,
    points: &[Point2<f64>],
    prior: &Se2,
    window: &SearchWindow,
    min_score: Option<f64>,
    rival: Option<Rival>,
) -> Option<(Option<CorrelativeMatch>, Option<CorrelativeMatch>)> {
    if points.is_empty() {
        return None;
    }
    let res = grid.resolution_m;
    let f = window.coarse_factor.max(1) as i64;
    let w = (window.linear_m / res).ceil() as i64;
    let k_max = (window.angular_rad / window.angular_step_rad).floor() as i64;
    let owned;
    let f_pow = (f as usize).next_power_of_two();
    // levels F, 2F, 4F at most, as many as the window has blocks to group: another level
    // while the roots would be more than 4 per side (a small window, as the odometry's
    // heading search, keeps one level and pools once)
    let side = (2 * w + 1) as usize;
    let mut levels = 1;
    while levels < MAX_LEVELS && side.div_ceil(f_pow << (levels - 1)) > 4 {
        levels += 1;
    }
    let pyramid: &[Vec<f32>] =
        match grid.pooled.get_or_init(|| (f_pow, grid.pyramid(f_pow, levels))) {
            (pf, p) if *pf == f_pow && p.len() >= levels => &p[..levels],
            _ => {
                owned = grid.pyramid(f_pow, levels);
                &owned
            }
        };
    let f = f_pow as i64;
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
    // the bound of a block of side `f << level` at offset (bx, by), heading hi
    let bound = |level: usize, hi: usize, bx: i64, by: i64| -> f64 {
        let cells_l = &pyramid[level];
        headings[hi]
            .1
            .iter()
            .map(|&(x, y)| f64::from(grid.cell(cells_l, x + bx, y + by)))
            .sum::<f64>()
            / n
    };
    // the roots: blocks of the top level's side over the window, every heading
    let mut roots: Vec<Node> = Vec::new();
    let top_level = levels - 1;
    let top = f << top_level;
    for hi in 0..headings.len() {
        let mut by = -w;
        while by <= w {
            let mut bx = -w;
            while bx <= w {
                roots.push(Node(bound(top_level, hi, bx, by), top_level, hi, bx, by));
                bx += top;
            }
            by += top;
        }
    }
    let to_match = |(score, hi, dx, dy): (f64, usize, i64, i64)| CorrelativeMatch {
        pose: Se2::from_parts(
            So2::from_angle(headings[hi].0),
            t0 + Vector2::new(dx as f64 * res, dy as f64 * res),
        ),
        score,
    };
    // the branch and bound, skipping the offsets `skip` refuses, over the scores above
    // `floor` (every bound at or below it pruned); with `first`, the first leaf above it ends
    // the search
    let search = |skip: &dyn Fn(i64, i64) -> bool, floor: f64, first: bool| {
        let mut best: Option<(f64, usize, i64, i64)> = None;
        let mut heap: std::collections::BinaryHeap<Node> =
            roots.iter().copied().filter(|r| r.0 > floor).collect();
        while let Some(Node(b, level, hi, bx, by)) = heap.pop() {
            if b <= floor || best.is_some_and(|best| b <= best.0) {
                break;
            }
            if level == 0 {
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
                        if s > floor && best.is_none_or(|b| s > b.0) {
                            best = Some((s, hi, dx, dy));
                            if first {
                                return best.map(to_match);
                            }
                        }
                    }
                }
                continue;
            }
            let half = f << (level - 1);
            for (ox, oy) in [(0, 0), (half, 0), (0, half), (half, half)] {
                let (cx, cy) = (bx + ox, by + oy);
                if cx > w || cy > w {
                    continue;
                }
                let cb = bound(level - 1, hi, cx, cy);
                if cb > floor && best.is_none_or(|best| cb > best.0) {
                    heap.push(Node(cb, level - 1, hi, cx, cy));
                }
            }
        }
        best.map(to_match)
    };
    // scores at or above `min_score`: every bound strictly below it pruned
    let floor = min_score.map_or(f64::NEG_INFINITY, f64::next_down);
    let Some(best) = search(&|_, _| false, floor, false) else {
        return Some((None, None));
    };
    let beyond = |sep: f64| {
        let centre = (best.pose.translation() - t0) / res;
        let sep2 = (sep / res) * (sep / res);
        move |dx: i64, dy: i64| {
            (dx as f64 - centre.x).powi(2) + (dy as f64 - centre.y).powi(2) <= sep2
        }
    };
    let runner_up = match rival {
        None => None,
        Some(Rival::Best { separation_m }) => {
            search(&beyond(separation_m), f64::NEG_INFINITY, false)
        }
        Some(Rival::Above { separation_m, max_ratio }) => {
            search(&beyond(separation_m), max_ratio * best.score, true)
        }
    };
    Some((Some(best), runner_up))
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

    /// The exhaustive search: every heading and translation of the window.
    fn brute_force(
        grid: &LikelihoodGrid,
        points: &[Point2<f64>],
        prior: &Se2,
        window: &SearchWindow,
        skip_within: Option<(Vector2<f64>, f64)>,
    ) -> Option<f64> {
        let res = grid.resolution_m;
        let w = (window.linear_m / res).ceil() as i64;
        let k_max = (window.angular_rad / window.angular_step_rad).floor() as i64;
        let mut best: Option<f64> = None;
        for k in -k_max..=k_max {
            let r = So2::from_angle(prior.angle_rad() + k as f64 * window.angular_step_rad);
            for dy in -w..=w {
                for dx in -w..=w {
                    // as the search's runner-up excludes them, in cells
                    if let Some((c, sep)) = skip_within {
                        let centre = (c - prior.translation()) / res;
                        let sep2 = (sep / res) * (sep / res);
                        if (dx as f64 - centre.x).powi(2) + (dy as f64 - centre.y).powi(2) <= sep2 {
                            continue;
                        }
                    }
                    let s = points
                        .iter()
                        .map(|p| {
                            let q = r.act(&p.coords) + prior.translation();
                            let ix = ((q.x - grid.origin.x) / res).floor() as i64 + dx;
                            let iy = ((q.y - grid.origin.y) / res).floor() as i64 + dy;
                            f64::from(grid.cell(&grid.cells, ix, iy))
                        })
                        .sum::<f64>()
                        / points.len() as f64;
                    best = Some(best.map_or(s, |b: f64| b.max(s)));
                }
            }
        }
        best
    }

    /// A seeded random case: clutter, a window (half-width from `min_linear_m` to 2.5 m), its
    /// grid, a scan of part of the clutter seen from a random pose, and a prior near it.
    fn random_case(
        r: &mut impl rand::Rng,
        min_linear_m: f64,
        coarse_factor: usize,
    ) -> (LikelihoodGrid, Vec<Point2<f64>>, Se2, SearchWindow) {
        use slam_core::LieGroup;
        let map: Vec<_> = (0..r.random_range(20..200))
            .map(|_| Point2::new(r.random_range(-6.0..6.0), r.random_range(-6.0..6.0)))
            .collect();
        let window = SearchWindow {
            linear_m: r.random_range(min_linear_m..2.5),
            angular_rad: r.random_range(0.0..0.3),
            angular_step_rad: 0.05,
            coarse_factor,
        };
        let g = LikelihoodGrid::new(&map, 0.1, 0.1, window.linear_m);
        let truth = Se2::new(r.random_range(-0.5..0.5), r.random_range(-0.5..0.5), 0.1);
        let scan: Vec<_> = map
            .iter()
            .take(r.random_range(5..60))
            .map(|p| truth.inverse().transform_point(p))
            .collect();
        let prior = Se2::new(r.random_range(-0.5..0.5), r.random_range(-0.5..0.5), 0.0);
        (g, scan, prior, window)
    }

    /// The branch and bound's best and runner-up scores are the exhaustive search's, on
    /// random clutter, windows and coarse factors (a seeded sweep of 60 cases).
    #[test]
    fn the_branch_and_bound_finds_the_exhaustive_maximum() {
        let mut r = slam_testkit::rng(5);
        for case in 0..60 {
            let (g, scan, prior, window) = random_case(&mut r, 0.2, [1, 2, 3, 4, 8][case % 5]);
            let (best, second) =
                correlative_match_with_runner_up(&g, &scan, &prior, &window, Some(0.5)).unwrap();
            let want = brute_force(&g, &scan, &prior, &window, None).unwrap();
            assert_eq!(best.score, want, "case {case}: {best:?} against {want}");
            let want2 =
                brute_force(&g, &scan, &prior, &window, Some((*best.pose.translation(), 0.5)));
            assert_eq!(second.map(|m| m.score), want2, "case {case}");
        }
    }

    /// The decisions of [`correlative_match_unambiguous`] are the full search's: a rival
    /// exactly when the runner-up scores above the ratio times the best, the rival then beyond
    /// the separation and above that threshold; the same best, kept at a `min_score` equal to
    /// its score and none (nor a rival) just above it (a seeded sweep of 80 cases and ratios from 0.3 to 1).
    #[test]
    fn the_ambiguity_decision_is_the_runner_ups() {
        use rand::Rng;
        let mut r = slam_testkit::rng(9);
        let (mut ambiguous, mut clear) = (0, 0);
        for case in 0..80 {
            let (g, scan, prior, window) = random_case(&mut r, 0.6, [1, 2, 4, 8][case % 4]);
            let ratio = r.random_range(0.3..1.0);
            let (best, second) =
                correlative_match_with_runner_up(&g, &scan, &prior, &window, Some(0.5)).unwrap();
            let test =
                correlative_match_unambiguous(&g, &scan, &prior, &window, 0.0, 0.5, ratio).unwrap();
            let rival = test.rival;
            assert_eq!(test.best, Some(best), "case {case}");
            let want = second.is_some_and(|s| s.score > ratio * best.score);
            assert_eq!(rival.is_some(), want, "case {case}: {second:?} {rival:?} {ratio}");
            if let Some(rival) = rival {
                ambiguous += 1;
                assert!(rival.score > ratio * best.score, "case {case}");
                let d = (rival.pose.translation() - best.pose.translation()).norm();
                assert!(d > 0.5 - 1e-9, "case {case}: {d}");
            } else {
                clear += 1;
            }
            // a threshold at the best's score keeps it, one just above finds nothing
            let min = best.score;
            let at = correlative_match_unambiguous(&g, &scan, &prior, &window, min, 0.5, ratio);
            assert_eq!(at.and_then(|t| t.best), Some(best), "case {case}");
            let over = min.next_up();
            let none = correlative_match_unambiguous(&g, &scan, &prior, &window, over, 0.5, ratio);
            assert_eq!(none, Some(AmbiguityTest { best: None, rival: None }), "case {case}");
        }
        assert!(ambiguous > 10 && clear > 10, "{ambiguous} ambiguous, {clear} clear");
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
