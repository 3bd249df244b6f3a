//! Typed configuration with documented defaults (`serde`, `deny_unknown_fields`).
//!
//! The defaults are meant to work unchanged on the CARMEN logs (intel, aces: 180 beams over
//! 180°, about 5 scans/s, with wheel odometry as the motion guess) and on `slam-sim` scans
//! (1080 beams over 360°, 20 Hz). Every length is in metres, every angle in radians, every
//! duration in seconds; the unit is in the field's name.

use serde::{Deserialize, Deserializer, Serialize};

use crate::error::LidarError;

fn check(
    field: &'static str,
    value: f64,
    ok: bool,
    reason: &'static str,
) -> Result<(), LidarError> {
    if ok && value.is_finite() { Ok(()) } else { Err(LidarError::Config { field, value, reason }) }
}

/// Point-to-line ICP ([`crate::PointToLineIcp`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IcpConfig {
    /// Gauss-Newton iterations at most (each re-associates the correspondences). Default 30.
    pub max_iterations: usize,
    /// Convergence: the step's translation below this (m). Default 1e-5.
    pub convergence_translation_m: f64,
    /// Convergence: the step's rotation below this (rad). Default 1e-5.
    pub convergence_rotation_rad: f64,
    /// Fewest correspondences for a registration. Default 10.
    pub min_correspondences: usize,
    /// Neighbours (the point included) used to fit each target point's line. Default 6.
    pub normal_neighbours: usize,
    /// Neighbours farther than this are not used for the line fit (m). Default 1.0.
    pub normal_radius_m: f64,
    /// A target point gets a normal only if its neighbourhood is line-like: smallest over
    /// largest eigenvalue of the neighbours' covariance at most this. Default 0.5 (0.1 left
    /// too few points of ACES's sparse 1° scans: local relations error 0.059 m against 0.036).
    pub max_line_eigen_ratio: f64,
    /// Correspondence distance when called through [`slam_core::ScanRegistration`] (m); the
    /// odometry passes its adaptive threshold instead. Default 1.0.
    pub max_correspondence_distance_m: f64,
    /// Robust-kernel scale κ when called through [`slam_core::ScanRegistration`] (m); the
    /// odometry passes σ/3 instead. Default 0.1.
    pub kernel_scale_m: f64,
    /// Degeneracy test: a direction of the Gauss-Newton matrix (rotation scaled by the RMS
    /// point range) whose eigenvalue is below this fraction of the largest is not updated.
    /// Default 0.002 (a 2 m wide corridor seen to 30 m gives about 1e-4; a 20 m hall seen
    /// from a corner, 1e-2).
    pub degeneracy_eigen_ratio: f64,
    /// Floor of the residual standard deviation σ used for the information matrix (m).
    /// Default 0.01.
    pub min_residual_sigma_m: f64,
    /// The point each target line passes through, from which the point-to-line residual is
    /// measured (see [`LineAnchor`]). Default [`LineAnchor::Point`] (exact on noise-free
    /// copies); the odometry's local map uses [`LineAnchor::Mean`].
    pub line_anchor: LineAnchor,
}

/// Where a target point's fitted line is anchored: the residual of a source point matched to
/// target point `q` (normal `n`, fitted to `q`'s neighbourhood `N(q)`) is `nᵀ(T p − a)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LineAnchor {
    /// `a = q`, the target point itself: the line through `q` with the fitted normal. Exact
    /// when target and source are the same noise-free points, but `q`'s own noise along `n`
    /// enters every residual matched to it.
    Point,
    /// `a = mean of N(q)`, the least-squares line of the neighbourhood (the line the normal was
    /// fitted to passes through the mean): the noise of the target points along the normal is
    /// averaged over the `k` neighbours (its standard deviation divided by `√k`). Biased at a
    /// corner, where the neighbourhood is not one line.
    Mean,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            convergence_translation_m: 1e-5,
            convergence_rotation_rad: 1e-5,
            min_correspondences: 10,
            normal_neighbours: 6,
            normal_radius_m: 1.0,
            max_line_eigen_ratio: 0.5,
            max_correspondence_distance_m: 1.0,
            kernel_scale_m: 0.1,
            degeneracy_eigen_ratio: 0.002,
            min_residual_sigma_m: 0.01,
            line_anchor: LineAnchor::Point,
        }
    }
}

