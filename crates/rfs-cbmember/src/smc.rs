//! The sequential Monte Carlo (particle) CBMeMBer filter (theory.md §C.7; Vo, Vo & Cantoni
//! 2009, §V), seeded.
//!
//! Each Bernoulli carries weighted particles. **Predict**: every particle drawn from the
//! motion model (`MotionModel::sample`), weights `∝ w p_S(x)`, `r_P = r Σ w p_S(x)`; birth
//! Bernoullis sampled from their Gaussian mixtures. **Update**: with `ρ = Σ w p_D(x)`, legacy
//! `r_L = r (1 − ρ)/(1 − r ρ)`, weights `∝ w (1 − p_D(x))`; for every measurement `z`,
//! `r_U(z) = Σᵢ rᵢ(1 − rᵢ)/(1 − rᵢρᵢ)² Σ_j w ψ_z(x_j) / (κ(z) + Σᵢ rᵢ/(1 − rᵢρᵢ) Σ_j w ψ_z(x_j))`
//! over the union of all particles, weights `∝ r/(1 − r) w ψ_z(x)`. Every Bernoulli is then
//! resampled (systematic) to `J = clamp(r J_max, J_min, J_max)` particles (toolbox 1000/300),
//! and the estimate is the particle mean. Labels and their resolution are as in the
//! Gaussian-mixture filter; an updated Bernoulli's origin candidates are the predicted
//! Bernoullis in whose `χ²(origin_gate_probability)` gate its measurement falls, the gate of the
//! particles' predicted measurements (weighted mean, their spread plus `R`). All randomness comes from one ChaCha8 stream seeded by
//! [`SmcConfig::seed`]: the same input and seed give the same output.

use nalgebra::{SMatrix, SVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use slam_core::stages::TrackEstimate;
use slam_core::{MultiTargetFilter, Timestamp};

use crate::cardinality::{Extraction, cardinality_distribution, extract};
use crate::error::CbmemberError;
use crate::gaussian::{chi2_quantile, psd_sqrt, standard_normal};
use crate::model::{
    AssociatedMeasurement, BirthModel, ClutterIntensity, DetectionProbability, MeasurementModel,
    ModelSet, MotionModel, SurvivalProbability,
};

/// Settings of the particle CBMeMBer; the defaults are the toolbox's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmcConfig {
    /// Lower existence clip (default `1e-3`).
    pub existence_min: f64,
    /// Upper existence clip (default `0.999`).
    pub existence_max: f64,
    /// Bernoullis with `r ≤` this are dropped (default `1e-3`).
    pub prune_existence: f64,
    /// At most this many Bernoullis (default 100).
    pub max_tracks: usize,
    /// `J_max`, particles of a Bernoulli with `r = 1` (default 1000).
    pub max_particles: usize,
    /// `J_min`, the fewest particles of any Bernoulli (default 300).
    pub min_particles: usize,
    /// The extraction rule (default MAP cardinality).
    pub extraction: Extraction,
    /// Report one Bernoulli per origin label (as `GmConfig::one_per_origin`, default true).
    pub one_per_origin: bool,
    /// The gate of the label assignment (module docs, `labels`): a predicted Bernoulli may be
    /// the origin of the Bernoulli updated by `z` only if `z` falls in its
    /// `χ²_{n_z}(probability)` gate (default 0.999, as `GmConfig::gate_probability`).
    pub origin_gate_probability: f64,
    /// Seed of the filter's random stream.
    pub seed: u64,
}

impl Default for SmcConfig {
    fn default() -> Self {
        Self {
            existence_min: 1e-3,
            existence_max: 0.999,
            prune_existence: 1e-3,
            max_tracks: 100,
            max_particles: 1000,
            min_particles: 300,
            extraction: Extraction::MapCardinality,
            one_per_origin: true,
            origin_gate_probability: 0.999,
            seed: 0,
        }
    }
}

/// One labelled Bernoulli with a particle density.
#[derive(Clone, Debug, PartialEq)]
pub struct SmcBernoulli<const NX: usize> {
    /// Label.
    pub label: u64,
    /// Existence probability.
    pub existence: f64,
    /// Particles.
    pub particles: Vec<SVector<f64, NX>>,
    /// Their weights (summing to 1).
    pub weights: Vec<f64>,
    /// As `GmBernoulli::shadowed_by`.
    pub shadowed_by: Option<u64>,
    /// As `GmBernoulli::association_weight`.
    pub association_weight: f64,
}

impl<const NX: usize> SmcBernoulli<NX> {
    /// The weighted particle mean.
    pub fn estimate(&self) -> SVector<f64, NX> {
        self.particles.iter().zip(&self.weights).fold(SVector::zeros(), |acc, (x, w)| acc + x * *w)
    }
}

