//! The Gaussian-mixture CBMeMBer filter (theory.md §C.2–§C.6; Vo, Vo & Cantoni 2009, §IV).
//!
//! Each Bernoulli `(r, p)` carries a label and a Gaussian mixture `p = Σ_j w_j N(m_j, P_j)`.
//! State-dependent `p_S` and `p_D` are evaluated at each component mean (theory.md §C.4).
//! Step `k`:
//! * **predict** (eq. (7)-(8), §C.2): `r_P = r Σ_j w_j p_S(m_j)`, weights `∝ w_j p_S(m_j)`,
//!   each component through the motion model (Kalman/extended or unscented), then the birth
//!   Bernoullis appended with fresh labels;
//! * **update** (eq. (13)-(22), §C.3-§C.4): with `ρ_i = Σ_j w_ij p_D(m_ij)`,
//!   legacy `r_L = r (1 − ρ)/(1 − r ρ)`, weights `∝ w (1 − p_D)`; for every gated measurement
//!   `z`, one updated Bernoulli with
//!   `r_U(z) = Σ_i r_i(1 − r_i)/(1 − r_i ρ_i)² ⟨p_i, ψ_z⟩ / (κ(z) + Σ_i r_i/(1 − r_i ρ_i) ⟨p_i, ψ_z⟩)`
//!   and density `∝ Σ_i r_i/(1 − r_i) p_i ψ_z` (Kalman-updated components of every track);
//! * **management** (§C.5): drop `r ≤ 10⁻³`, prune/merge/cap each mixture, cap the number of
//!   Bernoullis (largest `r`), clip `r` to `[10⁻³, 0.999]`; optionally
//!   ([`GmConfig::pool_legacy`], not in the paper) a legacy Bernoulli's existence is pooled into
//!   the updated Bernoulli that took its label;
//! * **labels** (theory.md §D.4 item 3; module `labels`): a legacy Bernoulli keeps its label;
//!   the updated ones take the labels of their origins, one-to-one, by the most likely
//!   assignment to the predicted Bernoullis in whose gate their measurements fell (one whose
//!   measurement is left without a candidate is shadowed); of a legacy and an updated
//!   Bernoulli sharing a label the updated one keeps it (theory.md says "the larger r", but
//!   `r_U(z)` hardly depends on how well `z` fits) and the other gets a fresh label and is
//!   marked as shadowed, so a label follows one object over time.

use nalgebra::{SMatrix, SVector};
use slam_core::stages::TrackEstimate;
use slam_core::{MultiTargetFilter, Timestamp};

use crate::cardinality::{Extraction, cardinality_distribution, extract};
use crate::error::CbmemberError;
use crate::gaussian::{Gaussian, MixtureReduction, chi2_quantile, reduce, symmetrise};
use crate::model::{
    AssociatedMeasurement, BirthModel, ClutterIntensity, DetectionProbability, MeasurementModel,
    ModelSet, MotionModel, SurvivalProbability,
};
use crate::unscented::{UnscentedParams, sigma_points};

/// How each Gaussian component is predicted and updated.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum GaussianUpdate {
    /// The Kalman filter with the models' Jacobians at each component mean: exact for linear
    /// models (`LinearMotion`, `LinearMeasurement`), the extended Kalman filter otherwise. The
    /// default.
    #[default]
    Kalman,
    /// The unscented transform for the prediction and for `(ẑ, S, P_xz)`.
    Unscented(UnscentedParams),
}

