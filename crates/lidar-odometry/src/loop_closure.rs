//! Loop closure: candidates from the query's estimate and uncertainty, verified by correlative
//! scan-to-submap matching with a score threshold, then refined by ICP and checked again.

use nalgebra::{DMatrix, Matrix2, Point2};
use slam_core::stages::LoopClosure;
use slam_core::{LieGroup, LoopCloser, RelativeUncertainty, Se2, Timestamp};

use crate::config::LoopClosureConfig;
use crate::correlative::{LikelihoodGrid, SearchWindow, correlative_match_unambiguous};
use crate::error::{LidarError, check_finite};
use crate::grid::voxel_downsample;
use crate::icp::{LineMap, PointToLineIcp};

#[derive(Clone, Debug, PartialEq)]
struct StoredKeyframe {
    id: u64,
    stamp: Timestamp,
    /// Downsampled, sensor frame, `f32` (millimetres need no more within a scan's range).
    points: Vec<[f32; 2]>,
    pose: Se2,
}

fn widen(p: &[f32; 2]) -> Point2<f64> {
    Point2::new(f64::from(p[0]), f64::from(p[1]))
}

/// What became of one verified candidate (for diagnostics and tests).
#[derive(Clone, Debug, PartialEq)]
pub struct CandidateReport {
    /// The candidate keyframe (the submap's anchor).
    pub matched: u64,
    /// The correlative score (mean likelihood, `[0, 1]`), if the search found a pose scoring
    /// at least `min_score`.
    pub score: Option<f64>,
    /// The score of a rival (a pose more than `ambiguity_separation_m` from the match scoring
    /// above `max_runner_up_ratio` times it; the first the search found, not necessarily the
    /// runner-up), if there was one.
    pub runner_up_score: Option<f64>,
    /// The refinement's inlier ratio, if it ran.
    pub inlier_ratio: Option<f64>,
    /// The refinement's RMSE (m), if it ran.
    pub rmse_m: Option<f64>,
    /// `None` when accepted, else why it was rejected.
    pub rejected: Option<String>,
}

/// Loop-closure detection and verification ([`LoopCloser`] for 2-D keyframes).
///
/// **Candidates** for a query keyframe are the older keyframes (not among the
/// `skip_recent_keyframes` before it) whose estimated position lies within
/// `r = min(search_radius_m + k σ_q, max_search_radius_m)` of the query's, where `σ_q²` is the
/// largest eigenvalue of the position block of the query's own covariance, its drift since
/// its last closure ([`RelativeUncertainty::query_covariance`]; `k = uncertainty_sigmas`;
/// `σ_q = 0` without one). They are taken nearest first, at most `max_candidates`, no two within `submap_keyframes` of each
/// other or of a place already considered for this query, and none within
/// `recent_closure_keyframes` of a keyframe that one of the last `recent_closure_keyframes`
/// queries closed to. A candidate whose closure would carry little information the graph
/// lacks is not verified (a verification is the search's main cost, and the closure would
/// cost an optimisation): with `Σ` the relative covariance and `Ω` the information of a
/// closure of standard deviations `expected_closure_sigmas`, the expected gain is
/// `½ ln det(I + Σ Ω)` (the mutual information between the closure and the relative pose,
/// for Gaussians), and a candidate below `min_information_gain_nats` is redundant: the graph
/// already ties that place to the query as well as a closure would. The candidates are
/// verified in turn until `max_closures_per_query` are accepted: a closure ties the query to
/// its neighbourhood, so the other candidates' gains, computed before it, are stale; the next
/// keyframe asks again with the marginals that include it. A place last seen before
/// a long detour keeps a large `Σ` however recently the query closed a loop elsewhere, and a
/// revisit missed once (an occluded scan) stays informative, so a later keyframe finds it.
///
/// **Verification** of a candidate `c`: its submap is the keyframes `c ± submap_keyframes`
/// (eligible ones only) in `c`'s frame; the query's points are matched against the submap's
/// likelihood grid by [`correlative_match`](crate::correlative_match) around the prior
/// `T̂ = X_c⁻¹ X_q` within `clamp(kσ, search_linear_m, max_search_linear_m)` and
/// `max(search_angular_rad, kσ_θ)`, with `σ`, `σ_θ` from the covariance relative to `c`
/// ([`RelativeUncertainty::relative_covariance`]: the window grows with the drift since `c`
/// was last seen, not since the last closure anywhere);
/// a score below `min_score` rejects it, and so does a rival (any pose more than
/// `ambiguity_separation_m` from the match) scoring above `max_runner_up_ratio` times the
/// match's score ([`correlative_match_unambiguous`]):
/// the scan fits two places of the submap. The best pose is refined by point-to-line ICP against
/// the submap, which must keep `min_inlier_ratio` of the query's points within
/// `refine_max_distance_m`, an RMSE below `max_rmse_m`, no degenerate direction, and stay
/// within `max_refine_shift_m` of the correlative pose. The closure's information is the
/// refinement's `JᵀWJ/σ²` times `information_scale`.
#[derive(Debug)]
pub struct LoopDetector {
    config: LoopClosureConfig,
    icp: PointToLineIcp,
    keyframes: Vec<StoredKeyframe>,
    last_reports: Vec<CandidateReport>,
    /// The closures returned for recent queries, `(matched, query)`, oldest first.
    recent_closures: std::collections::VecDeque<(u64, u64)>,
    /// Candidates skipped as near a recent closure.
    skipped_near_closures: usize,
    /// Candidates skipped as redundant (expected information gain below the threshold).
    skipped_redundant: usize,
    /// Relative covariances asked of the uncertainty.
    uncertainty_queries: usize,
    /// Candidates verified.
    verified: usize,
}

