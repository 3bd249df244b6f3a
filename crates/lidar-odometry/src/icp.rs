//! Point-to-line ICP (Censi 2008's metric in its Gauss-Newton form) against a [`LineMap`].
//!
//! For source points `pᵢ` (sensor frame) and the pose `T = (R, t)` = `target_from_source`, each
//! iteration associates `T pᵢ` with its nearest target point `qᵢ` (a k-d tree), whose line
//! normal `nᵢ` was fitted once from its neighbours, and minimises
//!
//! ```text
//! E(T) = Σᵢ ρ(rᵢ),   rᵢ = nᵢᵀ (T pᵢ − qᵢ)
//! ```
//!
//! over right perturbations `T ← T · Exp(δ)`, `δ = [v_x, v_y, ω]` (slam-core's SE(2) tangent),
//! with `∂rᵢ/∂δ = nᵢᵀ [R, R J pᵢ]` (`J` the planar cross matrix, [`point_to_line_residual`]).
//! The robust kernel is Geman-McClure, applied as iteratively reweighted least squares with
//! `wᵢ = (κ² / (κ² + rᵢ²))²`; correspondences farther than `d_max` are dropped.

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{DMatrix, Matrix3, Point2, RowVector3, SymmetricEigen, Vector2, Vector3};
use slam_core::stages::Registration;
use slam_core::{LieGroup, ScanRegistration, Se2};

use crate::config::{IcpConfig, LineAnchor};
use crate::error::{LidarError, check_finite};

/// Target points with the unit normal of the line through each one's neighbourhood, and a
/// k-d tree over them.
///
/// A point gets a normal from its `normal_neighbours` nearest neighbours within
/// `normal_radius_m` (itself included): the eigenvector of the smallest eigenvalue of their
/// covariance. Points whose neighbourhood is not line-like (eigenvalue ratio above
/// `max_line_eigen_ratio`: a corner, a lone point) are left out.
pub struct LineMap {
    points: Vec<Point2<f64>>,
    /// A point on each fitted line: the mean of the neighbourhood.
    anchors: Vec<Point2<f64>>,
    normals: Vec<Vector2<f64>>,
    /// The neighbourhood's extent along the line, `[min, max]` of `dᵀ(qⱼ − q)` (`d` ⟂ `n`).
    extents: Vec<(f64, f64)>,
    tree: Option<ImmutableKdTree<f64, 2>>,
}

impl std::fmt::Debug for LineMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LineMap").field("points", &self.points.len()).finish()
    }
}

/// The least-squares line through a set of points: `(unit normal, smallest/largest eigenvalue
/// of their covariance, their mean)`, or `None` for fewer than 2 points or no spread at all.
fn fit_line(neighbours: &[Point2<f64>]) -> Option<(Vector2<f64>, f64, Point2<f64>)> {
    let n = neighbours.len();
    if n < 2 {
        return None;
    }
    let mean = neighbours.iter().fold(Vector2::zeros(), |a, p| a + p.coords) / n as f64;
    let (mut cxx, mut cxy, mut cyy) = (0.0, 0.0, 0.0);
    for p in neighbours {
        let d = p.coords - mean;
        cxx += d.x * d.x;
        cxy += d.x * d.y;
        cyy += d.y * d.y;
    }
    let half_diff = 0.5 * (cxx - cyy);
    let radius = half_diff.hypot(cxy);
    let mid = 0.5 * (cxx + cyy);
    let (l_max, l_min) = (mid + radius, mid - radius);
    if l_max <= 0.0 {
        return None;
    }
    // direction of the largest eigenvalue; the normal is perpendicular to it
    let phi = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
    Some((Vector2::new(-phi.sin(), phi.cos()), l_min.max(0.0) / l_max, Point2::from(mean)))
}

fn to_array(p: &Point2<f64>) -> [f64; 2] {
    [p.x, p.y]
}