/// Settings of the Gaussian-mixture CBMeMBer; the defaults are the toolbox's (theory.md §C.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GmConfig {
    /// Lower existence clip (default `1e-3`).
    pub existence_min: f64,
    /// Upper existence clip (default `0.999`, avoids the `1/(1 − r)` blow-up).
    pub existence_max: f64,
    /// Bernoullis with `r ≤` this are dropped (default `1e-3`).
    pub prune_existence: f64,
    /// At most this many Bernoullis are kept, the largest `r` (default 100).
    pub max_tracks: usize,
    /// Prune/merge/cap of each Bernoulli's mixture (defaults 1e-5, 4, 100).
    pub reduction: MixtureReduction,
    /// Keep a measurement only if it falls in the `χ²_{n_z}(probability)` gate of some
    /// component (default `Some(0.999)`); `None` keeps every measurement.
    pub gate_probability: Option<f64>,
    /// Kalman/extended or unscented.
    pub update: GaussianUpdate,
    /// The state-extraction rule (default: MAP cardinality, then the most likely Bernoullis).
    pub extraction: Extraction,
    /// Of the Bernoullis the rule selects, report only one per origin: drop those whose label
    /// was taken by a more likely Bernoulli of the same predicted track this step
    /// ([`GmBernoulli::shadowed_by`]; theory.md §D.4 item 3, "keep the larger r"). The
    /// toolbox has no labels and reports them all (`false`).
    pub one_per_origin: bool,
    /// Pool a legacy Bernoulli's existence into the measurement-updated Bernoulli that kept its
    /// label, keeping the updated density (default `false`, the published filter). Not in Vo,
    /// Vo & Cantoni: the legacy (missed-detection) and the detection Bernoulli of one predicted
    /// track are mutually exclusive hypotheses about one object, which the multi-Bernoulli
    /// treats as independent. At `p_D = 0.98` the split `r_L = r(1 − p_D)/(1 − r p_D)` (0.39 at
    /// `r = 0.97`) means a single missed detection drops both to a few percent; pooled, the
    /// track's `r` stays near `existence_max` and one miss leaves `r_L ≈ 0.64`. The legacy's
    /// predicted density is dropped: the exact Bernoulli-filter weight of the miss hypothesis,
    /// `∝ (1 − p_D) κ(z)` against `p_D ⟨p, g_z⟩`, is negligible when a measurement fits. Only
    /// legacy Bernoullis are pooled; updated Bernoullis sharing a label (clutter in the gate,
    /// crossing targets) stay separate, since pooling those absorbs new targets into old ones.
    pub pool_legacy: bool,
}

impl Default for GmConfig {
    fn default() -> Self {
        Self {
            existence_min: 1e-3,
            existence_max: 0.999,
            prune_existence: 1e-3,
            max_tracks: 100,
            reduction: MixtureReduction::default(),
            gate_probability: Some(0.999),
            update: GaussianUpdate::Kalman,
            extraction: Extraction::MapCardinality,
            one_per_origin: true,
            pool_legacy: false,
        }
    }
}

impl GmConfig {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), CbmemberError> {
        let bad = |what, value: f64, expected| CbmemberError::InvalidConfig {
            what,
            value: value.to_string(),
            expected,
        };
        if !(self.existence_min > 0.0 && self.existence_min < self.existence_max) {
            return Err(bad("existence_min", self.existence_min, "in (0, existence_max)"));
        }
        if self.existence_max.is_nan() || self.existence_max >= 1.0 {
            return Err(bad("existence_max", self.existence_max, "below 1"));
        }
        if !(self.prune_existence >= 0.0 && self.prune_existence < 1.0) {
            return Err(bad("prune_existence", self.prune_existence, "in [0, 1)"));
        }
        if self.max_tracks == 0 {
            return Err(bad("max_tracks", 0.0, "at least 1"));
        }
        if !(self.reduction.prune_weight >= 0.0 && self.reduction.prune_weight < 1.0) {
            return Err(bad("reduction.prune_weight", self.reduction.prune_weight, "in [0, 1)"));
        }
        if !(self.reduction.merge_threshold >= 0.0 && self.reduction.merge_threshold.is_finite()) {
            return Err(bad(
                "reduction.merge_threshold",
                self.reduction.merge_threshold,
                "finite and ≥ 0",
            ));
        }
        if self.reduction.max_components == 0 {
            return Err(bad("reduction.max_components", 0.0, "at least 1"));
        }
        if let Some(p) = self.gate_probability
            && !(p > 0.0 && p < 1.0)
        {
            return Err(bad("gate_probability", p, "in (0, 1)"));
        }
        if let Extraction::ExistenceAbove(t) = self.extraction
            && !(0.0..1.0).contains(&t)
        {
            return Err(bad("extraction threshold", t, "in [0, 1)"));
        }
        Ok(())
    }
}