impl IcpConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), LidarError> {
        check(
            "icp.max_iterations",
            self.max_iterations as f64,
            self.max_iterations >= 1,
            "at least 1",
        )?;
        check(
            "icp.convergence_translation_m",
            self.convergence_translation_m,
            self.convergence_translation_m >= 0.0,
            "non-negative",
        )?;
        check(
            "icp.convergence_rotation_rad",
            self.convergence_rotation_rad,
            self.convergence_rotation_rad >= 0.0,
            "non-negative",
        )?;
        check(
            "icp.min_correspondences",
            self.min_correspondences as f64,
            self.min_correspondences >= 3,
            "at least 3",
        )?;
        check(
            "icp.normal_neighbours",
            self.normal_neighbours as f64,
            self.normal_neighbours >= 3,
            "at least 3",
        )?;
        check("icp.normal_radius_m", self.normal_radius_m, self.normal_radius_m > 0.0, "positive")?;
        check(
            "icp.max_line_eigen_ratio",
            self.max_line_eigen_ratio,
            (0.0..=1.0).contains(&self.max_line_eigen_ratio),
            "in [0, 1]",
        )?;
        check(
            "icp.max_correspondence_distance_m",
            self.max_correspondence_distance_m,
            self.max_correspondence_distance_m > 0.0,
            "positive",
        )?;
        check("icp.kernel_scale_m", self.kernel_scale_m, self.kernel_scale_m > 0.0, "positive")?;
        check(
            "icp.degeneracy_eigen_ratio",
            self.degeneracy_eigen_ratio,
            (0.0..1.0).contains(&self.degeneracy_eigen_ratio),
            "in [0, 1)",
        )?;
        check(
            "icp.min_residual_sigma_m",
            self.min_residual_sigma_m,
            self.min_residual_sigma_m > 0.0,
            "positive",
        )
    }
}