impl LineMap {
    /// Fits the normals of `points` and indexes the line-like ones.
    pub fn new(points: &[Point2<f64>], config: &IcpConfig) -> Result<Self, LidarError> {
        check_finite("target", points)?;
        let empty = Self {
            points: Vec::new(),
            anchors: Vec::new(),
            normals: Vec::new(),
            extents: Vec::new(),
            tree: None,
        };
        if points.len() < 3 {
            return Ok(empty);
        }
        let all: Vec<[f64; 2]> = points.iter().map(to_array).collect();
        let tree: ImmutableKdTree<f64, 2> = ImmutableKdTree::new_from_slice(&all);
        let k = NonZero::new(config.normal_neighbours.max(3)).unwrap_or(NonZero::<usize>::MIN);
        let r2 = config.normal_radius_m * config.normal_radius_m;
        let mut kept = Vec::with_capacity(points.len());
        let mut normals = Vec::with_capacity(points.len());
        let mut anchors = Vec::with_capacity(points.len());
        let mut extents = Vec::with_capacity(points.len());
        let mut hood = Vec::with_capacity(k.get());
        for p in points {
            hood.clear();
            for nn in tree.nearest_n::<SquaredEuclidean>(&to_array(p), k) {
                if nn.distance <= r2 {
                    hood.push(points[nn.item as usize]);
                }
            }
            if hood.len() < 3 {
                continue;
            }
            if let Some((normal, ratio, mean)) = fit_line(&hood)
                && ratio <= config.max_line_eigen_ratio
            {
                let dir = Vector2::new(normal.y, -normal.x);
                let (lo, hi) = hood.iter().fold((0.0f64, 0.0f64), |(lo, hi), q| {
                    let t = dir.dot(&(q - p));
                    (lo.min(t), hi.max(t))
                });
                kept.push(*p);
                anchors.push(match config.line_anchor {
                    LineAnchor::Point => *p,
                    LineAnchor::Mean => mean,
                });
                normals.push(normal);
                extents.push((lo, hi));
            }
        }
        if kept.is_empty() {
            return Ok(empty);
        }
        let arr: Vec<[f64; 2]> = kept.iter().map(to_array).collect();
        Ok(Self {
            tree: Some(ImmutableKdTree::new_from_slice(&arr)),
            points: kept,
            anchors,
            normals,
            extents,
        })
    }
    /// The points that got a normal.
    pub fn points(&self) -> &[Point2<f64>] {
        &self.points
    }
    /// The point each one's line passes through: the point itself or its neighbourhood's mean
    /// ([`IcpConfig::line_anchor`](crate::IcpConfig::line_anchor)).
    pub fn anchors(&self) -> &[Point2<f64>] {
        &self.anchors
    }
    /// Their unit normals (sign arbitrary).
    pub fn normals(&self) -> &[Vector2<f64>] {
        &self.normals
    }
    /// Number of points with a normal.
    pub fn len(&self) -> usize {
        self.points.len()
    }
    /// Whether no point got a normal.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
    /// Whether `p`, matched to point `idx`, projects onto the extent of `idx`'s neighbourhood
    /// along its line (a point past the end of a wall, near a corner, does not).
    pub fn projects_onto(&self, idx: usize, p: &Point2<f64>) -> bool {
        let n = self.normals[idx];
        let t = n.y * (p.x - self.points[idx].x) - n.x * (p.y - self.points[idx].y);
        let (lo, hi) = self.extents[idx];
        (lo..=hi).contains(&t)
    }
    /// The nearest point with a normal: `(index, squared distance)`.
    pub fn nearest(&self, q: &Point2<f64>) -> Option<(usize, f64)> {
        let tree = self.tree.as_ref()?;
        let nn = tree.nearest_one::<SquaredEuclidean>(&to_array(q));
        Some((nn.item as usize, nn.distance))
    }
}

/// The point-to-line residual `r = nᵀ (T p − q)` and its Jacobian `nᵀ [R, R J p]` (1×3) with
/// respect to a right perturbation `T · Exp(δ)`.
pub fn point_to_line_residual(
    target_from_source: &Se2,
    p: &Point2<f64>,
    q: &Point2<f64>,
    normal: &Vector2<f64>,
) -> (f64, RowVector3<f64>) {
    let (tp, j, _) = target_from_source.transform_point_with_jacobians(p);
    (normal.dot(&(tp - q)), normal.transpose() * j)
}

/// Geman-McClure IRLS weight `(κ² / (κ² + r²))²`.
pub fn geman_mcclure_weight(residual: f64, kernel_scale: f64) -> f64 {
    let k2 = kernel_scale * kernel_scale;
    let w = k2 / (k2 + residual * residual);
    w * w
}