/// One labelled Bernoulli with a Gaussian-mixture density.
#[derive(Clone, Debug, PartialEq)]
pub struct GmBernoulli<const NX: usize> {
    /// Label, stable over time for the same object.
    pub label: u64,
    /// Existence probability `r`.
    pub existence: f64,
    /// Density, weights summing to 1, heaviest first after each step.
    pub mixture: Vec<Gaussian<NX>>,
    /// After an update: the label of a more likely Bernoulli of the same origin (the one that
    /// kept the shared label), `None` if this one kept its label.
    pub shadowed_by: Option<u64>,
    /// After an update: for a measurement-updated Bernoulli, the unnormalised weight
    /// `Σ_j r/(1 − r) w_j p_D q_j(z)` its origin track contributed; 0 for a legacy one.
    pub association_weight: f64,
}

impl<const NX: usize> GmBernoulli<NX> {
    /// The mean of the heaviest component (the toolbox's estimate).
    pub fn estimate(&self) -> SVector<f64, NX> {
        self.mixture
            .iter()
            .reduce(|a, b| if b.weight > a.weight { b } else { a })
            .map_or_else(SVector::zeros, |g| g.mean)
    }
}

/// A predicted component, ready for the update.
struct Prepared<const NX: usize, const NZ: usize> {
    track: usize,
    weight: f64,
    p_d: f64,
    z_hat: SVector<f64, NZ>,
    s_inv: SMatrix<f64, NZ, NZ>,
    /// `−½ log det(2π S)`.
    log_norm: f64,
    gain: SMatrix<f64, NX, NZ>,
    mean: SVector<f64, NX>,
    cov_updated: SMatrix<f64, NX, NX>,
}

/// The Gaussian-mixture CBMeMBer filter over the models `M` (module docs).
#[derive(Clone, Debug)]
pub struct GmCbmember<const NX: usize, const NZ: usize, M> {
    models: M,
    config: GmConfig,
    gate: f64,
    tracks: Vec<GmBernoulli<NX>>,
    next_label: u64,
    time: Timestamp,
    previous: Vec<AssociatedMeasurement<NZ>>,
}

fn probability(what: &'static str, p: f64) -> Result<f64, CbmemberError> {
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(CbmemberError::InvalidProbability { what, value: p })
    }
}

impl<const NX: usize, const NZ: usize, M: ModelSet<NX, NZ>> GmCbmember<NX, NZ, M> {
    /// A filter with no Bernoulli, at time `start`.
    pub fn new(models: M, config: GmConfig, start: Timestamp) -> Result<Self, CbmemberError> {
        config.validate()?;
        let gate = config.gate_probability.map_or(f64::INFINITY, |p| chi2_quantile(p, NZ));
        Ok(Self {
            models,
            config,
            gate,
            tracks: Vec::new(),
            next_label: 0,
            time: start,
            previous: Vec::new(),
        })
    }

    /// The Bernoullis (after the last step).
    pub fn tracks(&self) -> &[GmBernoulli<NX>] {
        &self.tracks
    }

    /// The models.
    pub fn models(&self) -> &M {
        &self.models
    }

    /// The settings.
    pub fn config(&self) -> &GmConfig {
        &self.config
    }

    /// The filter's time.
    pub fn time(&self) -> Timestamp {
        self.time
    }

    /// The cardinality distribution `ρ(n)`, `n = 0..=M` (theory.md §C.1).
    pub fn cardinality_distribution(&self) -> Vec<f64> {
        cardinality_distribution(&self.existences())
    }

    /// Every Bernoulli's existence.
    pub fn existences(&self) -> Vec<f64> {
        self.tracks.iter().map(|t| t.existence).collect()
    }

    /// The previous scan's measurements with their updated-track existence `r_U(z)`.
    pub fn associations(&self) -> &[AssociatedMeasurement<NZ>] {
        &self.previous
    }

    fn fresh_label(&mut self) -> u64 {
        let l = self.next_label;
        self.next_label += 1;
        l
    }

