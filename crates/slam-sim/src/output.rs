//! The dataset folder (README.md, "Folder format"): buffered writers, shortest round-trip
//! floats (zmij), exact decimal times.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde_json::{Value, json};
use slam_core::{Measurement, Timestamp};

use crate::Simulation;
use crate::error::SimError;
use crate::lidar::Return;
use crate::world::{AgentKind, Hit, LandmarkKind, SegmentKind};

/// What was written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// LiDAR sweeps.
    pub scans: usize,
    /// LiDAR beams (rows of `scans.csv`).
    pub beams: usize,
    /// IMU samples.
    pub imu_samples: usize,
    /// Odometry readings.
    pub odometry_samples: usize,
    /// Detections (including clutter).
    pub detections: usize,
    /// Simulated time (s).
    pub duration_s: f64,
}

/// A CSV writer with a fast float formatter, into a file or into memory.
struct Csv<W: Write> {
    path: PathBuf,
    out: W,
    floats: zmij::Buffer,
    line: Vec<u8>,
}

impl Csv<BufWriter<File>> {
    fn create(dir: &Path, name: &str, header: &str) -> Result<Self, SimError> {
        let path = dir.join(name);
        let file =
            File::create(&path).map_err(|source| SimError::Io { path: path.clone(), source })?;
        let mut csv = Csv {
            path,
            out: BufWriter::with_capacity(1 << 20, file),
            floats: zmij::Buffer::new(),
            line: Vec::with_capacity(256),
        };
        csv.line.extend_from_slice(header.as_bytes());
        csv.end()?;
        Ok(csv)
    }
    /// Appends rows formatted elsewhere.
    fn raw(&mut self, bytes: &[u8]) -> Result<(), SimError> {
        self.out.write_all(bytes).map_err(|source| SimError::Io { path: self.path.clone(), source })
    }
}

impl Csv<Vec<u8>> {
    /// Rows formatted in memory (the sweeps, formatted in parallel).
    fn memory(capacity: usize) -> Self {
        Csv {
            path: PathBuf::new(),
            out: Vec::with_capacity(capacity),
            floats: zmij::Buffer::new(),
            line: Vec::with_capacity(256),
        }
    }
}

impl<W: Write> Csv<W> {
    fn f(&mut self, v: f64) -> &mut Self {
        let v = if v == 0.0 { 0.0 } else { v }; // no "-0.0"
        self.line.extend_from_slice(self.floats.format(v).as_bytes());
        self
    }
    fn s(&mut self, text: &str) -> &mut Self {
        self.line.extend_from_slice(text.as_bytes());
        self
    }
    fn i(&mut self, v: i64) -> &mut Self {
        let mut digits = [0u8; 20];
        let mut n = v.unsigned_abs();
        let mut k = digits.len();
        loop {
            k -= 1;
            digits[k] = b'0' + (n % 10) as u8;
            n /= 10;
            if n == 0 {
                break;
            }
        }
        if v < 0 {
            self.line.push(b'-');
        }
        self.line.extend_from_slice(&digits[k..]);
        self
    }
    /// Seconds with exactly nine decimals (the integer nanoseconds, exactly).
    fn t(&mut self, t: Timestamp) -> &mut Self {
        let ns = t.as_nanos();
        let (whole, frac) = (ns.div_euclid(1_000_000_000), ns.rem_euclid(1_000_000_000));
        self.i(whole);
        self.line.push(b'.');
        let mut digits = [b'0'; 9];
        let mut n = frac;
        for k in (0..9).rev() {
            digits[k] = b'0' + (n % 10) as u8;
            n /= 10;
        }
        self.line.extend_from_slice(&digits);
        self
    }
    fn c(&mut self) -> &mut Self {
        self.line.push(b',');
        self
    }
    fn sep(&mut self, b: u8) -> &mut Self {
        self.line.push(b);
        self
    }
    fn end(&mut self) -> Result<(), SimError> {
        self.line.push(b'\n');
        let r = self.out.write_all(&self.line);
        self.line.clear();
        r.map_err(|source| SimError::Io { path: self.path.clone(), source })
    }
    fn finish(mut self) -> Result<(), SimError> {
        self.out.flush().map_err(|source| SimError::Io { path: self.path.clone(), source })
    }
}