impl LoopDetector {
    /// A detector with the given configuration (checked).
    pub fn new(config: LoopClosureConfig) -> Result<Self, LidarError> {
        config.validate()?;
        let icp = PointToLineIcp::new(config.icp.clone())?;
        Ok(Self {
            config,
            icp,
            keyframes: Vec::new(),
            last_reports: Vec::new(),
            recent_closures: std::collections::VecDeque::new(),
            skipped_near_closures: 0,
            skipped_redundant: 0,
            uncertainty_queries: 0,
            verified: 0,
        })
    }
    /// The configuration.
    pub fn config(&self) -> &LoopClosureConfig {
        &self.config
    }
    /// Number of keyframes held.
    pub fn len(&self) -> usize {
        self.keyframes.len()
    }
    /// Whether no keyframe was added.
    pub fn is_empty(&self) -> bool {
        self.keyframes.is_empty()
    }
    /// The current pose estimate of a keyframe.
    pub fn pose(&self, id: u64) -> Option<Se2> {
        self.index(id).map(|i| self.keyframes[i].pose)
    }
    /// Candidates not verified so far because they lay near a recent closure
    /// (`recent_closure_keyframes`).
    pub fn skipped_near_closures(&self) -> usize {
        self.skipped_near_closures
    }
    /// Candidates not verified so far because a closure to them would have carried less than
    /// `min_information_gain_nats` (they were tied to the query already).
    pub fn skipped_redundant(&self) -> usize {
        self.skipped_redundant
    }
    /// Bytes held: the keyframes with their downsampled points and the recent closures.
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        self.keyframes.capacity() * size_of::<StoredKeyframe>()
            + self
                .keyframes
                .iter()
                .map(|k| k.points.capacity() * size_of::<[f32; 2]>())
                .sum::<usize>()
            + self.recent_closures.capacity() * size_of::<(u64, u64)>()
            + self.last_reports.capacity() * size_of::<CandidateReport>()
    }
    /// Candidates verified so far (each a correlative search).
    pub fn verified(&self) -> usize {
        self.verified
    }
    /// Relative covariances asked of the [`RelativeUncertainty`] so far (one per place
    /// considered).
    pub fn uncertainty_queries(&self) -> usize {
        self.uncertainty_queries
    }
    /// What the last [`LoopCloser::detect`] made of each candidate it verified.
    pub fn last_reports(&self) -> &[CandidateReport] {
        &self.last_reports
    }

    fn index(&self, id: u64) -> Option<usize> {
        self.keyframes.binary_search_by_key(&id, |k| k.id).ok()
    }

    /// `(position σ, heading σ)` from a 3×3 covariance.
    fn sigmas(cov: &DMatrix<f64>) -> Result<(f64, f64), LidarError> {
        Self::check_covariance(cov)?;
        let block = Matrix2::new(cov[(0, 0)], cov[(0, 1)], cov[(1, 0)], cov[(1, 1)]);
        let l = block.symmetric_eigen().eigenvalues.max().max(0.0);
        Ok((l.sqrt(), cov[(2, 2)].max(0.0).sqrt()))
    }

    fn check_covariance(cov: &DMatrix<f64>) -> Result<(), LidarError> {
        if cov.nrows() != 3 || cov.ncols() != 3 || cov.iter().any(|v| !v.is_finite()) {
            return Err(LidarError::NonFinite {
                what: "loop-search uncertainty (a finite 3×3 covariance)",
            });
        }
        Ok(())
    }

    /// `½ ln det(I + Σ Ω)` for the expected closure information `Ω` (nats); a covariance that
    /// is not positive semi-definite counts as unknown (infinite gain).
    fn information_gain(&self, cov: &DMatrix<f64>) -> f64 {
        let s = self.config.expected_closure_sigmas;
        let root = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(
            1.0 / s[0],
            1.0 / s[1],
            1.0 / s[2],
        ));
        let sigma = nalgebra::Matrix3::from_iterator(cov.iter().copied());
        // det(I + Σ Ω) = det(I + Ω^½ Σ Ω^½), symmetric positive definite for Σ ⪰ 0
        let m = nalgebra::Matrix3::identity() + root * sigma * root;
        match m.cholesky() {
            Some(c) => c.l().diagonal().iter().map(|d| d.ln()).sum(),
            None => f64::INFINITY,
        }
    }

    fn verify(
        &self,
        qi: usize,
        ci: usize,
        last_eligible: usize,
        sigma_xy: f64,
        sigma_th: f64,
    ) -> (CandidateReport, Option<LoopClosure<Se2>>) {
        let cfg = &self.config;
        let q = &self.keyframes[qi];
        let c = &self.keyframes[ci];
        let mut report = CandidateReport {
            matched: c.id,
            score: None,
            runner_up_score: None,
            inlier_ratio: None,
            rmse_m: None,
            rejected: None,
        };
        let lo = ci.saturating_sub(cfg.submap_keyframes);
        let hi = (ci + cfg.submap_keyframes).min(last_eligible);
        let c_inv = c.pose.inverse();
        let mut submap = Vec::new();
        for k in &self.keyframes[lo..=hi] {
            let c_from_k = c_inv.compose(&k.pose);
            submap.extend(k.points.iter().map(|p| c_from_k.transform_point(&widen(p))));
        }
        let mut submap = voxel_downsample(&submap, cfg.grid_resolution_m);
        let k = cfg.uncertainty_sigmas;
        let window = SearchWindow {
            linear_m: (k * sigma_xy).clamp(cfg.search_linear_m, cfg.max_search_linear_m),
            angular_rad: cfg.search_angular_rad.max(k * sigma_th).min(std::f64::consts::PI),
            angular_step_rad: cfg.angular_step_rad,
            coarse_factor: cfg.coarse_factor,
        };
        let prior = c_inv.compose(&q.pose);
        let query: Vec<Point2<f64>> =
            q.points.iter().map(widen).filter(|p| p.coords.norm() <= cfg.match_range_m).collect();
        // only the part of the submap the query can reach from anywhere in the window
        let reach = query.iter().map(|p| p.coords.norm()).fold(0.0, f64::max)
            + window.linear_m
            + 3.0 * cfg.likelihood_sigma_m;
        let centre = prior.translation();
        submap.retain(|p| (p.coords - centre).norm() <= reach);
        let grid = LikelihoodGrid::new(
            &submap,
            cfg.grid_resolution_m,
            cfg.likelihood_sigma_m,
            window.linear_m,
        );
        // one point per grid cell is all the correlative score can tell apart
        let coarse_query = voxel_downsample(&query, cfg.grid_resolution_m);
        // the score test and the ambiguity test as decisions (no score below `min_score`,
        // no runner-up's score, only whether a rival beats the ratio)
        let Some(test) = correlative_match_unambiguous(
            &grid,
            &coarse_query,
            &prior,
            &window,
            cfg.min_score,
            cfg.ambiguity_separation_m,
            cfg.max_runner_up_ratio,
        ) else {
            report.rejected = Some("the query has no points".into());
            return (report, None);
        };
        let Some(found) = test.best else {
            report.rejected = Some(format!("no pose of the window scores {}", cfg.min_score));
            return (report, None);
        };
        let runner_up = test.rival;
        report.score = Some(found.score);
        report.runner_up_score = runner_up.map(|r| r.score);
        if let Some(r) = runner_up
            && r.score > cfg.max_runner_up_ratio * found.score
        {
            report.rejected = Some(format!(
                "ambiguous: a pose {:.2} m away scores {:.3} against the best {:.3}",
                (r.pose.translation() - found.pose.translation()).norm(),
                r.score,
                found.score
            ));
            return (report, None);
        }
        let refined = LineMap::new(&submap, &cfg.icp).and_then(|map| {
            self.icp.align(
                &query,
                &map,
                &found.pose,
                cfg.refine_max_distance_m,
                cfg.refine_kernel_m,
            )
        });
        let out = match refined {
            Ok(out) => out,
            Err(e) => {
                report.rejected = Some(format!("ICP refinement failed: {e}"));
                return (report, None);
            }
        };
        let reg = &out.registration;
        let ratio = reg.inliers as f64 / query.len() as f64;
        report.inlier_ratio = Some(ratio);
        report.rmse_m = Some(reg.rmse_m);
        let shift = found.pose.inverse().compose(&reg.target_from_source).translation().norm();
        let rejected = if ratio < cfg.min_inlier_ratio {
            Some(format!("inlier ratio {ratio:.3} below {}", cfg.min_inlier_ratio))
        } else if reg.rmse_m > cfg.max_rmse_m {
            Some(format!("refinement RMSE {:.4} m above {}", reg.rmse_m, cfg.max_rmse_m))
        } else if !out.degenerate_directions.is_empty() {
            Some("degenerate geometry: the closure would not fix every direction".into())
        } else if shift > cfg.max_refine_shift_m {
            Some(format!("refinement moved {shift:.3} m from the correlative match"))
        } else {
            None
        };
        if rejected.is_some() {
            report.rejected = rejected;
            return (report, None);
        }
        let closure = LoopClosure {
            query: q.id,
            matched: c.id,
            matched_from_query: reg.target_from_source,
            information: &reg.information * cfg.information_scale,
            score: found.score,
        };
        (report, Some(closure))
    }
}