    /// Predicts over `dt_s` seconds (eq. (7)-(8)): survival, motion, then the birth Bernoullis.
    pub fn predict_dt(&mut self, dt_s: f64) -> Result<(), CbmemberError> {
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Err(CbmemberError::InvalidConfig {
                what: "dt_s",
                value: dt_s.to_string(),
                expected: "finite and ≥ 0",
            });
        }
        let motion = self.models.motion();
        let survival = self.models.survival();
        for track in &mut self.tracks {
            let mut total = 0.0;
            for g in &mut track.mixture {
                let p_s = probability("survival", survival.p_s(&g.mean))?;
                g.weight *= p_s;
                total += g.weight;
                let (m, p) = predict_component(motion, &g.mean, &g.cov, dt_s, &self.config.update);
                g.mean = m;
                g.cov = p;
            }
            track.existence *= total;
            if total > 0.0 {
                track.mixture.iter_mut().for_each(|g| g.weight /= total);
            }
        }
        let births = self.models.birth().births(&self.previous);
        for b in births {
            let existence = probability("birth existence", b.existence)?;
            let label = self.fresh_label();
            let mut mixture = b.mixture;
            let total: f64 = mixture.iter().map(|g| g.weight).sum();
            if total > 0.0 {
                mixture.iter_mut().for_each(|g| g.weight /= total);
            }
            self.tracks.push(GmBernoulli {
                label,
                existence,
                mixture,
                shadowed_by: None,
                association_weight: 0.0,
            });
        }
        self.tracks.retain(|t| t.existence > 0.0 && !t.mixture.is_empty());
        let (lo, hi) = (self.config.existence_min, self.config.existence_max);
        self.tracks.iter_mut().for_each(|t| t.existence = t.existence.clamp(lo, hi));
        Ok(())
    }

    /// Updates with the measurement set `z` of the predicted time (eq. (13)-(22), module docs).
    pub fn update_with(&mut self, measurements: &[SVector<f64, NZ>]) -> Result<(), CbmemberError> {
        if let Some(index) = measurements.iter().position(|z| !z.iter().all(|v| v.is_finite())) {
            return Err(CbmemberError::NonFiniteMeasurement {
                index,
                value: measurements[index].iter().copied().collect(),
            });
        }
        let meas_model = self.models.measurement();
        let detection = self.models.detection();
        let nz_log_2pi = NZ as f64 * (std::f64::consts::TAU).ln();
        // Prepare every predicted component: p_D, ẑ, S⁻¹, gain, updated covariance.
        let mut prepared: Vec<Prepared<NX, NZ>> = Vec::new();
        let mut rho = vec![0.0; self.tracks.len()];
        for (i, track) in self.tracks.iter().enumerate() {
            for g in &track.mixture {
                let p_d = probability("detection", detection.p_d(&g.mean))?;
                rho[i] += g.weight * p_d;
                if p_d == 0.0 {
                    continue;
                }
                let (z_hat, s, pxz) =
                    measurement_moments(meas_model, &g.mean, &g.cov, &self.config.update);
                let chol =
                    nalgebra::Cholesky::new(s).ok_or(CbmemberError::NotPositiveDefinite {
                        what: "innovation",
                        label: track.label,
                    })?;
                let s_inv = chol.inverse();
                let log_det: f64 = 2.0 * chol.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
                let gain = pxz * s_inv;
                let cov_updated = symmetrise(&(g.cov - gain * s * gain.transpose()));
                prepared.push(Prepared {
                    track: i,
                    weight: g.weight,
                    p_d,
                    z_hat,
                    s_inv,
                    log_norm: -0.5 * (log_det + nz_log_2pi),
                    gain,
                    mean: g.mean,
                    cov_updated,
                });
            }
        }
        let r: Vec<f64> = self.tracks.iter().map(|t| t.existence).collect();
        // The three per-track weights of the toolbox's pseudo-PHD list.
        let w_density: Vec<f64> = r.iter().map(|r| r / (1.0 - r)).collect();
        let w_den: Vec<f64> = r.iter().zip(&rho).map(|(r, p)| r / (1.0 - r * p)).collect();
        let w_num: Vec<f64> =
            r.iter().zip(&rho).map(|(r, p)| r * (1.0 - r) / (1.0 - r * p).powi(2)).collect();

        let mut updated: Vec<GmBernoulli<NX>> = Vec::new();
        let mut largest_share: Vec<usize> = Vec::new();
        let mut associations = Vec::with_capacity(measurements.len());
        let mut share = vec![0.0; self.tracks.len()];
        let mut gated = vec![false; self.tracks.len()];
        let mut origin = vec![0.0; self.tracks.len()];
        // Per updated Bernoulli, its origin candidates (module `labels`): the predicted tracks
        // in whose gate its measurement fell, with the weights `r/(1 − rρ) ⟨p, ψ_z⟩` of the
        // hypotheses that they produced it, and the clutter weight `κ(z)`.
        let mut candidates: Vec<Vec<(usize, f64)>> = Vec::new();
        let mut clutter: Vec<f64> = Vec::new();
        let mut innovations: Vec<(usize, SVector<f64, NZ>, f64)> = Vec::new();
        for z in measurements {
            innovations.clear();
            let mut in_gate = false;
            gated.iter_mut().for_each(|g| *g = false);
            for (c, p) in prepared.iter().enumerate() {
                let nu = meas_model.innovation(z, &p.z_hat);
                let d2 = (nu.transpose() * p.s_inv * nu)[0];
                in_gate |= d2 <= self.gate;
                gated[p.track] |= d2 <= self.gate;
                let q = (p.log_norm - 0.5 * d2).exp();
                if q > 0.0 {
                    innovations.push((c, nu, q));
                }
            }
            if !in_gate || innovations.is_empty() {
                associations.push(AssociatedMeasurement { z: *z, r_updated: 0.0 });
                continue;
            }
            let kappa = self.models.clutter().intensity(z);
            if !(kappa.is_finite() && kappa >= 0.0) {
                return Err(CbmemberError::InvalidClutter { value: kappa });
            }
            let (mut num, mut den) = (0.0, 0.0);
            share.iter_mut().for_each(|s| *s = 0.0);
            origin.iter_mut().for_each(|o| *o = 0.0);
            let mut mixture = Vec::with_capacity(innovations.len());
            for &(c, nu, q) in &innovations {
                let p = &prepared[c];
                let psi = p.weight * p.p_d * q;
                num += w_num[p.track] * psi;
                den += w_den[p.track] * psi;
                origin[p.track] += w_den[p.track] * psi;
                let w = w_density[p.track] * psi;
                share[p.track] += w;
                mixture.push(Gaussian {
                    weight: w,
                    mean: p.mean + p.gain * nu,
                    cov: p.cov_updated,
                });
            }
            let total: f64 = mixture.iter().map(|g| g.weight).sum();
            let r_u = if kappa + den > 0.0 { num / (kappa + den) } else { 0.0 };
            associations.push(AssociatedMeasurement { z: *z, r_updated: r_u });
            if total.is_nan() || total <= 0.0 || r_u <= 0.0 {
                continue;
            }
            mixture.iter_mut().for_each(|g| g.weight /= total);
            let best = (0..share.len()).fold(0, |b, i| if share[i] > share[b] { i } else { b });
            updated.push(GmBernoulli {
                label: 0,
                existence: r_u,
                mixture,
                shadowed_by: None,
                association_weight: share[best],
            });
            largest_share.push(best);
            candidates.push(
                (0..origin.len())
                    .filter(|&t| gated[t] && origin[t] > 0.0 && origin[t].is_finite())
                    .map(|t| (t, origin[t]))
                    .collect(),
            );
            clutter.push(kappa);
        }
        let objects = crate::labels::objects(&self.tracks);
        let origins = crate::labels::assign_origins(&candidates, &clutter, &objects);
        // Legacy tracks (eq. (13)-(14)).
        let mut tracks = std::mem::take(&mut self.tracks);
        for (i, track) in tracks.iter_mut().enumerate() {
            track.shadowed_by = None;
            track.association_weight = 0.0;
            let r = track.existence;
            track.existence = r * (1.0 - rho[i]) / (1.0 - r * rho[i]);
            let mut total = 0.0;
            let weights: Vec<f64> =
                track.mixture.iter().map(|g| g.weight * (1.0 - detection.p_d(&g.mean))).collect();
            weights.iter().for_each(|w| total += w);
            if total > 0.0 {
                for (g, w) in track.mixture.iter_mut().zip(weights) {
                    g.weight = w / total;
                }
            }
        }
        for ((u, best), origin) in updated.iter_mut().zip(&largest_share).zip(origins) {
            match origin {
                Some((t, w)) => {
                    u.label = tracks[t].label;
                    u.association_weight = w;
                }
                None => {
                    // No candidate left for it: a shadow of its largest share's track.
                    u.label = self.next_label;
                    self.next_label += 1;
                    u.shadowed_by = Some(tracks[*best].label);
                }
            }
        }
        tracks.extend(updated);
        self.previous = associations;
        self.tracks = tracks;
        self.manage();
        Ok(())
    }

    /// Component management and label resolution (module docs, theory.md §C.5).
    fn manage(&mut self) {
        let cfg = self.config;
        self.tracks.retain(|t| t.existence > cfg.prune_existence && t.existence.is_finite());
        for t in &mut self.tracks {
            reduce(&mut t.mixture, &cfg.reduction);
        }
        // Largest existence first (stable: ties keep their order), then cap.
        self.tracks.sort_by(|a, b| b.existence.total_cmp(&a.existence));
        self.tracks.truncate(cfg.max_tracks);
        // Of the Bernoullis sharing a label, the one with the largest association weight (then
        // the larger r) keeps it: r_U(z) hardly depends on how well z fits, the weight does.
        crate::labels::resolve_shared_labels(&mut self.tracks, &mut self.next_label);
        if cfg.pool_legacy {
            self.pool_legacy();
        }
        for t in &mut self.tracks {
            t.existence = t.existence.clamp(cfg.existence_min, cfg.existence_max);
        }
    }

    /// [`GmConfig::pool_legacy`]: each shadowed legacy Bernoulli's existence goes to the
    /// Bernoulli holding its label (a measurement-updated one), whose density is kept.
    fn pool_legacy(&mut self) {
        let holder: std::collections::HashMap<u64, usize> = (0..self.tracks.len())
            .filter(|&k| self.tracks[k].shadowed_by.is_none())
            .map(|k| (self.tracks[k].label, k))
            .collect();
        let mut pooled = vec![false; self.tracks.len()];
        for k in 0..self.tracks.len() {
            let t = &self.tracks[k];
            if t.association_weight != 0.0 {
                continue;
            }
            if let Some(&h) = t.shadowed_by.and_then(|l| holder.get(&l)) {
                let r = t.existence;
                self.tracks[h].existence += r;
                pooled[k] = true;
            }
        }
        let mut k = 0;
        self.tracks.retain(|_| {
            k += 1;
            !pooled[k - 1]
        });
        self.tracks.sort_by(|a, b| b.existence.total_cmp(&a.existence));
    }

    /// One whole step: predict over `dt_s`, then update with `measurements`.
    pub fn step(
        &mut self,
        dt_s: f64,
        measurements: &[SVector<f64, NZ>],
    ) -> Result<(), CbmemberError> {
        self.predict_dt(dt_s)?;
        self.update_with(measurements)
    }

    /// The extracted estimates (the configured rule), most likely first.
    pub fn estimates(&self) -> Vec<TrackEstimate<SVector<f64, NX>>> {
        extract(&self.existences(), self.config.extraction)
            .into_iter()
            .filter(|&i| !(self.config.one_per_origin && self.tracks[i].shadowed_by.is_some()))
            .map(|i| {
                let t = &self.tracks[i];
                TrackEstimate { label: t.label, existence: t.existence, state: t.estimate() }
            })
            .collect()
    }

    /// `Σ r`, the mean of the cardinality distribution.
    pub fn expected_cardinality(&self) -> f64 {
        self.tracks.iter().map(|t| t.existence).sum()
    }
}