/// The laser-odometry front end ([`crate::LidarOdometry`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryConfig {
    /// Returns closer than this are dropped (m): the robot itself. Default 0.1.
    pub min_range_m: f64,
    /// Returns farther than this are dropped (m). Default 40.
    pub max_range_m: f64,
    /// Grid side for downsampling each scan (m). Default 0.05.
    pub scan_voxel_m: f64,
    /// Grid side for downsampling the local map (m). Default 0.05.
    pub map_voxel_m: f64,
    /// Keyframes kept in the local map. Default 20.
    pub local_map_keyframes: usize,
    /// A scan becomes a keyframe when it is this far from the last keyframe (m). Default 0.3.
    pub keyframe_distance_m: f64,
    /// ... or turned this much from it (rad). Default 0.2 (11.5°).
    pub keyframe_angle_rad: f64,
    /// ... or this long after it (s). Default 10.
    pub keyframe_interval_s: f64,
    /// KISS-ICP's adaptive threshold: σ before any motion sample (m). Default 0.3.
    pub initial_sigma_m: f64,
    /// Only scans that moved at least this far (translation plus `model_range_m` times
    /// rotation, m) feed the model-deviation statistics. Default 0.05.
    pub min_motion_m: f64,
    /// The range that converts a rotation error into a displacement in the model error
    /// `‖t‖ + 2 r sin(θ/2)` (m); KISS-ICP uses the sensor's maximum range. Default 10.
    pub model_range_m: f64,
    /// Floor of the adaptive σ (m), so that a few perfect predictions cannot shrink the
    /// correspondence distance 3σ (and the kernel scale σ/3) below the map's noise.
    /// Default 0.05.
    pub min_sigma_m: f64,
    /// Ceiling of the adaptive σ (m). Default 1.0.
    pub max_sigma_m: f64,
    /// A registration whose inliers are fewer than this fraction of the scan's line-like
    /// points is not trusted: the motion guess is used instead. Default 0.25.
    pub min_inlier_ratio: f64,
    /// Heading search before ICP: the prediction's heading is replaced by the best of a
    /// correlative search ([`crate::correlative_match`]) of the scan against the local map's
    /// likelihood grid over `±heading_search_rad` (and `±heading_search_linear_m` in x and y,
    /// whose best translation is not kept: along a corridor it would be noise, and ICP
    /// solves the translation it can see). Wheel odometry turning in place is off by several
    /// degrees (ACES: 5° in 0.4 s), which at 10 m is farther than ICP's correspondence
    /// distance, and ICP then settles on a wrong heading. 0 switches the search off.
    /// Default 0.2 (11.5°).
    pub heading_search_rad: f64,
    /// The heading search's step (rad). Default 0.01.
    pub heading_search_step_rad: f64,
    /// The heading search's translation half-width (m). Default 0.2.
    pub heading_search_linear_m: f64,
    /// Cell side of the local map's likelihood grid (m). Default 0.1 (0.05 cost Intel a quarter
    /// of its speed for 0.001 m on ACES's short relations).
    pub heading_search_resolution_m: f64,
    /// The likelihood grid's Gaussian σ (m). Default 0.1 (1° beams are 9 cm apart at 5 m).
    pub heading_search_sigma_m: f64,
    /// Standard deviations `[x (m), y (m), θ (rad)]` of the wheel-odometry motion guess over
    /// one scan, as a prior of the registration ([`crate::PointToLineIcp::align_with_prior`]):
    /// along a direction the scan constrains only weakly (a corridor's axis) the pose is the
    /// blend of the scan and the guess instead of the weak constraint alone. Only with a
    /// motion guess (not the constant-velocity prediction); all zero switches it off.
    /// Default `[0.05, 0.05, 0.05]`.
    pub guess_prior_sigmas: [f64; 3],
    /// The ICP used against the local map. Its defaults differ from [`IcpConfig::default`] in
    /// two places, both because the local map is many noisy scans of the same walls: lines are
    /// anchored at their neighbourhood's mean ([`LineAnchor::Mean`]), which averages the map
    /// points' noise out of every residual, and fitted to 8 neighbours instead of 6 (a
    /// 0.4 m stretch of wall at the 0.05 m map voxel), which averages more of it. A
    /// `[odometry.icp]` table changes only the keys it gives.
    #[serde(deserialize_with = "odometry_icp")]
    pub icp: IcpConfig,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self {
            min_range_m: 0.1,
            max_range_m: 40.0,
            scan_voxel_m: 0.05,
            map_voxel_m: 0.05,
            local_map_keyframes: 20,
            keyframe_distance_m: 0.3,
            keyframe_angle_rad: 0.2,
            keyframe_interval_s: 10.0,
            initial_sigma_m: 0.3,
            min_motion_m: 0.05,
            model_range_m: 10.0,
            min_sigma_m: 0.05,
            max_sigma_m: 1.0,
            min_inlier_ratio: 0.25,
            heading_search_rad: 0.2,
            heading_search_step_rad: 0.01,
            heading_search_linear_m: 0.2,
            heading_search_resolution_m: 0.1,
            heading_search_sigma_m: 0.1,
            guess_prior_sigmas: [0.05, 0.05, 0.05],
            icp: IcpConfig {
                normal_neighbours: 8,
                line_anchor: LineAnchor::Mean,
                ..IcpConfig::default()
            },
        }
    }
}