fn write_json(dir: &Path, name: &str, value: &Value) -> Result<(), SimError> {
    let path = dir.join(name);
    let mut text = serde_json::to_string_pretty(value).unwrap_or_default();
    text.push('\n');
    std::fs::write(&path, text).map_err(|source| SimError::Io { path, source })
}

fn object_id(hit: Hit) -> String {
    match hit {
        Hit::Nothing => String::new(),
        Hit::Segment(i) => format!("w{i}"),
        Hit::Landmark(i) => format!("l{i}"),
        Hit::Agent(i) => format!("a{i}"),
    }
}

fn world_json(sim: &Simulation) -> Value {
    let w = sim.world();
    let route = sim.route();
    json!({
        "format": "slam-sim world 1",
        "frame": "world: x east, y north, z up (m); object ids are those of scans.csv",
        "segments": w.segments.iter().enumerate().map(|(i, s)| json!({
            "id": format!("w{i}"), "kind": match s.kind { SegmentKind::Wall => "wall", SegmentKind::Door => "door" },
            "a": [s.a.x, s.a.y], "b": [s.b.x, s.b.y]})).collect::<Vec<_>>(),
        "landmarks": w.landmarks.iter().enumerate().map(|(i, l)| json!({
            "id": format!("l{i}"), "kind": match l.kind { LandmarkKind::Pole => "pole", LandmarkKind::Tree => "tree" },
            "center": [l.center.x, l.center.y], "radius_m": l.radius_m})).collect::<Vec<_>>(),
        "agents": w.agents.iter().enumerate().map(|(i, a)| json!({
            "id": format!("a{i}"), "kind": match a.kind { AgentKind::Pedestrian => "pedestrian", AgentKind::Cart => "cart" },
            "radius_m": a.radius_m,
            "motion": "p(t) = center + (A_x sin(w_x t + phi_x), A_y sin(w_y t + phi_y)), t in s",
            "center": [a.center.x, a.center.y], "amplitude_m": [a.amplitude_m.x, a.amplitude_m.y],
            "omega_rad_s": [a.omega_rad_s.x, a.omega_rad_s.y], "phase_rad": [a.phase_rad.x, a.phase_rad.y]})).collect::<Vec<_>>(),
        "route": {
            "waypoints": route.waypoints().iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
            "speed_m_s": route.speed_m_s(),
            "blend_half_s": route.blend_half_s(),
            "period_s": route.period_s(),
            "blend": "septic smoothstep corner blend, see slam-sim's route module",
        },
    })
}

fn meta_json(sim: &Simulation, summary: &Summary) -> Value {
    let c = sim.config();
    let (l, m, o, d) = (&c.lidar, &c.imu, &c.odometry, &c.detector);
    json!({
        "format": "slam-sim 1",
        "scenario": c.scenario.name(),
        "seed": c.seed,
        "duration_s": c.duration_s,
        "scans": summary.scans, "beams": summary.beams, "imu_samples": summary.imu_samples,
        "odometry_samples": summary.odometry_samples, "detections": summary.detections,
        "frames": "world Z-up; body = LiDAR = IMU frame at the base origin, x forward, z up; roll = pitch = 0",
        "time": "seconds with nine decimals (exact integer nanoseconds), from 0",
        "lidar": {"rate_hz": l.rate_hz, "n_beams": l.n_beams, "bearing_rad": "-pi + 2 pi k / n_beams",
            "beam_time": "t0 + round(k / (n_beams rate_hz) in ns)",
            "max_range_m": l.max_range_m, "range_sigma_m": l.range_sigma_m, "range_resolution_m": l.range_resolution_m,
            "dropout_probability": l.dropout_probability},
        "imu": {"rate_hz": m.rate_hz, "part": "Analog Devices ADIS16448 (EuRoC calibration)",
            "accel_noise_density": m.accel_noise_density, "gyro_noise_density": m.gyro_noise_density,
            "accel_bias_random_walk": m.accel_bias_random_walk, "gyro_bias_random_walk": m.gyro_bias_random_walk,
            "accel_bias_initial_sigma_m_s2": m.accel_bias_initial_sigma_m_s2, "gyro_bias_initial_sigma_rad_s": m.gyro_bias_initial_sigma_rad_s,
            "gravity_m_s2": [0.0, 0.0, -m.gravity_m_s2], "accel": "specific force"},
        "odometry": {"rate_hz": o.rate_hz, "speed_scale_error": o.speed_scale_error, "yaw_rate_scale_error": o.yaw_rate_scale_error,
            "speed_sigma_m_s": o.speed_sigma_m_s, "yaw_rate_sigma_rad_s": o.yaw_rate_sigma_rad_s,
            "slip_rate_hz": o.slip_rate_hz, "slip_duration_s": o.slip_duration_s, "slip_fraction": o.slip_fraction},
        "detector": {"rate_hz": d.rate_hz, "max_range_m": d.max_range_m, "detection_probability": d.detection_probability,
            "range_sigma_m": d.range_sigma_m, "bearing_sigma_rad": d.bearing_sigma_rad, "diameter_sigma_m": d.diameter_sigma_m,
            "clutter_rate": d.clutter_rate},
    })
}