/// The particle CBMeMBer filter over the models `M` (module docs).
#[derive(Clone, Debug)]
pub struct SmcCbmember<const NX: usize, const NZ: usize, M> {
    models: M,
    config: SmcConfig,
    rng: ChaCha8Rng,
    tracks: Vec<SmcBernoulli<NX>>,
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

/// Systematic resampling of `n` draws from `weights` (not necessarily normalised): indices.
fn systematic(weights: &[f64], n: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let total: f64 = weights.iter().sum();
    let step = total / n as f64;
    let mut u = rng.random::<f64>() * step;
    let mut out = Vec::with_capacity(n);
    let (mut i, mut cum) = (0, weights[0]);
    for _ in 0..n {
        while u > cum && i + 1 < weights.len() {
            i += 1;
            cum += weights[i];
        }
        out.push(i);
        u += step;
    }
    out
}

impl<const NX: usize, const NZ: usize, M: ModelSet<NX, NZ>> SmcCbmember<NX, NZ, M> {
    /// A filter with no Bernoulli at time `start`.
    pub fn new(models: M, config: SmcConfig, start: Timestamp) -> Result<Self, CbmemberError> {
        let bad =
            |what, value: String, expected| CbmemberError::InvalidConfig { what, value, expected };
        if !(config.existence_min > 0.0
            && config.existence_min < config.existence_max
            && config.existence_max < 1.0)
        {
            return Err(bad(
                "existence clip",
                format!("[{}, {}]", config.existence_min, config.existence_max),
                "0 < min < max < 1",
            ));
        }
        if config.min_particles == 0 || config.max_particles < config.min_particles {
            return Err(bad(
                "particles",
                format!("{}..{}", config.min_particles, config.max_particles),
                "1 ≤ min_particles ≤ max_particles",
            ));
        }
        if config.max_tracks == 0 {
            return Err(bad("max_tracks", "0".into(), "at least 1"));
        }
        if !(config.origin_gate_probability > 0.0 && config.origin_gate_probability < 1.0) {
            return Err(bad(
                "origin_gate_probability",
                config.origin_gate_probability.to_string(),
                "in (0, 1)",
            ));
        }
        Ok(Self {
            models,
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            config,
            tracks: Vec::new(),
            next_label: 0,
            time: start,
            previous: Vec::new(),
        })
    }

    /// The Bernoullis.
    pub fn tracks(&self) -> &[SmcBernoulli<NX>] {
        &self.tracks
    }

    /// Every Bernoulli's existence.
    pub fn existences(&self) -> Vec<f64> {
        self.tracks.iter().map(|t| t.existence).collect()
    }

    /// The cardinality distribution.
    pub fn cardinality_distribution(&self) -> Vec<f64> {
        cardinality_distribution(&self.existences())
    }

    fn fresh_label(&mut self) -> u64 {
        let l = self.next_label;
        self.next_label += 1;
        l
    }

    fn particle_count(&self, r: f64) -> usize {
        ((r * self.config.max_particles as f64).round() as usize)
            .clamp(self.config.min_particles, self.config.max_particles)
    }