impl OdometryConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), LidarError> {
        check("odometry.min_range_m", self.min_range_m, self.min_range_m >= 0.0, "non-negative")?;
        check(
            "odometry.max_range_m",
            self.max_range_m,
            self.max_range_m > self.min_range_m,
            "greater than min_range_m",
        )?;
        check(
            "odometry.scan_voxel_m",
            self.scan_voxel_m,
            self.scan_voxel_m >= 0.0,
            "non-negative",
        )?;
        check("odometry.map_voxel_m", self.map_voxel_m, self.map_voxel_m >= 0.0, "non-negative")?;
        check(
            "odometry.local_map_keyframes",
            self.local_map_keyframes as f64,
            self.local_map_keyframes >= 1,
            "at least 1",
        )?;
        check(
            "odometry.keyframe_distance_m",
            self.keyframe_distance_m,
            self.keyframe_distance_m > 0.0,
            "positive",
        )?;
        check(
            "odometry.keyframe_angle_rad",
            self.keyframe_angle_rad,
            self.keyframe_angle_rad > 0.0,
            "positive",
        )?;
        check(
            "odometry.keyframe_interval_s",
            self.keyframe_interval_s,
            self.keyframe_interval_s > 0.0,
            "positive",
        )?;
        check(
            "odometry.initial_sigma_m",
            self.initial_sigma_m,
            self.initial_sigma_m > 0.0,
            "positive",
        )?;
        check(
            "odometry.min_motion_m",
            self.min_motion_m,
            self.min_motion_m >= 0.0,
            "non-negative",
        )?;
        check(
            "odometry.model_range_m",
            self.model_range_m,
            self.model_range_m >= 0.0,
            "non-negative",
        )?;
        check("odometry.min_sigma_m", self.min_sigma_m, self.min_sigma_m > 0.0, "positive")?;
        check(
            "odometry.max_sigma_m",
            self.max_sigma_m,
            self.max_sigma_m >= self.min_sigma_m,
            "at least min_sigma_m",
        )?;
        check(
            "odometry.min_inlier_ratio",
            self.min_inlier_ratio,
            (0.0..=1.0).contains(&self.min_inlier_ratio),
            "in [0, 1]",
        )?;
        check(
            "odometry.heading_search_rad",
            self.heading_search_rad,
            (0.0..=std::f64::consts::PI).contains(&self.heading_search_rad),
            "in [0, π]",
        )?;
        check(
            "odometry.heading_search_step_rad",
            self.heading_search_step_rad,
            self.heading_search_step_rad > 0.0,
            "positive",
        )?;
        check(
            "odometry.heading_search_linear_m",
            self.heading_search_linear_m,
            self.heading_search_linear_m >= 0.0,
            "non-negative",
        )?;
        check(
            "odometry.heading_search_resolution_m",
            self.heading_search_resolution_m,
            self.heading_search_resolution_m > 0.0,
            "positive",
        )?;
        check(
            "odometry.heading_search_sigma_m",
            self.heading_search_sigma_m,
            self.heading_search_sigma_m > 0.0,
            "positive",
        )?;
        let g = self.guess_prior_sigmas;
        let off = g.iter().all(|v| *v == 0.0);
        for v in g {
            check(
                "odometry.guess_prior_sigmas",
                v,
                off || v > 0.0,
                "all positive, or all zero (off)",
            )?;
        }
        self.icp.validate()
    }
}

