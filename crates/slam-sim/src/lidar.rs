//! The rotating 2D LiDAR: every beam fired at its own time from the robot's pose then, against
//! the agents where they are then (the sweep is distorted by both motions).

use core::f64::consts::{PI, TAU};

use nalgebra::{Point2, Point3, Vector2};
use slam_core::{TimedPoint, TimedScan, Timestamp};

use crate::config::LidarConfig;
use crate::error::SimError;
use crate::noise;
use crate::route::Route;
use crate::world::{Hit, World, ray_circle, ray_segment};

/// What the sensor reported for one beam.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Return {
    /// A range (m), noisy and quantised.
    Range(f64),
    /// Nothing within the maximum range.
    NoReturn,
    /// The beam hit something but returned nothing (a dropout).
    Dropout,
}

/// One beam: its time and bearing, what it reported and the truth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Beam {
    /// Firing time.
    pub t: Timestamp,
    /// Bearing in the sensor frame (rad), `−π + 2πk/N`.
    pub bearing_rad: f64,
    /// What was reported.
    pub measured: Return,
    /// Noise-free range to the nearest surface (∞ if none within the maximum range).
    pub true_range_m: f64,
    /// What the beam hit (`Nothing` beyond the maximum range).
    pub hit: Hit,
}

/// One sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    /// Index of the sweep.
    pub index: usize,
    /// Time of beam 0.
    pub t_start: Timestamp,
    /// The beams in firing order.
    pub beams: Vec<Beam>,
}

impl Sweep {
    /// The reported ranges as a slam-core scan (points in the sensor frame at each beam's
    /// time, `z = 0`), stamped with the sweep start; no-returns and dropouts are left out.
    pub fn to_timed_scan(&self) -> Result<TimedScan, SimError> {
        let points = self
            .beams
            .iter()
            .filter_map(|b| match b.measured {
                Return::Range(r) => Some(TimedPoint {
                    t: b.t,
                    p_in_sensor: Point3::new(r * b.bearing_rad.cos(), r * b.bearing_rad.sin(), 0.0),
                }),
                _ => None,
            })
            .collect();
        Ok(TimedScan::new(self.t_start, points)?)
    }
}

/// Objects that may be hit in one sweep, binned by world direction from the sweep's midpoint.
pub(crate) struct SweepCuller {
    bins: Vec<Vec<Hit>>,
}

const N_BINS: usize = 1024;

fn bin_of(angle: f64) -> usize {
    let a = (angle + PI).rem_euclid(TAU);
    ((a / TAU * N_BINS as f64) as usize).min(N_BINS - 1)
}

impl SweepCuller {
    fn add_all(&mut self, hit: Hit) {
        for b in &mut self.bins {
            b.push(hit);
        }
    }
    /// Adds `hit` to the bins of the arc `[mid − half, mid + half]` (`half < π`).
    fn add_arc(&mut self, mid: f64, half: f64, hit: Hit) {
        if half >= PI {
            self.add_all(hit);
            return;
        }
        let lo = bin_of(mid - half);
        let hi = bin_of(mid + half);
        let mut k = lo;
        loop {
            self.bins[k].push(hit);
            if k == hi {
                break;
            }
            k = (k + 1) % N_BINS;
        }
    }