/// What one ICP run found, beyond the [`Registration`].
#[derive(Clone, Debug, PartialEq)]
pub struct IcpOutcome {
    /// The registration (pose, information, inliers, RMSE, iterations, convergence).
    pub registration: Registration<Se2>,
    /// Directions of the tangent `[v_x, v_y, ω]` (unit vectors of the scaled tangent
    /// `[v_x, v_y, L ω]`, `L` the RMS range of the source points) that the geometry did not
    /// constrain at the last iteration: the pose was not moved along them. Empty when the
    /// problem was well conditioned. A corridor along the sensor's x axis gives `≈ [±1, 0, 0]`.
    pub degenerate_directions: Vec<Vector3<f64>>,
    /// The smallest over the largest eigenvalue of the scaled Gauss-Newton matrix.
    pub eigen_ratio: f64,
    /// How many source points were line-like and so took part (the inliers are among them).
    pub source_used: usize,
}

/// Accumulated normal equations of one association pass.
struct Normals {
    h: Matrix3<f64>,
    g: Vector3<f64>,
    inliers: usize,
    sum_r2: f64,
    sum_wr2: f64,
    sum_w: f64,
}

/// Point-to-line ICP with a Geman-McClure kernel and degeneracy-aware Gauss-Newton steps.
///
/// Each step solves the scaled normal equations `(S H S) δ' = −S g` (`S = diag(1, 1, 1/L)`) in
/// the eigenbasis of `S H S` and leaves out the eigen-directions whose eigenvalue is below
/// `degeneracy_eigen_ratio` times the largest (Zhang et al. 2016's solution remapping): along a
/// corridor's axis the pose keeps its guess instead of sliding. At the end, with the final
/// associations, the information is `Ω = JᵀWJ / σ²` with `σ² = max(Σ wᵢrᵢ² / Σ wᵢ, σ_min²)`,
/// with the degenerate eigen-directions (the same test, on the final `JᵀWJ`) taken out: the
/// pose did not use them, so the registration carries no information along them.
#[derive(Clone, Debug, PartialEq)]
pub struct PointToLineIcp {
    config: IcpConfig,
}

impl PointToLineIcp {
    /// An ICP with the given configuration (checked).
    pub fn new(config: IcpConfig) -> Result<Self, LidarError> {
        config.validate()?;
        Ok(Self { config })
    }
    /// The configuration.
    pub fn config(&self) -> &IcpConfig {
        &self.config
    }

    fn accumulate(
        &self,
        source: &[Point2<f64>],
        target: &LineMap,
        pose: &Se2,
        max_distance_m: f64,
        kernel_scale_m: f64,
    ) -> Normals {
        let d2_max = max_distance_m * max_distance_m;
        let mut acc = Normals {
            h: Matrix3::zeros(),
            g: Vector3::zeros(),
            inliers: 0,
            sum_r2: 0.0,
            sum_wr2: 0.0,
            sum_w: 0.0,
        };
        for p in source {
            let tp = pose.transform_point(p);
            let Some((idx, d2)) = target.nearest(&tp) else { continue };
            if d2 > d2_max || !target.projects_onto(idx, &tp) {
                continue;
            }
            let (r, j) =
                point_to_line_residual(pose, p, &target.anchors[idx], &target.normals[idx]);
            let w = geman_mcclure_weight(r, kernel_scale_m);
            let jt = j.transpose();
            acc.h += jt * j * w;
            acc.g += jt * (w * r);
            acc.inliers += 1;
            acc.sum_r2 += r * r;
            acc.sum_wr2 += w * r * r;
            acc.sum_w += w;
        }
        acc
    }

    /// Registers `source` (sensor frame) to `target`, starting from `guess` =
    /// `target_from_source`, with correspondence distance `max_distance_m` and kernel scale
    /// `kernel_scale_m`.
    pub fn align(
        &self,
        source: &[Point2<f64>],
        target: &LineMap,
        guess: &Se2,
        max_distance_m: f64,
        kernel_scale_m: f64,
    ) -> Result<IcpOutcome, LidarError> {
        self.align_with_prior(source, target, guess, max_distance_m, kernel_scale_m, None)
    }

