//! Walking a stream of IMU samples: validation, the "row k over `t[k+1] − t[k]`" convention,
//! and intervals whose ends fall between samples (the straddling sample is split).
//!
//! A sample is held constant from its own time until the next sample's (zero-order hold, as
//! GTSAM applies the sample passed to `integrateMeasurement` over the `dt` passed with it).

use slam_core::{ImuSample, Timestamp};

use crate::error::PreintError;

/// Checks that every sample is finite and that the times strictly increase; the error names
/// the first offending sample by its index in `samples`.
pub fn validate_samples(samples: &[ImuSample]) -> Result<(), PreintError> {
    for (index, s) in samples.iter().enumerate() {
        check_finite(index, s)?;
        if index > 0 && s.t <= samples[index - 1].t {
            return Err(PreintError::NonIncreasingTime {
                index,
                prev_index: index - 1,
                prev: samples[index - 1].t,
                got: s.t,
            });
        }
    }
    Ok(())
}

fn check_finite(index: usize, s: &ImuSample) -> Result<(), PreintError> {
    check_finite_reading(index, Some(s.t), &s.accel_m_s2, &s.gyro_rad_s)
}

/// Checks that a reading is finite; the error names it by `index` (and `t` when known).
#[inline(always)]
pub(crate) fn check_finite_reading(
    index: usize,
    t: Option<Timestamp>,
    acc: &nalgebra::Vector3<f64>,
    gyro: &nalgebra::Vector3<f64>,
) -> Result<(), PreintError> {
    // 0·x is ±0 for a finite x and NaN otherwise: one comparison for all six (IEEE arithmetic,
    // which the compiler may not fold).
    let zero = acc * 0.0 + gyro * 0.0;
    if zero.x + zero.y + zero.z == 0.0 {
        Ok(())
    } else {
        Err(PreintError::NonFiniteSample {
            index,
            t,
            accel_m_s2: (*acc).into(),
            gyro_rad_s: (*gyro).into(),
        })
    }
}

/// A pre-integration fed one reading at a time ([`crate::MeanPreintegration`],
/// [`crate::PreintegratedImu`], [`crate::PreintegratedCombinedImu`]); the walks over a stream of
/// samples are written once, here.
pub(crate) trait Integrate {
    /// Integrates one reading (specific force `acc`, angular rate `gyro`, sensor frame) held over
    /// `dt_s`; `t`, when known, names it in errors.
    fn integrate_reading(
        &mut self,
        acc: &nalgebra::Vector3<f64>,
        gyro: &nalgebra::Vector3<f64>,
        dt_s: f64,
        t: Option<Timestamp>,
    ) -> Result<(), PreintError>;

    /// The reading of `sample` over `dt_s`.
    fn integrate_sample(&mut self, sample: &ImuSample, dt_s: f64) -> Result<(), PreintError> {
        self.integrate_reading(&sample.accel_m_s2, &sample.gyro_rad_s, dt_s, Some(sample.t))
    }

    /// Every sample but the last over `t[k+1] − t[k]` ([`for_each_row`]).
    fn integrate_rows(&mut self, samples: &[ImuSample]) -> Result<(), PreintError> {
        for_each_row(samples, |s, dt| self.integrate_sample(s, dt))
    }

    /// The pieces of `[start, end]` ([`for_each_piece`]).
    fn integrate_pieces(
        &mut self,
        samples: &[ImuSample],
        start: Timestamp,
        end: Timestamp,
    ) -> Result<(), PreintError> {
        for_each_piece(samples, start, end, |s, dt| self.integrate_sample(s, dt))
    }
}

/// Calls `f(sample, dt_s)` for every sample but the last, over `t[k+1] − t[k]` (the last only
/// closes the interval): `N` samples give `N − 1` integrations spanning `t[N−1] − t[0]`.
pub(crate) fn for_each_row(
    samples: &[ImuSample],
    mut f: impl FnMut(&ImuSample, f64) -> Result<(), PreintError>,
) -> Result<(), PreintError> {
    validate_samples(samples)?;
    if samples.len() < 2 {
        return Err(PreintError::NoSamples {
            what: "at least two samples are needed (the last one closes the interval)",
        });
    }
    for w in samples.windows(2) {
        f(&w[0], w[1].t.seconds_since(w[0].t))?;
    }
    Ok(())
}