/// A sweep's beam count and its rows of `scans.csv`, `sweeps.csv` and `agents.csv`.
type FormattedSweep = (usize, [Vec<u8>; 3]);

/// Sweep `index` as rows of `scans.csv`, `sweeps.csv` and `agents.csv`, and its beam count.
fn format_sweep(
    sim: &Simulation,
    index: usize,
    ids: &[String],
) -> Result<(usize, [Vec<u8>; 3]), SimError> {
    let sweep = sim.sweep(index)?;
    let mut scans = Csv::memory(sweep.beams.len() * 32);
    let mut sweeps = Csv::memory(256);
    let mut agents = Csv::memory(64 * sim.world().agents.len());
    for (k, b) in sweep.beams.iter().enumerate() {
        scans.t(b.t).c().i(k as i64).c();
        match b.measured {
            Return::Range(r) => scans.f(r),
            Return::NoReturn => scans.s("inf"),
            Return::Dropout => scans.s("nan"),
        };
        scans.c().s(match b.hit {
            Hit::Nothing => "n",
            Hit::Segment(_) | Hit::Landmark(_) => "s",
            Hit::Agent(_) => "m",
        });
        scans.c();
        match b.hit {
            Hit::Segment(i) => scans.s(&ids[i as usize]),
            other => scans.s(&object_id(other)),
        };
        scans.end()?;
    }
    let (first, last) = (sweep.beams[0].t, sweep.beams[sweep.beams.len() - 1].t);
    let (a, b) =
        (sim.route().state_at(first).world_from_body, sim.route().state_at(last).world_from_body);
    sweeps.i(index as i64).c().t(first).c().t(last).c();
    sweeps.f(a.translation().x).c().f(a.translation().y).c().f(a.angle_rad()).c();
    sweeps.f(b.translation().x).c().f(b.translation().y).c().f(b.angle_rad()).end()?;
    let t_s = first.as_secs_f64();
    for (i, agent) in sim.world().agents.iter().enumerate() {
        let (p, v) = (agent.position_at(t_s), agent.velocity_at(t_s));
        agents.t(first).c().i(i as i64).c().f(p.x).c().f(p.y).c().f(v.x).c().f(v.y).end()?;
    }
    Ok((sweep.beams.len(), [scans.out, sweeps.out, agents.out]))
}