    /// [`PointToLineIcp::align`] with a Gaussian prior on the pose centred at `guess`, of
    /// standard deviations `prior_sigmas = [x (m), y (m), θ (rad)]` on `log(guess⁻¹ T)`: each
    /// step then minimises `½ Σ wᵢrᵢ² / σ² + ½ eᵀ Λ e` (`σ²` the weighted residual variance of
    /// the step's associations, floored as for the information), the maximum a posteriori pose
    /// of the scan and the motion guess. Where the scan constrains the pose well the prior is
    /// negligible; along a direction it constrains only weakly (a corridor with a few far
    /// returns along its axis) the pose is the information-weighted blend of the two instead
    /// of whatever the weak constraint says. The returned information is the scan's alone.
    pub fn align_with_prior(
        &self,
        source: &[Point2<f64>],
        target: &LineMap,
        guess: &Se2,
        max_distance_m: f64,
        kernel_scale_m: f64,
        prior_sigmas: Option<[f64; 3]>,
    ) -> Result<IcpOutcome, LidarError> {
        let prior = match prior_sigmas {
            Some(sig) if sig.iter().all(|v| v.is_finite() && *v > 0.0) => Some(
                Matrix3::from_diagonal(&Vector3::from_iterator(sig.iter().map(|v| 1.0 / (v * v)))),
            ),
            Some(_) => {
                return Err(LidarError::Config {
                    field: "prior_sigmas",
                    value: f64::NAN,
                    reason: "positive and finite",
                });
            }
            None => None,
        };
        let guess_inv = guess.inverse();
        let floor2 = self.config.min_residual_sigma_m * self.config.min_residual_sigma_m;
        check_finite("source scan", source)?;
        let guess_ok = guess.to_xytheta().iter().all(|v| v.is_finite());
        if !guess_ok {
            return Err(LidarError::NonFinite { what: "ICP initial guess" });
        }
        if max_distance_m.is_nan()
            || kernel_scale_m.is_nan()
            || max_distance_m <= 0.0
            || kernel_scale_m <= 0.0
        {
            return Err(LidarError::Config {
                field: "max_distance_m / kernel_scale_m",
                value: max_distance_m.min(kernel_scale_m),
                reason: "positive",
            });
        }
        let need = self.config.min_correspondences;
        // Source points at corners or alone are left out as in the target: matched to a wall's
        // line they would pull the pose (and a moved copy would then not be recovered exactly).
        let source_lines = LineMap::new(source, &self.config)?;
        let source = source_lines.points();
        if source.len() < need {
            return Err(LidarError::TooFewPoints { what: "source scan", got: source.len(), need });
        }
        if target.len() < need {
            return Err(LidarError::TooFewPoints { what: "target", got: target.len(), need });
        }
        let rms_range = (source.iter().map(|p| p.coords.norm_squared()).sum::<f64>()
            / source.len() as f64)
            .sqrt()
            .max(1.0);
        let s = Vector3::new(1.0, 1.0, 1.0 / rms_range);
        let mut pose = *guess;
        let mut converged = false;
        let mut iterations = 0;
        let mut degenerate = Vec::new();
        let mut eigen_ratio = 1.0;
        for _ in 0..self.config.max_iterations {
            iterations += 1;
            let acc = self.accumulate(source, target, &pose, max_distance_m, kernel_scale_m);
            if acc.inliers < need {
                return Err(LidarError::TooFewCorrespondences {
                    got: acc.inliers,
                    need,
                    max_distance_m,
                });
            }
            let (mut h, mut g) = (acc.h, acc.g);
            if let Some(lambda) = &prior {
                // in the units of the data term: Λ σ², with σ² this step's residual variance
                let sigma2 = (acc.sum_wr2 / acc.sum_w.max(f64::MIN_POSITIVE)).max(floor2);
                let e = guess_inv.compose(&pose).log();
                h += lambda * sigma2;
                g += lambda * (e * sigma2);
            }
            let hs = Matrix3::from_diagonal(&s) * h * Matrix3::from_diagonal(&s);
            let gs = g.component_mul(&s);
            let eig = SymmetricEigen::new(hs);
            let l_max = eig.eigenvalues.max();
            if l_max.is_nan() || l_max <= 0.0 || !l_max.is_finite() {
                return Err(LidarError::Singular { min_eigenvalue: eig.eigenvalues.min() });
            }
            eigen_ratio = eig.eigenvalues.min() / l_max;
            let mut step_s = Vector3::zeros();
            degenerate.clear();
            for k in 0..3 {
                let v = eig.eigenvectors.column(k).into_owned();
                let l = eig.eigenvalues[k];
                if l >= self.config.degeneracy_eigen_ratio * l_max && l > 0.0 {
                    step_s -= v * (v.dot(&gs) / l);
                } else {
                    // a canonical sign, so that the reported direction is reproducible
                    let sign = if v.iamax() < 3 && v[v.iamax()] < 0.0 { -1.0 } else { 1.0 };
                    degenerate.push(v * sign);
                }
            }
            let step = step_s.component_mul(&s);
            pose = pose.compose(&Se2::exp(&step));
            if step.xy().norm() < self.config.convergence_translation_m
                && step.z.abs() < self.config.convergence_rotation_rad
            {
                converged = true;
                break;
            }
        }
        let acc = self.accumulate(source, target, &pose, max_distance_m, kernel_scale_m);
        if acc.inliers < need {
            return Err(LidarError::TooFewCorrespondences {
                got: acc.inliers,
                need,
                max_distance_m,
            });
        }
        let sigma2 = (acc.sum_wr2 / acc.sum_w.max(f64::MIN_POSITIVE))
            .max(self.config.min_residual_sigma_m * self.config.min_residual_sigma_m);
        // Along a degenerate direction the pose is the guess, not the registration's: the
        // information keeps only the directions the steps solved for (in the scaled basis,
        // `S⁻¹ (Σ λₖ vₖ vₖᵀ) S⁻¹` over the eigen-directions that passed the test), so that a
        // graph built on it takes that direction from the motion model instead of from a
        // constraint the estimate never used.
        let hs = Matrix3::from_diagonal(&s) * acc.h * Matrix3::from_diagonal(&s);
        let eig = SymmetricEigen::new(hs);
        let l_max = eig.eigenvalues.max();
        let mut kept = Matrix3::zeros();
        for k in 0..3 {
            let v = eig.eigenvectors.column(k).into_owned();
            let l = eig.eigenvalues[k];
            if l >= self.config.degeneracy_eigen_ratio * l_max && l > 0.0 {
                kept += v * v.transpose() * l;
            }
        }
        let s_inv = Matrix3::from_diagonal(&s.map(|v| 1.0 / v));
        let kept = s_inv * kept * s_inv;
        let info = (kept + kept.transpose()) * (0.5 / sigma2);
        Ok(IcpOutcome {
            registration: Registration {
                target_from_source: pose,
                information: DMatrix::from_column_slice(3, 3, info.as_slice()),
                inliers: acc.inliers,
                rmse_m: (acc.sum_r2 / acc.inliers as f64).sqrt(),
                iterations,
                converged,
            },
            degenerate_directions: degenerate,
            eigen_ratio,
            source_used: source.len(),
        })
    }
}