    /// Predicts over `dt_s` seconds.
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
            for (x, w) in track.particles.iter_mut().zip(track.weights.iter_mut()) {
                *w *= probability("survival", survival.p_s(x))?;
                total += *w;
                *x = motion.sample(x, dt_s, &mut self.rng);
            }
            track.existence *= total;
            if total > 0.0 {
                track.weights.iter_mut().for_each(|w| *w /= total);
            }
        }
        for b in self.models.birth().births(&self.previous) {
            let existence = probability("birth existence", b.existence)?;
            if b.mixture.is_empty() {
                continue;
            }
            let n = self.particle_count(existence);
            let weights: Vec<f64> = b.mixture.iter().map(|g| g.weight).collect();
            let roots: Vec<SMatrix<f64, NX, NX>> =
                b.mixture.iter().map(|g| psd_sqrt(&g.cov)).collect();
            let picks = systematic(&weights, n, &mut self.rng);
            let particles = picks
                .into_iter()
                .map(|c| {
                    let noise = SVector::<f64, NX>::from_fn(|_, _| standard_normal(&mut self.rng));
                    b.mixture[c].mean + roots[c] * noise
                })
                .collect();
            let label = self.fresh_label();
            self.tracks.push(SmcBernoulli {
                label,
                existence,
                particles,
                weights: vec![1.0 / n as f64; n],
                shadowed_by: None,
                association_weight: 0.0,
            });
        }
        let (lo, hi) = (self.config.existence_min, self.config.existence_max);
        self.tracks.retain(|t| t.existence > 0.0);
        self.tracks.iter_mut().for_each(|t| t.existence = t.existence.clamp(lo, hi));
        Ok(())
    }

    /// Updates with the measurement set of the predicted time.
    pub fn update_with(&mut self, measurements: &[SVector<f64, NZ>]) -> Result<(), CbmemberError> {
        if let Some(index) = measurements.iter().position(|z| !z.iter().all(|v| v.is_finite())) {
            return Err(CbmemberError::NonFiniteMeasurement {
                index,
                value: measurements[index].iter().copied().collect(),
            });
        }
        let meas = self.models.measurement();
        let detection = self.models.detection();
        let r_cov = meas.noise();
        let chol = nalgebra::Cholesky::new(r_cov)
            .ok_or(CbmemberError::NotPositiveDefinite { what: "measurement", label: 0 })?;
        let r_inv = chol.inverse();
        let log_det: f64 = 2.0 * chol.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
        let norm = (-0.5 * (log_det + NZ as f64 * std::f64::consts::TAU.ln())).exp();
        // Per particle: p_D and ẑ, once.
        let mut p_d: Vec<Vec<f64>> = Vec::with_capacity(self.tracks.len());
        let mut z_hat: Vec<Vec<SVector<f64, NZ>>> = Vec::with_capacity(self.tracks.len());
        let mut rho = vec![0.0; self.tracks.len()];
        for (i, t) in self.tracks.iter().enumerate() {
            let pd: Vec<f64> = t
                .particles
                .iter()
                .map(|x| probability("detection", detection.p_d(x)))
                .collect::<Result<_, _>>()?;
            rho[i] = pd.iter().zip(&t.weights).map(|(p, w)| p * w).sum();
            z_hat.push(t.particles.iter().map(|x| meas.predict(x)).collect());
            p_d.push(pd);
        }
        let r: Vec<f64> = self.tracks.iter().map(|t| t.existence).collect();
        let w_density: Vec<f64> = r.iter().map(|r| r / (1.0 - r)).collect();
        let w_den: Vec<f64> = r.iter().zip(&rho).map(|(r, p)| r / (1.0 - r * p)).collect();
        let w_num: Vec<f64> =
            r.iter().zip(&rho).map(|(r, p)| r * (1.0 - r) / (1.0 - r * p).powi(2)).collect();
        // Each track's gate: its particles' predicted measurement, mean and spread plus R.
        let gate = chi2_quantile(self.config.origin_gate_probability, NZ);
        let mut gates: Vec<Option<(SVector<f64, NZ>, SMatrix<f64, NZ, NZ>)>> = Vec::new();
        for (i, t) in self.tracks.iter().enumerate() {
            let mean = meas.mean(&z_hat[i], &t.weights);
            let mut s = r_cov;
            for (zj, w) in z_hat[i].iter().zip(&t.weights) {
                let d = meas.innovation(zj, &mean);
                s += d * d.transpose() * *w;
            }
            gates.push(nalgebra::Cholesky::new(s).map(|c| (mean, c.inverse())));
        }
        let mut new_tracks = Vec::new();
        let mut candidates: Vec<Vec<(usize, f64)>> = Vec::new();
        let mut clutter: Vec<f64> = Vec::new();
        let mut fallback: Vec<usize> = Vec::new();
        let mut associations = Vec::with_capacity(measurements.len());
        let mut psi: Vec<Vec<f64>> =
            self.tracks.iter().map(|t| vec![0.0; t.particles.len()]).collect();
        for z in measurements {
            let kappa = self.models.clutter().intensity(z);
            if !(kappa.is_finite() && kappa >= 0.0) {
                return Err(CbmemberError::InvalidClutter { value: kappa });
            }
            let (mut num, mut den) = (0.0, 0.0);
            let mut share = vec![0.0; self.tracks.len()];
            let mut origin = vec![0.0; self.tracks.len()];
            for (i, t) in self.tracks.iter().enumerate() {
                let mut s = 0.0;
                for j in 0..t.particles.len() {
                    let nu = meas.innovation(z, &z_hat[i][j]);
                    let q = norm * (-0.5 * (nu.transpose() * r_inv * nu)[0]).exp();
                    let v = p_d[i][j] * q;
                    psi[i][j] = v;
                    s += t.weights[j] * v;
                }
                num += w_num[i] * s;
                den += w_den[i] * s;
                origin[i] = w_den[i] * s;
                share[i] = w_density[i] * s;
            }
            let r_u = if kappa + den > 0.0 { num / (kappa + den) } else { 0.0 };
            associations.push(AssociatedMeasurement { z: *z, r_updated: r_u });
            let total_share: f64 = share.iter().sum();
            if r_u <= self.config.prune_existence || total_share.is_nan() || total_share <= 0.0 {
                continue;
            }
            // Resample the union directly: first the tracks by share, then particles in each.
            let n = self.particle_count(r_u);
            let mut flat_w = Vec::new();
            let mut flat_x = Vec::new();
            for (i, t) in self.tracks.iter().enumerate() {
                if share[i] <= 0.0 {
                    continue;
                }
                for j in 0..t.particles.len() {
                    let w = w_density[i] * t.weights[j] * psi[i][j];
                    if w > 0.0 {
                        flat_w.push(w);
                        flat_x.push(t.particles[j]);
                    }
                }
            }
            let picks = systematic(&flat_w, n, &mut self.rng);
            let best = (0..share.len()).fold(0, |b, i| if share[i] > share[b] { i } else { b });
            fallback.push(best);
            clutter.push(kappa);
            candidates.push(
                (0..origin.len())
                    .filter(|&i| origin[i] > 0.0 && origin[i].is_finite())
                    .filter(|&i| {
                        gates[i].as_ref().is_some_and(|(m, s_inv)| {
                            let nu = meas.innovation(z, m);
                            (nu.transpose() * s_inv * nu)[0] <= gate
                        })
                    })
                    .map(|i| (i, origin[i]))
                    .collect(),
            );
            new_tracks.push(SmcBernoulli {
                label: 0,
                existence: r_u,
                particles: picks.into_iter().map(|k| flat_x[k]).collect(),
                weights: vec![1.0 / n as f64; n],
                shadowed_by: None,
                association_weight: 0.0,
            });
        }
        let objects = crate::labels::objects(&self.tracks);
        let origins = crate::labels::assign_origins(&candidates, &clutter, &objects);
        for ((u, origin), best) in new_tracks.iter_mut().zip(origins).zip(fallback) {
            match origin {
                Some((t, w)) => {
                    u.label = self.tracks[t].label;
                    u.association_weight = w;
                }
                None => {
                    u.label = self.next_label;
                    self.next_label += 1;
                    u.shadowed_by = Some(self.tracks[best].label);
                }
            }
        }
        let mut tracks = std::mem::take(&mut self.tracks);
        for (i, t) in tracks.iter_mut().enumerate() {
            let r = t.existence;
            t.existence = r * (1.0 - rho[i]) / (1.0 - r * rho[i]);
            t.shadowed_by = None;
            t.association_weight = 0.0;
            let w: Vec<f64> = t.weights.iter().zip(&p_d[i]).map(|(w, p)| w * (1.0 - p)).collect();
            if w.iter().sum::<f64>() > 0.0 && t.existence > self.config.prune_existence {
                let n = self.particle_count(t.existence);
                let picks = systematic(&w, n, &mut self.rng);
                t.particles = picks.into_iter().map(|k| t.particles[k]).collect();
                t.weights = vec![1.0 / n as f64; n];
            }
        }
        tracks.extend(new_tracks);
        self.previous = associations;
        self.tracks = tracks;
        self.manage();
        Ok(())
    }

    fn manage(&mut self) {
        let cfg = self.config;
        self.tracks.retain(|t| t.existence > cfg.prune_existence && t.existence.is_finite());
        self.tracks.sort_by(|a, b| b.existence.total_cmp(&a.existence));
        self.tracks.truncate(cfg.max_tracks);
        crate::labels::resolve_shared_labels(&mut self.tracks, &mut self.next_label);
        for t in &mut self.tracks {
            t.existence = t.existence.clamp(cfg.existence_min, cfg.existence_max);
        }
    }

    /// Predict over `dt_s`, then update.
    pub fn step(
        &mut self,
        dt_s: f64,
        measurements: &[SVector<f64, NZ>],
    ) -> Result<(), CbmemberError> {
        self.predict_dt(dt_s)?;
        self.update_with(measurements)
    }

    /// The extracted estimates, most likely first.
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

    /// `Σ r`.
    pub fn expected_cardinality(&self) -> f64 {
        self.tracks.iter().map(|t| t.existence).sum()
    }
}

impl<const NX: usize, const NZ: usize, M: ModelSet<NX, NZ>> MultiTargetFilter
    for SmcCbmember<NX, NZ, M>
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
        SmcCbmember::estimates(self)
    }
    fn expected_cardinality(&self) -> f64 {
        SmcCbmember::expected_cardinality(self)
    }
}

impl<const NX: usize> crate::labels::Labelled for SmcBernoulli<NX> {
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
