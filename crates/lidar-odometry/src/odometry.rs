//! The laser-odometry front end: scan-to-local-map registration with KISS-ICP's adaptive
//! threshold, keyframes, and a local map of recent keyframes.

use std::collections::VecDeque;

use nalgebra::Point2;
use slam_core::stages::OdometryUpdate;
use slam_core::{LaserOdometry, LieGroup, Se2, Timestamp};

use crate::config::OdometryConfig;
use crate::correlative::{LikelihoodGrid, SearchWindow, correlative_match};
use crate::error::{LidarError, check_finite};
use crate::grid::voxel_downsample;
use crate::icp::{IcpOutcome, LineMap, PointToLineIcp};

/// A keyframe of the local map.
#[derive(Clone, Debug, PartialEq)]
pub struct Keyframe {
    /// Its scan's stamp.
    pub stamp: Timestamp,
    /// Its pose in the odometry's world frame.
    pub world_from_sensor: Se2,
    /// Its points (range-filtered, downsampled), sensor frame.
    pub points: Vec<Point2<f64>>,
}

/// KISS-ICP's model error of a deviation `Δ = prediction⁻¹ · estimate`:
/// `‖t_Δ‖ + 2 r sin(|θ_Δ|/2)`, the largest displacement `Δ` causes at range `r`.
pub fn model_error_m(deviation: &Se2, range_m: f64) -> f64 {
    deviation.translation().norm() + 2.0 * range_m * (0.5 * deviation.angle_rad().abs()).sin()
}

/// KISS-ICP's adaptive threshold (Vizzo et al. 2023, §III-C): `σ = √(Σ eₖ² / N)` over the model
/// errors `eₖ` of the scans that moved at least `min_motion_m`, `initial_sigma_m` before the
/// first one, clamped to `[min_sigma_m, max_sigma_m]`. Correspondences are searched within
/// `3σ` and the robust kernel's scale is `σ/3`.
#[derive(Clone, Debug, PartialEq)]
pub struct AdaptiveThreshold {
    sse: f64,
    samples: usize,
    initial_m: f64,
    min_m: f64,
    max_m: f64,
}

impl AdaptiveThreshold {
    /// A threshold with no samples yet.
    pub fn new(initial_m: f64, min_m: f64, max_m: f64) -> Self {
        Self { sse: 0.0, samples: 0, initial_m, min_m, max_m }
    }
    /// Adds one model error (m).
    pub fn add(&mut self, model_error_m: f64) {
        self.sse += model_error_m * model_error_m;
        self.samples += 1;
    }
    /// The current σ (m).
    pub fn sigma_m(&self) -> f64 {
        let s = if self.samples == 0 {
            self.initial_m
        } else {
            (self.sse / self.samples as f64).sqrt()
        };
        s.clamp(self.min_m, self.max_m)
    }
}

/// The front end ([`LaserOdometry`] for 2-D scans).
///
/// Each scan is range-filtered and voxel-downsampled, predicted with the motion guess (or a
/// constant velocity: the last relative motion, scaled to the new interval), registered against
/// the local map (the union of the last `local_map_keyframes` keyframes, in the odometry's world
/// frame, voxel-downsampled, as a [`LineMap`]) with correspondences within `3σ`, and becomes a
/// keyframe when it is `keyframe_distance_m`, `keyframe_angle_rad` or `keyframe_interval_s`
/// from the last one. The map is built in the world frame of its last rebuild (at each new
/// keyframe); a [`LaserOdometry::correct`] moves the world frame, and with it the keyframes,
/// and is applied to the map as a frame change (`world_from_map`), not by rebuilding it: a
/// back end that corrects after every keyframe costs no second rebuild. A registration that fails or keeps too few inliers is tried once more
/// with the widest threshold (`3 max_sigma_m`), then falls back to the prediction; a degenerate one is kept (its degenerate directions keep the prediction) and
/// reported through `fallback_reason`.
#[derive(Debug)]
pub struct LidarOdometry {
    config: OdometryConfig,
    icp: PointToLineIcp,
    keyframes: VecDeque<Keyframe>,
    /// In the frame `map` (the world frame of the last rebuild).
    map: Option<LineMap>,
    /// The local map's likelihood grid for the heading search (when it is on), frame `map`.
    grid: Option<LikelihoodGrid>,
    /// The corrections since the last rebuild.
    world_from_map: Se2,
    threshold: AdaptiveThreshold,
    last: Option<(Timestamp, Se2)>,
    prev: Option<(Timestamp, Se2)>,
    last_outcome: Option<IcpOutcome>,
}