/// One component through the motion model: `(f(m), F P Fᵀ + Q)` or the unscented transform.
pub(crate) fn predict_component<const NX: usize, Mo: MotionModel<NX>>(
    motion: &Mo,
    m: &SVector<f64, NX>,
    p: &SMatrix<f64, NX, NX>,
    dt_s: f64,
    update: &GaussianUpdate,
) -> (SVector<f64, NX>, SMatrix<f64, NX, NX>) {
    match update {
        GaussianUpdate::Kalman => {
            let f = motion.jacobian(m, dt_s);
            (
                motion.transition(m, dt_s),
                symmetrise(&(f * p * f.transpose() + motion.noise(m, dt_s))),
            )
        }
        GaussianUpdate::Unscented(params) => {
            let (points, wm, wc) = sigma_points(m, p, params);
            let moved: Vec<SVector<f64, NX>> =
                points.iter().map(|x| motion.transition(x, dt_s)).collect();
            let mean = moved.iter().zip(&wm).fold(SVector::zeros(), |acc, (x, w)| acc + x * *w);
            let mut cov = motion.noise(m, dt_s);
            for (x, w) in moved.iter().zip(&wc) {
                let d = x - mean;
                cov += d * d.transpose() * *w;
            }
            (mean, symmetrise(&cov))
        }
    }
}