/// Writes every file of the folder format.
pub(crate) fn write_dataset(sim: &Simulation, dir: &Path) -> Result<Summary, SimError> {
    std::fs::create_dir_all(dir)
        .map_err(|source| SimError::Io { path: dir.to_path_buf(), source })?;
    let n_sweeps = sim.n_sweeps();
    let mut beams = 0;
    let mut scans = Csv::create(dir, "scans.csv", "t,beam,range,hit_kind,object")?;
    let mut sweeps = Csv::create(
        dir,
        "sweeps.csv",
        "sweep,t_start,t_end,x_start,y_start,yaw_start,x_end,y_end,yaw_end",
    )?;
    let mut agents = Csv::create(dir, "agents.csv", "t,agent,x,y,vx,vy")?;
    let ids: Vec<String> =
        (0..sim.world().segments.len()).map(|i| object_id(Hit::Segment(i as u32))).collect();
    // Sweeps are simulated and formatted in parallel, in chunks, and written in order: each
    // sweep draws from its own stream, so the bytes do not depend on the thread count.
    const CHUNK: usize = 64;
    for chunk_start in (0..n_sweeps).step_by(CHUNK) {
        let chunk_end = (chunk_start + CHUNK).min(n_sweeps);
        let formatted: Vec<Result<FormattedSweep, SimError>> = (chunk_start..chunk_end)
            .into_par_iter()
            .map(|index| format_sweep(sim, index, &ids))
            .collect();
        for item in formatted {
            let (n_beams, [rows, sweep_row, agent_rows]) = item?;
            beams += n_beams;
            scans.raw(&rows)?;
            sweeps.raw(&sweep_row)?;
            agents.raw(&agent_rows)?;
        }
    }
    scans.finish()?;
    sweeps.finish()?;
    agents.finish()?;

    let imu = sim.imu();
    let mut imu_csv = Csv::create(dir, "imu.csv", "t,ax,ay,az,gx,gy,gz")?;
    let mut gt =
        Csv::create(dir, "groundtruth.csv", "t,x,y,yaw,vx,vy,ax,ay,wz,bax,bay,baz,bgx,bgy,bgz")?;
    let mut tum = Csv::create(
        dir,
        "groundtruth.tum",
        "# t x y z qx qy qz qw (world_from_body at the IMU times)",
    )?;
    for ((s, st), b) in imu.samples.iter().zip(&imu.states).zip(&imu.biases) {
        imu_csv.t(s.t);
        for v in s.accel_m_s2.iter().chain(s.gyro_rad_s.iter()) {
            imu_csv.c().f(*v);
        }
        imu_csv.end()?;
        let pose = &st.world_from_body;
        let (x, y, yaw) = (pose.translation().x, pose.translation().y, pose.angle_rad());
        gt.t(st.t).c().f(x).c().f(y).c().f(yaw).c();
        gt.f(st.velocity_in_world_m_s.x).c().f(st.velocity_in_world_m_s.y).c();
        gt.f(st.accel_in_world_m_s2.x).c().f(st.accel_in_world_m_s2.y).c().f(st.yaw_rate_rad_s);
        for v in b.accel_m_s2.iter().chain(b.gyro_rad_s.iter()) {
            gt.c().f(*v);
        }
        gt.end()?;
        let (qz, qw) = ((0.5 * yaw).sin(), (0.5 * yaw).cos());
        tum.t(st.t)
            .sep(b' ')
            .f(x)
            .sep(b' ')
            .f(y)
            .sep(b' ')
            .s("0 0 0 ")
            .f(qz)
            .sep(b' ')
            .f(qw)
            .end()?;
    }
    imu_csv.finish()?;
    gt.finish()?;
    tum.finish()?;

    let odometry = sim.odometry();
    let mut odo =
        Csv::create(dir, "odometry.csv", "t,x,y,yaw,v,w,slipping,true_x,true_y,true_yaw")?;
    for r in &odometry {
        let o = &r.odometry;
        let tp = &r.state.world_from_body;
        odo.t(o.t)
            .c()
            .f(o.odom_from_base.translation().x)
            .c()
            .f(o.odom_from_base.translation().y)
            .c();
        odo.f(o.odom_from_base.angle_rad()).c().f(o.forward_m_s).c().f(o.yaw_rate_rad_s).c();
        odo.i(i64::from(r.slipping))
            .c()
            .f(tp.translation().x)
            .c()
            .f(tp.translation().y)
            .c()
            .f(tp.angle_rad())
            .end()?;
    }
    odo.finish()?;

    let detections = sim.detections()?;
    let mut det = Csv::create(dir, "detections.csv", "t,range,bearing,diameter,landmark")?;
    for r in &detections {
        if let Measurement::RangeBearing { range_m, bearing_rad, .. } = r.detection.measurement {
            det.t(r.detection.t)
                .c()
                .f(range_m)
                .c()
                .f(bearing_rad)
                .c()
                .f(r.detection.extent_m.unwrap_or(0.0))
                .c();
            det.i(r.landmark.map_or(-1, i64::from)).end()?;
        }
    }
    det.finish()?;

    let summary = Summary {
        scans: n_sweeps,
        beams,
        imu_samples: imu.samples.len(),
        odometry_samples: odometry.len(),
        detections: detections.len(),
        duration_s: sim.config().duration_s,
    };
    write_json(dir, "world.json", &world_json(sim))?;
    write_json(dir, "meta.json", &meta_json(sim, &summary))?;
    Ok(summary)
}