/// Loop closure ([`crate::LoopDetector`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopClosureConfig {
    /// The most recent keyframes (before the query) are never candidates: they are the local
    /// map already. Default 40.
    pub skip_recent_keyframes: usize,
    /// Candidates are keyframes within this distance of the query's estimate (m), widened by
    /// `uncertainty_sigmas` standard deviations of the query's position when an uncertainty is
    /// given. Default 3.
    pub search_radius_m: f64,
    /// Standard deviations of the query's position added to the search radius. Default 3.
    pub uncertainty_sigmas: f64,
    /// The search radius never exceeds this (m). Default 10.
    pub max_search_radius_m: f64,
    /// At most this many candidates are verified per query, nearest first, no two anchored
    /// within `submap_keyframes` of each other. Default 3.
    pub max_candidates: usize,
    /// Keyframes on each side of a candidate that form its submap. Default 5.
    pub submap_keyframes: usize,
    /// A candidate within this many keyframes of a keyframe that one of the last this-many
    /// queries closed a loop to is not verified (see [`LoopDetector`](crate::LoopDetector)):
    /// bounds the verifications, each a correlative search, and the closures per revisit.
    /// 0 verifies every candidate. Default 3 (Intel's relations error 0.0133 m with 0, 0.0133
    /// with 3, 0.0137 with 5; ACES 0.0333, 0.0330, 0.0331 m; a third of the closures).
    pub recent_closure_keyframes: usize,
    /// A candidate whose closure's expected information gain `½ ln det(I + Σ Ω)` (nats; `Σ`
    /// the query's covariance relative to it, `Ω` a closure's information from
    /// `expected_closure_sigmas`) is below this is redundant and not verified (see
    /// [`LoopDetector`](crate::LoopDetector)). 0 verifies every candidate. Default 0.3 (with
    /// two closures per query it skips next to nothing on Intel, ACES or `sim:office:600`;
    /// 0.6 skips most of `sim:office:600`'s places and leaves Intel at 0.0137 m, 1.0 at
    /// 0.0138 m and ACES at 0.0347: the crate README's table).
    pub min_information_gain_nats: f64,
    /// A query verifies its candidates in turn (nearest first) until this many closures are
    /// accepted (see [`LoopDetector`](crate::LoopDetector)); 0 verifies them all. Default 2
    /// (`sim:office:600` verifies 3713 candidates instead of 4750; Intel 0.0134 m, ACES
    /// 0.0327; with 1, 2034 candidates, but ACES at `min_score` 0.6 ends 0.0356 m).
    pub max_closures_per_query: usize,
    /// Standard deviations `(x m, y m, θ rad)` of a verified closure, for the information
    /// gain. Default `[0.05, 0.05, 0.02]` (the pipeline's floor on a closure's covariance).
    pub expected_closure_sigmas: [f64; 3],
    /// Grid side of the submap's likelihood grid (m). Default 0.1 (the ICP refinement does the
    /// fine alignment; 0.05 made the search three times slower on ACES for fewer closures).
    pub grid_resolution_m: f64,
    /// Standard deviation of the likelihood grid's Gaussian around each submap point (m).
    /// Default 0.1.
    pub likelihood_sigma_m: f64,
    /// Half-width of the correlative search window in x and y around the prior (m), without
    /// an uncertainty or with a small one. Default 2 (set when the window followed the drift
    /// since the last closure with any place, which understates the drift relative to a place
    /// last seen minutes ago: with 1 m ACES missed a corridor revisit and ended 0.0549 m,
    /// with 2 m 0.0355 m; with the covariance relative to each candidate, 1 m still left ACES
    /// at 0.060 m, so the floor stays; Intel is 0.0133–0.0136 m either way).
    pub search_linear_m: f64,
    /// The window's half-width grows with the uncertainty (`k σ`) up to this (m). Default 4.
    pub max_search_linear_m: f64,
    /// Half-width of the correlative search window in heading (rad). Default 0.35 (20°).
    pub search_angular_rad: f64,
    /// Heading step of the correlative search (rad). Default 0.02.
    pub angular_step_rad: f64,
    /// The coarse level of the two-level search groups this many fine cells per side (rounded
    /// up to a power of two). Default 4.
    pub coarse_factor: usize,
    /// Grid side for downsampling the query scan (m). Default 0.05.
    pub query_voxel_m: f64,
    /// Query points farther than this from the sensor are not matched (m), and the submap is
    /// cropped to this plus the window around the prior: far returns are sparse, and the grid's
    /// area, the search's main cost, grows with the square of the reach. Default 20.
    pub match_range_m: f64,
    /// Correlative score (mean likelihood of the query points, in [0, 1]) a match needs.
    /// Default 0.7 (in the tests a right match scores 0.89 and a look-alike room sharing
    /// its outer walls 0.68; on ACES 0.75 verifies 49 closures and leaves 0.54 m of relations
    /// error, 0.7 verifies 195 and gives 0.038 m, with Intel unchanged at 0.0132 m).
    pub min_score: f64,
    /// Ambiguity test: the runner-up of the correlative search is its best pose whose
    /// translation is more than this from the best's (m). Default 0.5 (a peak of the
    /// likelihood grid is about `2 likelihood_sigma_m` wide, so farther is another peak).
    pub ambiguity_separation_m: f64,
    /// A match whose runner-up scores more than this fraction of the best score is ambiguous
    /// (a corridor's repeated doors, two look-alike rooms) and rejected, however well it scores;
    /// 1 switches the test off. Default 0.9 (on ACES, 0.95 still let through corridor closures
    /// a door spacing off, which the final graph leaves 0.9 m from their measurement; 0.9
    /// leaves none farther than 0.06 m).
    pub max_runner_up_ratio: f64,
    /// Correspondence distance of the ICP refinement (m). Default 0.3.
    pub refine_max_distance_m: f64,
    /// Robust-kernel scale of the ICP refinement (m). Default 0.05.
    pub refine_kernel_m: f64,
    /// The refinement's inliers over the query's points must reach this. Default 0.8
    /// (right match 1.0, look-alike 0.74 in the tests).
    pub min_inlier_ratio: f64,
    /// The refinement's inlier RMSE must stay below this (m). Default 0.05.
    pub max_rmse_m: f64,
    /// The refinement must not move the pose farther than this from the correlative match (m).
    /// Default 0.2.
    pub max_refine_shift_m: f64,
    /// The closure's information is the refinement's times this (ICP information is
    /// optimistic, its residuals being correlated). Default 0.1.
    pub information_scale: f64,
    /// The ICP of the refinement (normals of the submap). Its defaults differ from
    /// [`IcpConfig::default`] in the degeneracy test, `degeneracy_eigen_ratio` 0.01 (see the
    /// crate documentation, loop closure). A `[loop_closure.icp]` table changes only the keys it
    /// gives.
    #[serde(deserialize_with = "loop_closure_icp")]
    pub icp: IcpConfig,
}

