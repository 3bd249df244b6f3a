//! Seeded random streams: one ChaCha8 stream per purpose (and per sweep), so every draw is
//! fixed by the seed whatever the order or thread the streams are consumed in.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Stream of the world's random layout (trees, agents).
pub(crate) const STREAM_WORLD: u64 = 1;
/// Stream of the IMU noise and bias walk.
pub(crate) const STREAM_IMU: u64 = 2;
/// Stream of the odometry noise and slips.
pub(crate) const STREAM_ODOMETRY: u64 = 3;
/// Stream of the detector.
pub(crate) const STREAM_DETECTOR: u64 = 4;
/// First stream of the LiDAR sweeps (sweep `i` uses `STREAM_LIDAR + i`).
pub(crate) const STREAM_LIDAR: u64 = 1 << 32;

/// The random stream `stream` of `seed`.
pub(crate) fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// A standard normal draw (Box–Muller, cosine branch).
pub(crate) fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    gaussian_from(gaussian_uniforms(rng))
}

/// The two uniforms a [`gaussian`] draw consumes (`u1` in (0, 1], `u2` in [0, 1)).
pub(crate) fn gaussian_uniforms(rng: &mut ChaCha8Rng) -> (f64, f64) {
    (1.0 - rng.random::<f64>(), rng.random())
}

/// Box–Muller's cosine branch of two uniforms.
pub(crate) fn gaussian_from((u1, u2): (f64, f64)) -> f64 {
    (-2.0 * u1.ln()).sqrt() * (core::f64::consts::TAU * u2).cos()
}

/// A uniform draw in `[lo, hi)`.
pub(crate) fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// A Poisson draw with mean `lambda` (Knuth's product method; `lambda` ≤ 1000 by validation).
pub(crate) fn poisson(rng: &mut ChaCha8Rng, lambda: f64) -> usize {
    if lambda <= 0.0 {
        return 0;
    }
    // Split large means so that exp(−λ) does not underflow.
    let mut remaining = lambda;
    let mut count = 0;
    while remaining > 0.0 {
        let chunk = remaining.min(30.0);
        remaining -= chunk;
        let limit = (-chunk).exp();
        let mut p = rng.random::<f64>();
        while p > limit {
            count += 1;
            p *= rng.random::<f64>();
        }
    }
    count
}