impl LoopCloser for LoopDetector {
    type Error = LidarError;
    type Point = Point2<f64>;
    type Pose = Se2;

    /// Stores the keyframe's points, downsampled to `query_voxel_m`. Ids must increase.
    fn add_keyframe(
        &mut self,
        id: u64,
        stamp: Timestamp,
        points: &[Point2<f64>],
        world_from_sensor: &Se2,
    ) -> Result<(), LidarError> {
        check_finite("keyframe", points)?;
        if !world_from_sensor.to_xytheta().iter().all(|v| v.is_finite()) {
            return Err(LidarError::NonFinite { what: "keyframe pose" });
        }
        if let Some(last) = self.keyframes.last()
            && id <= last.id
        {
            return Err(LidarError::KeyframeOrder { id, last: last.id });
        }
        self.keyframes.push(StoredKeyframe {
            id,
            stamp,
            points: voxel_downsample(points, self.config.query_voxel_m)
                .iter()
                .map(|p| [p.x as f32, p.y as f32])
                .collect(),
            pose: *world_from_sensor,
        });
        Ok(())
    }

    /// Unknown ids are ignored.
    fn update_poses(&mut self, poses: &[(u64, Se2)]) {
        for (id, pose) in poses {
            if let Some(i) = self.index(*id) {
                self.keyframes[i].pose = *pose;
            }
        }
    }