impl LidarOdometry {
    /// A front end with the given configuration (checked).
    pub fn new(config: OdometryConfig) -> Result<Self, LidarError> {
        config.validate()?;
        let icp = PointToLineIcp::new(config.icp.clone())?;
        let threshold =
            AdaptiveThreshold::new(config.initial_sigma_m, config.min_sigma_m, config.max_sigma_m);
        Ok(Self {
            config,
            icp,
            keyframes: VecDeque::new(),
            map: None,
            grid: None,
            world_from_map: Se2::identity(),
            threshold,
            last: None,
            prev: None,
            last_outcome: None,
        })
    }
    /// The configuration.
    pub fn config(&self) -> &OdometryConfig {
        &self.config
    }
    /// The pose of the last scan, if any.
    pub fn pose(&self) -> Option<Se2> {
        self.last.map(|(_, p)| p)
    }
    /// The adaptive σ the next scan will use (m).
    pub fn sigma_m(&self) -> f64 {
        self.threshold.sigma_m()
    }
    /// The keyframes of the local map, oldest first.
    pub fn keyframes(&self) -> impl Iterator<Item = &Keyframe> {
        self.keyframes.iter()
    }
    /// The local map's points with a normal (world frame).
    pub fn local_map(&self) -> Vec<Point2<f64>> {
        let points = self.map.as_ref().map_or(&[][..], |m| m.points());
        points.iter().map(|p| self.world_from_map.transform_point(p)).collect()
    }
    /// The full ICP outcome of the last registration (degenerate directions, eigenvalue
    /// ratio), if the last scan was registered.
    pub fn last_outcome(&self) -> Option<&IcpOutcome> {
        self.last_outcome.as_ref()
    }
    /// The range filter and downsampling applied to every scan (sensor frame).
    pub fn preprocess(&self, points: &[Point2<f64>]) -> Vec<Point2<f64>> {
        let (r0, r1) = (self.config.min_range_m, self.config.max_range_m);
        let kept: Vec<_> = points
            .iter()
            .filter(|p| {
                let r = p.coords.norm();
                r >= r0 && r <= r1
            })
            .copied()
            .collect();
        voxel_downsample(&kept, self.config.scan_voxel_m)
    }

    fn rebuild_map(&mut self) -> Result<(), LidarError> {
        let mut pts = Vec::new();
        for kf in self.keyframes.iter().rev() {
            pts.extend(kf.points.iter().map(|p| kf.world_from_sensor.transform_point(p)));
        }
        let pts = voxel_downsample(&pts, self.config.map_voxel_m);
        self.world_from_map = Se2::identity();
        let c = &self.config;
        self.grid = (c.heading_search_rad > 0.0).then(|| {
            LikelihoodGrid::new(
                &pts,
                c.heading_search_resolution_m,
                c.heading_search_sigma_m,
                c.heading_search_linear_m,
            )
        });
        self.map = Some(LineMap::new(&pts, &self.config.icp)?);
        Ok(())
    }

    fn add_keyframe(
        &mut self,
        stamp: Timestamp,
        pose: Se2,
        points: Vec<Point2<f64>>,
    ) -> Result<(), LidarError> {
        self.keyframes.push_back(Keyframe { stamp, world_from_sensor: pose, points });
        while self.keyframes.len() > self.config.local_map_keyframes {
            self.keyframes.pop_front();
        }
        self.rebuild_map()
    }