impl Default for LoopClosureConfig {
    fn default() -> Self {
        Self {
            skip_recent_keyframes: 40,
            search_radius_m: 3.0,
            uncertainty_sigmas: 3.0,
            max_search_radius_m: 10.0,
            max_candidates: 3,
            submap_keyframes: 5,
            recent_closure_keyframes: 3,
            min_information_gain_nats: 0.3,
            max_closures_per_query: 2,
            expected_closure_sigmas: [0.05, 0.05, 0.02],
            grid_resolution_m: 0.1,
            likelihood_sigma_m: 0.1,
            search_linear_m: 2.0,
            max_search_linear_m: 4.0,
            search_angular_rad: 0.35,
            angular_step_rad: 0.02,
            coarse_factor: 4,
            query_voxel_m: 0.05,
            match_range_m: 20.0,
            min_score: 0.7,
            ambiguity_separation_m: 0.5,
            max_runner_up_ratio: 0.9,
            refine_max_distance_m: 0.3,
            refine_kernel_m: 0.05,
            min_inlier_ratio: 0.8,
            max_rmse_m: 0.05,
            max_refine_shift_m: 0.2,
            information_scale: 0.1,
            icp: IcpConfig { degeneracy_eigen_ratio: 0.01, ..IcpConfig::default() },
        }
    }
}

impl LoopClosureConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), LidarError> {
        check(
            "loop_closure.search_radius_m",
            self.search_radius_m,
            self.search_radius_m >= 0.0,
            "non-negative",
        )?;
        check(
            "loop_closure.uncertainty_sigmas",
            self.uncertainty_sigmas,
            self.uncertainty_sigmas >= 0.0,
            "non-negative",
        )?;
        check(
            "loop_closure.max_search_radius_m",
            self.max_search_radius_m,
            self.max_search_radius_m >= self.search_radius_m,
            "at least search_radius_m",
        )?;
        check(
            "loop_closure.max_candidates",
            self.max_candidates as f64,
            self.max_candidates >= 1,
            "at least 1",
        )?;
        check(
            "loop_closure.min_information_gain_nats",
            self.min_information_gain_nats,
            self.min_information_gain_nats >= 0.0,
            "non-negative",
        )?;
        for (i, s) in self.expected_closure_sigmas.iter().enumerate() {
            check(
                [
                    "loop_closure.expected_closure_sigmas[0]",
                    "loop_closure.expected_closure_sigmas[1]",
                    "loop_closure.expected_closure_sigmas[2]",
                ][i],
                *s,
                *s > 0.0,
                "positive",
            )?;
        }
        check(
            "loop_closure.grid_resolution_m",
            self.grid_resolution_m,
            self.grid_resolution_m > 0.0,
            "positive",
        )?;
        check(
            "loop_closure.likelihood_sigma_m",
            self.likelihood_sigma_m,
            self.likelihood_sigma_m > 0.0,
            "positive",
        )?;
        check(
            "loop_closure.search_linear_m",
            self.search_linear_m,
            self.search_linear_m >= 0.0 && self.search_linear_m / self.grid_resolution_m <= 2000.0,
            "non-negative and at most 2000 grid cells",
        )?;
        check(
            "loop_closure.search_angular_rad",
            self.search_angular_rad,
            (0.0..=std::f64::consts::PI).contains(&self.search_angular_rad),
            "in [0, π]",
        )?;
        check(
            "loop_closure.angular_step_rad",
            self.angular_step_rad,
            self.angular_step_rad > 1e-4,
            "above 1e-4",
        )?;
        check(
            "loop_closure.coarse_factor",
            self.coarse_factor as f64,
            (1..=64).contains(&self.coarse_factor),
            "in 1..=64",
        )?;
        check(
            "loop_closure.query_voxel_m",
            self.query_voxel_m,
            self.query_voxel_m >= 0.0,
            "non-negative",
        )?;
        check(
            "loop_closure.min_score",
            self.min_score,
            (0.0..=1.0).contains(&self.min_score),
            "in [0, 1]",
        )?;
        check(
            "loop_closure.ambiguity_separation_m",
            self.ambiguity_separation_m,
            self.ambiguity_separation_m > 0.0,
            "positive",
        )?;
        check(
            "loop_closure.max_runner_up_ratio",
            self.max_runner_up_ratio,
            self.max_runner_up_ratio > 0.0 && self.max_runner_up_ratio <= 1.0,
            "in (0, 1]",
        )?;
        check(
            "loop_closure.refine_max_distance_m",
            self.refine_max_distance_m,
            self.refine_max_distance_m > 0.0,
            "positive",
        )?;
        check(
            "loop_closure.refine_kernel_m",
            self.refine_kernel_m,
            self.refine_kernel_m > 0.0,
            "positive",
        )?;
        check(
            "loop_closure.min_inlier_ratio",
            self.min_inlier_ratio,
            (0.0..=1.0).contains(&self.min_inlier_ratio),
            "in [0, 1]",
        )?;
        check("loop_closure.max_rmse_m", self.max_rmse_m, self.max_rmse_m > 0.0, "positive")?;
        check(
            "loop_closure.max_refine_shift_m",
            self.max_refine_shift_m,
            self.max_refine_shift_m > 0.0,
            "positive",
        )?;
        check(
            "loop_closure.information_scale",
            self.information_scale,
            self.information_scale > 0.0,
            "positive",
        )?;
        self.icp.validate()
    }
}