/// `(ẑ, S, P_xz)` of a component: linearised (`h(m)`, `H P Hᵀ + R`, `P Hᵀ`) or unscented.
pub(crate) fn measurement_moments<
    const NX: usize,
    const NZ: usize,
    Me: MeasurementModel<NX, NZ>,
>(
    model: &Me,
    m: &SVector<f64, NX>,
    p: &SMatrix<f64, NX, NX>,
    update: &GaussianUpdate,
) -> (SVector<f64, NZ>, SMatrix<f64, NZ, NZ>, SMatrix<f64, NX, NZ>) {
    match update {
        GaussianUpdate::Kalman => {
            let h = model.jacobian(m);
            let pht = p * h.transpose();
            (model.predict(m), symmetrise(&(h * pht + model.noise())), pht)
        }
        GaussianUpdate::Unscented(params) => {
            let (points, wm, wc) = sigma_points(m, p, params);
            let zs: Vec<SVector<f64, NZ>> = points.iter().map(|x| model.predict(x)).collect();
            let z_hat = model.mean(&zs, &wm);
            let mut s = model.noise();
            let mut pxz = SMatrix::<f64, NX, NZ>::zeros();
            for ((x, z), w) in points.iter().zip(&zs).zip(&wc) {
                let dz = model.innovation(z, &z_hat);
                s += dz * dz.transpose() * *w;
                pxz += (x - m) * dz.transpose() * *w;
            }
            (z_hat, symmetrise(&s), pxz)
        }
    }
}