    fn is_keyframe(&self, stamp: Timestamp, pose: &Se2) -> bool {
        let Some(kf) = self.keyframes.back() else { return true };
        let d = kf.world_from_sensor.inverse().compose(pose);
        d.translation().norm() >= self.config.keyframe_distance_m
            || d.angle_rad().abs() >= self.config.keyframe_angle_rad
            || stamp.seconds_since(kf.stamp) >= self.config.keyframe_interval_s
    }

    /// The prediction with its heading from the correlative heading search (see
    /// [`OdometryConfig::heading_search_rad`]); `None` when the search is off or finds
    /// nothing.
    fn search_heading(&self, scan: &[Point2<f64>], prediction: &Se2) -> Option<Se2> {
        let c = &self.config;
        let grid = self.grid.as_ref()?;
        let query = voxel_downsample(scan, c.heading_search_resolution_m);
        let window = SearchWindow {
            linear_m: c.heading_search_linear_m,
            angular_rad: c.heading_search_rad,
            angular_step_rad: c.heading_search_step_rad,
            coarse_factor: 4,
        };
        correlative_match(grid, &query, prediction, &window)
            .map(|found| Se2::from_parts(*found.pose.rotation(), *prediction.translation()))
    }

    /// The corrections applied since the map was last built: the map's points are
    /// `world_from_map⁻¹` of where they are in the world.
    pub fn world_from_map(&self) -> Se2 {
        self.world_from_map
    }

    /// The constant-velocity prediction of `previous_sensor_from_sensor` at `stamp`.
    fn constant_velocity(&self, stamp: Timestamp) -> Se2 {
        let (Some((t1, p1)), Some((t0, p0))) = (self.last, self.prev) else {
            return Se2::identity();
        };
        let dt_prev = t1.seconds_since(t0);
        let dt = stamp.seconds_since(t1);
        if dt_prev <= 0.0 {
            return Se2::identity();
        }
        Se2::exp(&(p0.inverse().compose(&p1).log() * (dt / dt_prev)))
    }
}

/// The same pose rebuilt from `(x, y, θ)`, its rotation exactly unit-norm again (compositions
/// do not renormalise it).
fn renormalised(p: &Se2) -> Se2 {
    let v = p.to_xytheta();
    Se2::new(v.x, v.y, v.z)
}

impl LaserOdometry for LidarOdometry {
    type Error = LidarError;
    type Point = Point2<f64>;
    type Pose = Se2;