/// Calls `f(sample, dt_s)` for the pieces of `[start, end]`: the sample at or before `start`
/// over `[start, min(next, end)]`, every later sample over its span clipped to `end`. The
/// samples must cover the interval (`t[0] ≤ start < end ≤ t[N−1]`).
pub(crate) fn for_each_piece(
    samples: &[ImuSample],
    start: Timestamp,
    end: Timestamp,
    mut f: impl FnMut(&ImuSample, f64) -> Result<(), PreintError>,
) -> Result<(), PreintError> {
    if end <= start {
        return Err(PreintError::EmptyInterval { start, end });
    }
    validate_samples(samples)?;
    let (Some(first), Some(last)) = (samples.first(), samples.last()) else {
        return Err(PreintError::NoSamples { what: "the interval needs samples that cover it" });
    };
    if first.t > start || last.t < end {
        return Err(PreintError::NotCovered { start, end, first: first.t, last: last.t });
    }
    // The last sample at or before `start`.
    let k0 = samples.partition_point(|s| s.t <= start) - 1;
    for k in k0..samples.len() - 1 {
        let from = samples[k].t.max(start);
        let to = samples[k + 1].t.min(end);
        if to > from {
            f(&samples[k], to.seconds_since(from))?;
        }
        if samples[k + 1].t >= end {
            break;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn s(t_ms: i64) -> ImuSample {
        ImuSample {
            t: Timestamp::from_nanos(t_ms * 1_000_000),
            accel_m_s2: Vector3::new(t_ms as f64, 0.0, 0.0),
            gyro_rad_s: Vector3::zeros(),
        }
    }

    fn pieces(samples: &[ImuSample], a: i64, b: i64) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        for_each_piece(
            samples,
            Timestamp::from_nanos(a * 1_000_000),
            Timestamp::from_nanos(b * 1_000_000),
            |x, dt| {
                out.push((x.accel_m_s2.x, dt));
                Ok(())
            },
        )
        .expect("covered");
        out
    }

    #[test]
    fn ends_between_samples_split_the_straddling_samples() {
        let samples: Vec<_> = [0, 10, 20, 30].into_iter().map(s).collect();
        let close = |got: Vec<(f64, f64)>, want: &[(f64, f64)]| {
            assert_eq!(got.len(), want.len(), "{got:?}");
            for (g, w) in got.iter().zip(want) {
                assert_eq!(g.0, w.0);
                assert!((g.1 - w.1).abs() < 1e-15, "{got:?}");
            }
        };
        close(pieces(&samples, 5, 25), &[(0.0, 0.005), (10.0, 0.010), (20.0, 0.005)]);
        close(pieces(&samples, 10, 20), &[(10.0, 0.010)]);
        close(pieces(&samples, 0, 30), &[(0.0, 0.01), (10.0, 0.01), (20.0, 0.01)]);
        close(pieces(&samples, 12, 18), &[(10.0, 0.006)]);
        close(pieces(&samples, 29, 30), &[(20.0, 0.001)]);
    }

    #[test]
    fn uncovered_reversed_and_unsorted_intervals_are_errors() {
        let samples: Vec<_> = [0, 10, 20].into_iter().map(s).collect();
        let t = |ms: i64| Timestamp::from_nanos(ms * 1_000_000);
        let run = |v: &[ImuSample], a, b| for_each_piece(v, t(a), t(b), |_, _| Ok(()));
        assert!(matches!(run(&samples, 5, 25), Err(PreintError::NotCovered { .. })));
        assert!(matches!(run(&samples, -1, 5), Err(PreintError::NotCovered { .. })));
        assert!(matches!(run(&samples, 5, 5), Err(PreintError::EmptyInterval { .. })));
        assert!(matches!(run(&[], 5, 6), Err(PreintError::NoSamples { .. })));
        let unsorted = vec![s(0), s(10), s(10), s(20)];
        assert!(matches!(
            run(&unsorted, 0, 20),
            Err(PreintError::NonIncreasingTime { index: 2, prev_index: 1, .. })
        ));
        let mut nan = samples.clone();
        nan[1].gyro_rad_s.y = f64::NAN;
        assert!(matches!(run(&nan, 0, 20), Err(PreintError::NonFiniteSample { index: 1, .. })));
        assert!(matches!(
            for_each_row(&samples[..1], |_, _| Ok(())),
            Err(PreintError::NoSamples { .. })
        ));
    }
}