impl<const NX: usize, const NZ: usize, M: ModelSet<NX, NZ>> MultiTargetFilter
    for GmCbmember<NX, NZ, M>
{
    type Error = CbmemberError;
    type Measurement = SVector<f64, NZ>;
    type State = SVector<f64, NX>;
    fn predict(&mut self, t: Timestamp) -> Result<(), CbmemberError> {
        if t <= self.time {
            return Err(CbmemberError::TimeNotIncreasing {
                from: self.time.to_string(),
                to: t.to_string(),
            });
        }
        let dt = t.seconds_since(self.time);
        self.predict_dt(dt)?;
        self.time = t;
        Ok(())
    }
    fn update(&mut self, measurements: &[SVector<f64, NZ>]) -> Result<(), CbmemberError> {
        self.update_with(measurements)
    }
    fn estimates(&self) -> Vec<TrackEstimate<SVector<f64, NX>>> {
        GmCbmember::estimates(self)
    }
    fn expected_cardinality(&self) -> f64 {
        GmCbmember::expected_cardinality(self)
    }
}

impl<const NX: usize> crate::labels::Labelled for GmBernoulli<NX> {
    fn label(&self) -> u64 {
        self.label
    }
    fn rank(&self) -> (f64, f64) {
        (self.association_weight, self.existence)
    }
    fn relabel(&mut self, label: u64, from: u64) {
        self.shadowed_by = Some(from);
        self.label = label;
    }
    fn shadow_of(&self) -> Option<u64> {
        self.shadowed_by
    }
}
