//! The constant-velocity motion model (theory.md §B.4): the sensor keeps a constant twist
//! over the sweep.
//!
//! With the anchor time `t_a` (whose sensor frame is the model's fixed frame) and
//! `τ = t − t_a`:
//!
//! * [`Interpolation::Geodesic`]: `anchor_from_sensor(τ) = Exp(τ·ξ)`, `ξ = [ω; v]` the body
//!   twist (rad/s, m/s). Relative poses depend only on time differences:
//!   `ref_from_sensor(t) = Exp((t − t_ref)·ξ)`, the contract of `slam deskew`.
//! * [`Interpolation::Decoupled`]: `anchor_from_sensor(τ) = (Exp(τ·ω), τ·v)`, with `v` the
//!   constant velocity **in the anchor frame** (the body velocity at `t_a`).
//!
//! [`ConstantVelocity::from_relative_motion`] is KISS-ICP's prior: the last relative motion
//! `ΔT = T_{k−2}⁻¹ T_{k−1}` is assumed to repeat over this sweep's `[start, end]`, so
//! `anchor_from_sensor` is `Exp(s·Log ΔT)` (geodesic) or the decoupled blend of `I` and `ΔT`,
//! at `s = (t − start)/(end − start)`, with the anchor at `start`. With the sweep's first and
//! last point times as `start` and `end` and [`Reference::End`](crate::Reference) this is
//! exactly KISS-ICP's `Exp((s − 1)·Log ΔT)·p`.

use nalgebra::{Vector3, Vector6};
use slam_core::{LieGroup, MotionModel, Se3, So3, Timestamp};

use crate::bound::MotionBounds;
use crate::error::ConstantVelocityError;
use crate::interpolation::Interpolation;

/// A sensor moving with a constant twist ([module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstantVelocity {
    omega_rad_s: Vector3<f64>,
    v_m_s: Vector3<f64>,
    anchor: Timestamp,
    interpolation: Interpolation,
    interval: (Timestamp, Timestamp),
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl ConstantVelocity {
    /// From the body twist `ξ = [ω; v]` (rad/s, m/s; GTSAM's rotation-first order), with the
    /// fixed frame the sensor's at `anchor`. Valid at all times until
    /// [`ConstantVelocity::with_interval`] limits it.
    pub fn from_body_twist(
        twist: &Vector6<f64>,
        anchor: Timestamp,
        interpolation: Interpolation,
    ) -> Result<Self, ConstantVelocityError> {
        if !finite(twist.as_slice()) {
            return Err(ConstantVelocityError::NonFinite { what: "the twist" });
        }
        Ok(Self {
            omega_rad_s: twist.fixed_rows::<3>(0).into_owned(),
            v_m_s: twist.fixed_rows::<3>(3).into_owned(),
            anchor,
            interpolation,
            interval: (Timestamp::MIN, Timestamp::MAX),
        })
    }

    /// KISS-ICP's prior: the relative motion `start_from_end` (the last one,
    /// `T_{k−2}⁻¹ T_{k−1}`) repeats over `[start, end]`; the anchor is `start`.
    pub fn from_relative_motion(
        start_from_end: &Se3,
        start: Timestamp,
        end: Timestamp,
        interpolation: Interpolation,
    ) -> Result<Self, ConstantVelocityError> {
        if end <= start {
            return Err(ConstantVelocityError::NonPositiveDuration { start, end });
        }
        if !(finite(start_from_end.rotation().matrix().as_slice())
            && finite(start_from_end.translation().as_slice()))
        {
            return Err(ConstantVelocityError::NonFinite { what: "the relative motion" });
        }
        let period_s = end.seconds_since(start);
        let twist = match interpolation {
            Interpolation::Geodesic => start_from_end.log() / period_s,
            Interpolation::Decoupled => {
                let w = start_from_end.rotation().log() / period_s;
                let v = start_from_end.translation() / period_s;
                Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)
            }
        };
        Self::from_body_twist(&twist, start, interpolation)
    }

    /// The same motion, valid only over `[start, end]` (queries outside are errors, as for
    /// a model built from data).
    pub fn with_interval(
        mut self,
        start: Timestamp,
        end: Timestamp,
    ) -> Result<Self, ConstantVelocityError> {
        if end < start {
            return Err(ConstantVelocityError::BadInterval { start, end });
        }
        self.interval = (start, end);
        Ok(self)
    }

    /// The twist `[ω; v]` (for [`Interpolation::Decoupled`], `v` is in the anchor frame).
    pub fn twist(&self) -> Vector6<f64> {
        let (w, v) = (self.omega_rad_s, self.v_m_s);
        Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)
    }
    /// The anchor time.
    pub fn anchor(&self) -> Timestamp {
        self.anchor
    }
    /// The interpolation.
    pub fn interpolation(&self) -> Interpolation {
        self.interpolation
    }

    /// The sensor pose `dt_s` seconds after the anchor, in the anchor's sensor frame.
    pub fn anchor_from_sensor(&self, dt_s: f64) -> Se3 {
        let w = self.omega_rad_s * dt_s;
        let v = self.v_m_s * dt_s;
        match self.interpolation {
            Interpolation::Geodesic => Se3::exp(&Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)),
            Interpolation::Decoupled => Se3::new(So3::exp(&w), v),
        }
    }

    /// The bounds of [`crate::bound`] for this motion: `Ω = |ω|`; the sensor origin's
    /// acceleration in the reference frame is `|ω × v|` (geodesic: the velocity turns with
    /// the body) or 0 (decoupled); no angular acceleration and no rate jumps; speed `|v|`.
    pub fn motion_bounds(&self) -> MotionBounds {
        let accel = match self.interpolation {
            Interpolation::Geodesic => self.omega_rad_s.cross(&self.v_m_s).norm(),
            Interpolation::Decoupled => 0.0,
        };
        MotionBounds {
            max_rate_rad_s: self.omega_rad_s.norm(),
            max_angular_accel_rad_s2: 0.0,
            max_accel_m_s2: accel,
            max_rate_jump_rad_s: 0.0,
            max_speed_m_s: self.v_m_s.norm(),
        }
    }
}

impl MotionModel for ConstantVelocity {
    type Error = ConstantVelocityError;
    fn interval(&self) -> (Timestamp, Timestamp) {
        self.interval
    }
    fn fixed_from_sensor(&self, t: Timestamp) -> Result<Se3, ConstantVelocityError> {
        let (start, end) = self.interval;
        if t < start || t > end {
            return Err(ConstantVelocityError::OutsideInterval { t, start, end });
        }
        Ok(self.anchor_from_sensor(t.seconds_since(self.anchor)))
    }
}