impl ScanRegistration for PointToLineIcp {
    type Error = LidarError;
    type Point = Point2<f64>;
    type Pose = Se2;

    /// Fits the target's normals ([`LineMap::new`]) and runs [`PointToLineIcp::align`] with
    /// the configured `max_correspondence_distance_m` and `kernel_scale_m`.
    fn register(
        &mut self,
        source: &[Point2<f64>],
        target: &[Point2<f64>],
        guess: &Se2,
    ) -> Result<Registration<Se2>, LidarError> {
        let map = LineMap::new(target, &self.config)?;
        self.align(
            source,
            &map,
            guess,
            self.config.max_correspondence_distance_m,
            self.config.kernel_scale_m,
        )
        .map(|o| o.registration)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_fit_of_a_horizontal_segment_has_a_vertical_normal() {
        let pts: Vec<_> = (0..5).map(|i| Point2::new(i as f64 * 0.1, 2.0)).collect();
        let (n, ratio, mean) = fit_line(&pts).unwrap();
        assert!((mean - Point2::new(0.2, 2.0)).norm() < 1e-12, "{mean:?}");
        assert!(n.x.abs() < 1e-12 && (n.y.abs() - 1.0).abs() < 1e-12, "{n:?}");
        assert!(ratio < 1e-12);
    }
}