    fn detect(
        &mut self,
        query: u64,
        uncertainty: &dyn RelativeUncertainty,
    ) -> Result<Vec<LoopClosure<Se2>>, LidarError> {
        self.last_reports.clear();
        let qi = self.index(query).ok_or(LidarError::UnknownKeyframe { id: query })?;
        let cfg = &self.config;
        let window = cfg.recent_closure_keyframes as u64;
        while self.recent_closures.front().is_some_and(|(_, q)| query.saturating_sub(*q) > window) {
            self.recent_closures.pop_front();
        }
        let Some(last_eligible) = qi.checked_sub(cfg.skip_recent_keyframes + 1) else {
            return Ok(Vec::new());
        };
        let sigma_q = match uncertainty.query_covariance(query) {
            Some(c) => Self::sigmas(&c)?.0,
            None => 0.0,
        };
        let radius =
            (cfg.search_radius_m + cfg.uncertainty_sigmas * sigma_q).min(cfg.max_search_radius_m);
        let q = self.keyframes[qi].pose.translation();
        let mut near: Vec<(f64, usize)> = self.keyframes[..=last_eligible]
            .iter()
            .enumerate()
            .map(|(i, k)| ((k.pose.translation() - q).norm(), i))
            .filter(|(d, _)| *d <= radius)
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // (index, σ_xy, σ_θ) of the candidates to verify; every place considered
        let mut anchors: Vec<(usize, f64, f64)> = Vec::new();
        let mut considered = std::collections::BTreeSet::new();
        let spacing = cfg.submap_keyframes;
        for (_, i) in near {
            if anchors.len() >= cfg.max_candidates {
                break;
            }
            if considered.range(i.saturating_sub(spacing)..=i + spacing).next().is_some() {
                continue;
            }
            let id = self.keyframes[i].id;
            if window > 0 && self.recent_closures.iter().any(|(m, _)| m.abs_diff(id) <= window) {
                self.skipped_near_closures += 1;
                continue;
            }
            self.uncertainty_queries += 1;
            let cov = uncertainty.relative_covariance(query, id);
            let (sigma_xy, sigma_th) = match &cov {
                Some(c) => Self::sigmas(c)?,
                None => (0.0, 0.0),
            };
            considered.insert(i);
            if let Some(c) = &cov
                && cfg.min_information_gain_nats > 0.0
                && self.information_gain(c) < cfg.min_information_gain_nats
            {
                self.skipped_redundant += 1;
                continue;
            }
            anchors.push((i, sigma_xy, sigma_th));
        }
        let mut closures = Vec::new();
        for (ci, sigma_xy, sigma_th) in anchors {
            if cfg.max_closures_per_query > 0 && closures.len() >= cfg.max_closures_per_query {
                break;
            }
            let (report, closure) = self.verify(qi, ci, last_eligible, sigma_xy, sigma_th);
            self.last_reports.push(report);
            self.verified += 1;
            closures.extend(closure);
        }
        closures.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.matched.cmp(&b.matched)));
        if window > 0 {
            self.recent_closures.extend(closures.iter().map(|c| (c.matched, c.query)));
        }
        Ok(closures)
    }
}