    /// Conservative bins for a sweep whose origins all lie within `delta` of `center` and
    /// whose agents all lie within their radius plus `agent_motion(i)` of `agent_centers[i]`:
    /// seen from any such origin, an object's directions lie within its arc from `center`
    /// widened by `asin(delta / distance)`.
    fn new(
        world: &World,
        center: &Point2<f64>,
        delta: f64,
        max_range: f64,
        agents: &[(Point2<f64>, f64)],
    ) -> Self {
        let mut culler = SweepCuller { bins: vec![Vec::new(); N_BINS] };
        let near = 2.0 * delta + 1e-3;
        for (i, s) in world.segments.iter().enumerate() {
            let hit = Hit::Segment(i as u32);
            let e = s.b - s.a;
            let u = ((center - s.a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
            let d_min = (center - (s.a + e * u)).norm();
            if d_min > max_range + delta {
                continue;
            }
            if d_min <= near {
                culler.add_all(hit);
                continue;
            }
            let va = s.a - center;
            let vb = s.b - center;
            let aa = va.y.atan2(va.x);
            let ab = vb.y.atan2(vb.x);
            let span = (ab - aa + PI).rem_euclid(TAU) - PI; // signed, |span| < π
            let mid = aa + 0.5 * span;
            let half = 0.5 * span.abs() + (delta / d_min).asin() + 1e-9;
            culler.add_arc(mid, half, hit);
        }
        let add_circle = |culler: &mut SweepCuller, c: &Point2<f64>, radius: f64, hit: Hit| {
            let v = c - center;
            let d = v.norm();
            if d - radius > max_range + delta {
                return;
            }
            if d - radius <= near {
                culler.add_all(hit);
                return;
            }
            let half = (radius / d).asin() + (delta / (d - radius)).asin() + 1e-9;
            culler.add_arc(v.y.atan2(v.x), half, hit);
        };
        for (i, l) in world.landmarks.iter().enumerate() {
            add_circle(&mut culler, &l.center, l.radius_m, Hit::Landmark(i as u32));
        }
        for (i, (c, r)) in agents.iter().enumerate() {
            add_circle(&mut culler, c, *r, Hit::Agent(i as u32));
        }
        culler
    }
}

/// Nearest hit among `candidates` of the ray from `o` along `d` at time `t_s`.
fn cast_candidates(
    world: &World,
    candidates: &[Hit],
    o: &Point2<f64>,
    d: &Vector2<f64>,
    t_s: f64,
) -> (f64, Hit) {
    let mut best = (f64::INFINITY, Hit::Nothing);
    for &hit in candidates {
        let r = match hit {
            Hit::Segment(i) => {
                let s = &world.segments[i as usize];
                ray_segment(o, d, &s.a, &s.b)
            }
            Hit::Landmark(i) => {
                let l = &world.landmarks[i as usize];
                ray_circle(o, d, &l.center, l.radius_m)
            }
            Hit::Agent(i) => {
                let a = &world.agents[i as usize];
                ray_circle(o, d, &a.position_at(t_s), a.radius_m)
            }
            Hit::Nothing => None,
        };
        if let Some(r) = r
            && r < best.0
        {
            best = (r, hit);
        }
    }
    best
}

/// Firing time of beam `k` of the sweep starting at `t0_ns`.
pub(crate) fn beam_time(t0_ns: i64, k: usize, n_beams: usize, rate_hz: f64) -> Timestamp {
    Timestamp::from_nanos(t0_ns + (k as f64 * 1e9 / (n_beams as f64 * rate_hz)).round() as i64)
}

/// Sweep `index` (starting at `index / rate`), its noise drawn from the sweep's own stream.
pub(crate) fn simulate_sweep(
    world: &World,
    route: &Route,
    robot_speed_bound: f64,
    cfg: &LidarConfig,
    seed: u64,
    index: usize,
) -> Sweep {
    let n = cfg.n_beams;
    let t0_ns = (index as f64 * 1e9 / cfg.rate_hz).round() as i64;
    let period_s = 1.0 / cfg.rate_hz;
    let mid_s = t0_ns as f64 * 1e-9 + 0.5 * period_s;
    let (center, _, _) = route.kinematics(mid_s);
    let delta = robot_speed_bound * 0.5 * period_s * 1.05 + 1e-6;
    let agents: Vec<(Point2<f64>, f64)> = world
        .agents
        .iter()
        .map(|a| {
            (a.position_at(mid_s), a.radius_m + a.max_speed_m_s() * 0.5 * period_s * 1.05 + 1e-6)
        })
        .collect();
    let culler = SweepCuller::new(world, &center, delta, cfg.max_range_m, &agents);
    let mut rng = noise::stream(seed, noise::STREAM_LIDAR + index as u64);
    let beams = (0..n)
        .map(|k| {
            let t = beam_time(t0_ns, k, n, cfg.rate_hz);
            let t_s = t.as_secs_f64();
            let state = route.state_at(t);
            let bearing_rad = -PI + TAU * k as f64 / n as f64;
            let pose = state.world_from_body;
            let world_angle = pose.angle_rad() + bearing_rad;
            let d = Vector2::new(world_angle.cos(), world_angle.sin());
            let o = Point2::from(*pose.translation());
            let (mut r, mut hit) =
                cast_candidates(world, &culler.bins[bin_of(world_angle)], &o, &d, t_s);
            if r > cfg.max_range_m {
                r = f64::INFINITY;
                hit = Hit::Nothing;
            }
            // The draws are made for every beam so that one beam's outcome never shifts
            // another's noise; the Gaussian is only transformed when it is used.
            let uniforms = noise::gaussian_uniforms(&mut rng);
            let drop = rand::Rng::random::<f64>(&mut rng) < cfg.dropout_probability;
            let measured = if hit == Hit::Nothing {
                Return::NoReturn
            } else if drop {
                Return::Dropout
            } else {
                let z = noise::gaussian_from(uniforms);
                let noisy = (r + cfg.range_sigma_m * z).max(0.0);
                let q = cfg.range_resolution_m;
                // Divide by the exact integer steps per metre so 1 mm steps print as "12.346".
                let steps = 1.0 / q;
                Return::Range(if q > 0.0 { (noisy * steps).round() / steps } else { noisy })
            };
            Beam { t, bearing_rad, measured, true_range_m: r, hit }
        })
        .collect();
    Sweep { index, t_start: Timestamp::from_nanos(t0_ns), beams }
}