    fn process(
        &mut self,
        stamp: Timestamp,
        points: &[Point2<f64>],
        motion_guess: Option<&Se2>,
    ) -> Result<OdometryUpdate<Se2>, LidarError> {
        check_finite("scan", points)?;
        if let Some(g) = motion_guess
            && !g.to_xytheta().iter().all(|v| v.is_finite())
        {
            return Err(LidarError::NonFinite { what: "motion guess" });
        }
        if let Some((prev, _)) = self.last
            && stamp < prev
        {
            return Err(LidarError::NonMonotonicStamp { prev, got: stamp });
        }
        let scan = self.preprocess(points);
        let Some((_, last_pose)) = self.last else {
            let pose = Se2::identity();
            self.add_keyframe(stamp, pose, scan)?;
            self.last = Some((stamp, pose));
            return Ok(OdometryUpdate {
                world_from_sensor: pose,
                registration: None,
                fallback_reason: None,
                keyframe: true,
            });
        };
        let delta = motion_guess.copied().unwrap_or_else(|| self.constant_velocity(stamp));
        // registration in the map's frame, the result brought back to the world
        let world_from_map = self.world_from_map;
        let moved = world_from_map != Se2::identity();
        let to_world = |p: &Se2| if moved { renormalised(&world_from_map.compose(p)) } else { *p };
        let last_pose =
            if moved { world_from_map.inverse().compose(&last_pose) } else { last_pose };
        let prediction = last_pose.compose(&delta);
        let searched = self.search_heading(&scan, &prediction);
        let sigma = self.threshold.sigma_m();
        let min_ratio = self.config.min_inlier_ratio;
        let ratio_of = |o: &IcpOutcome| o.registration.inliers as f64 / o.source_used.max(1) as f64;
        let prior = (motion_guess.is_some()
            && self.config.guess_prior_sigmas.iter().any(|v| *v > 0.0))
        .then_some(self.config.guess_prior_sigmas);
        let align = |map: &LineMap, start: &Se2, s: f64| {
            self.icp.align_with_prior(&scan, map, start, 3.0 * s, s / 3.0, prior)
        };
        let outcome = match &self.map {
            Some(map) => {
                let mut first = align(map, &prediction, sigma);
                // A second start at the searched heading when it disagrees with the
                // prediction; the registration that keeps more inliers wins (the prediction's
                // on a tie).
                if let Some(start) = searched
                    && (start.angle_rad() - prediction.angle_rad()).abs()
                        > 1.5 * self.config.heading_search_step_rad
                {
                    let second = align(map, &start, sigma);
                    let inliers = |r: &Result<IcpOutcome, LidarError>| {
                        r.as_ref().map_or(0, |o| o.registration.inliers)
                    };
                    if inliers(&second) > inliers(&first) {
                        first = second;
                    }
                }
                let weak = first.as_ref().map_or(true, |o| ratio_of(o) < min_ratio);
                // The prediction was worse than the statistics said (a sudden turn): once more
                // with the widest threshold, from the same prediction.
                let wide = self.config.max_sigma_m;
                if weak && wide > sigma { align(map, &prediction, wide) } else { first }
            }
            None => Err(LidarError::TooFewPoints { what: "local map", got: 0, need: 1 }),
        };
        let (pose, registration, fallback_reason) = match outcome {
            Ok(out) => {
                let ratio = ratio_of(&out);
                if ratio < min_ratio {
                    let reason = format!(
                        "too few inliers: {} of {} line-like points (ratio {ratio:.2} below {}); kept the prediction",
                        out.registration.inliers, out.source_used, self.config.min_inlier_ratio
                    );
                    self.last_outcome = None;
                    (to_world(&prediction), None, Some(reason))
                } else {
                    let reason = (!out.degenerate_directions.is_empty()).then(|| {
                        let dirs: Vec<String> = out
                            .degenerate_directions
                            .iter()
                            .map(|d| format!("[{:.2}, {:.2}, {:.2}]", d.x, d.y, d.z))
                            .collect();
                        format!(
                            "degenerate geometry: the prediction was kept along {} (eigenvalue ratio {:.1e})",
                            dirs.join(", "),
                            out.eigen_ratio
                        )
                    });
                    let pose = out.registration.target_from_source;
                    let motion = model_error_m(
                        &last_pose.inverse().compose(&pose),
                        self.config.model_range_m,
                    );
                    if motion >= self.config.min_motion_m {
                        let dev = prediction.inverse().compose(&pose);
                        self.threshold.add(model_error_m(&dev, self.config.model_range_m));
                    }
                    let mut out = out;
                    out.registration.target_from_source = to_world(&pose);
                    let reg = out.registration.clone();
                    let pose = reg.target_from_source;
                    self.last_outcome = Some(out);
                    (pose, Some(reg), reason)
                }
            }
            Err(e) => {
                self.last_outcome = None;
                (
                    to_world(&prediction),
                    None,
                    Some(format!("registration failed: {e}; kept the prediction")),
                )
            }
        };
        let keyframe = self.is_keyframe(stamp, &pose);
        if keyframe {
            self.add_keyframe(stamp, pose, scan)?;
        }
        self.prev = self.last;
        self.last = Some((stamp, pose));
        Ok(OdometryUpdate { world_from_sensor: pose, registration, fallback_reason, keyframe })
    }

    fn correct(&mut self, corrected_from_world: &Se2) {
        let c = *corrected_from_world;
        for kf in &mut self.keyframes {
            kf.world_from_sensor = c.compose(&kf.world_from_sensor);
        }
        self.last = self.last.map(|(t, p)| (t, c.compose(&p)));
        self.prev = self.prev.map(|(t, p)| (t, c.compose(&p)));
        self.world_from_map = renormalised(&c.compose(&self.world_from_map));
    }
}