/// A `[….icp]` table as written: the keys it gives replace those of the ICP defaults of the
/// table's context ([`OdometryConfig::default`]'s or [`LoopClosureConfig::default`]'s `icp`, which
/// differ from [`IcpConfig::default`]), so that setting one key keeps the others at the
/// context's defaults instead of resetting them to the generic ones.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IcpOverrides {
    max_iterations: Option<usize>,
    convergence_translation_m: Option<f64>,
    convergence_rotation_rad: Option<f64>,
    min_correspondences: Option<usize>,
    normal_neighbours: Option<usize>,
    normal_radius_m: Option<f64>,
    max_line_eigen_ratio: Option<f64>,
    max_correspondence_distance_m: Option<f64>,
    kernel_scale_m: Option<f64>,
    degeneracy_eigen_ratio: Option<f64>,
    min_residual_sigma_m: Option<f64>,
    line_anchor: Option<LineAnchor>,
}

impl IcpOverrides {
    fn apply(self, mut base: IcpConfig) -> IcpConfig {
        if let Some(v) = self.max_iterations {
            base.max_iterations = v;
        }
        if let Some(v) = self.convergence_translation_m {
            base.convergence_translation_m = v;
        }
        if let Some(v) = self.convergence_rotation_rad {
            base.convergence_rotation_rad = v;
        }
        if let Some(v) = self.min_correspondences {
            base.min_correspondences = v;
        }
        if let Some(v) = self.normal_neighbours {
            base.normal_neighbours = v;
        }
        if let Some(v) = self.normal_radius_m {
            base.normal_radius_m = v;
        }
        if let Some(v) = self.max_line_eigen_ratio {
            base.max_line_eigen_ratio = v;
        }
        if let Some(v) = self.max_correspondence_distance_m {
            base.max_correspondence_distance_m = v;
        }
        if let Some(v) = self.kernel_scale_m {
            base.kernel_scale_m = v;
        }
        if let Some(v) = self.degeneracy_eigen_ratio {
            base.degeneracy_eigen_ratio = v;
        }
        if let Some(v) = self.min_residual_sigma_m {
            base.min_residual_sigma_m = v;
        }
        if let Some(v) = self.line_anchor {
            base.line_anchor = v;
        }
        base
    }
}

/// `[odometry.icp]`: the keys given, over the odometry's ICP defaults.
fn odometry_icp<'de, D: Deserializer<'de>>(d: D) -> Result<IcpConfig, D::Error> {
    IcpOverrides::deserialize(d).map(|o| o.apply(OdometryConfig::default().icp))
}

/// `[loop_closure.icp]`: the keys given, over the loop closer's ICP defaults.
fn loop_closure_icp<'de, D: Deserializer<'de>>(d: D) -> Result<IcpConfig, D::Error> {
    IcpOverrides::deserialize(d).map(|o| o.apply(LoopClosureConfig::default().icp))
}

/// Both stages' configuration, as one file section.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarConfig {
    /// The front end.
    pub odometry: OdometryConfig,
    /// Loop closure.
    pub loop_closure: LoopClosureConfig,
}

impl LidarConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), LidarError> {
        self.odometry.validate()?;
        self.loop_closure.validate()
    }
}
