//! `slam-sim` output folders (`slam sim --out DIR`; the format is documented in
//! `crates/slam-sim/README.md`, "Folder format"), as streaming records, in memory
//! ([`SimFolder`]) and as a [`SensorEvent`] stream ([`sim_events`], [`SimFolder::events`]).
//!
//! Read: `meta.json` (the sensor parameters), `scans.csv` (one row per beam, grouped into
//! sweeps: a sweep starts at beam 0 and has `lidar.n_beams` beams), `imu.csv`, `odometry.csv`,
//! `detections.csv`, and the ground truth `groundtruth.csv` and `sweeps.csv`
//! (`groundtruth.tum` is plain TUM: [`crate::tum::read_tum`]). `world.json` and `agents.csv`
//! are not read. Every CSV must start with its documented header.
//!
//! Events:
//! * **Scan** per sweep: the returns only (`inf` = no return within the maximum range and `nan`
//!   = dropout are left out, and counted in `beams`), each at its **own firing time**, at
//!   `r·(cos b, sin b, 0)` in the sensor frame with `b = −π + 2πk/N`; `scan.stamp` is the time
//!   of the sweep's **last beam** (when a driver would publish it), so every IMU sample of the
//!   sweep comes before it in the stream; `base_from_sensor` is the identity (body = LiDAR =
//!   IMU frame); `max_range_m` from `meta.json`; no `odom_from_base`.
//! * **Imu** per row of `imu.csv`, **Odometry** per row of `odometry.csv` (its odometry-frame
//!   pose and `v`, `w`).
//! * **Detections** per detector frame: the frames are at `round(k·10⁹/rate)` ns for
//!   `k = 0 … ⌈duration·rate⌉ − 1` (the simulator's sample times), so a frame in which nothing
//!   was detected is an **empty** set; a row at any other time is an error. Covariance
//!   `diag(σ_r², σ_b²)` from `meta.json`, `extent_m` the diameter; the landmark index (the truth)
//!   stays in the records.
//!
//! Ties in time: IMU, then odometry, then the scan, then detections.

use std::f64::consts::PI;
use std::io::BufRead;
use std::path::{Path, PathBuf};

use slam_core::nalgebra::{Point3, Vector2, Vector3};
use slam_core::{
    ImuBias, LieGroup, ScanEvent, Se2, Se3, SensorEvent, TimedPoint, TimedScan, Timestamp,
    WheelOdometry,
};

use crate::error::{DatasetError, malformed};
use crate::frames::range_bearing;
use crate::imu_csv::{ImuCsvReader, ImuRecord};
use crate::source::{Lines, TextSource, open_text, read_text};
use crate::stream::{EventStream, Merged, sort_events};
use crate::text::{number, seconds};

/// The parts of `meta.json` the reader uses.
#[derive(Clone, Debug, PartialEq)]
pub struct SimMeta {
    /// `format` (`"slam-sim 1"`).
    pub format: String,
    /// `scenario`.
    pub scenario: String,
    /// `seed`.
    pub seed: u64,
    /// `duration_s`.
    pub duration_s: f64,
    /// `lidar.n_beams`.
    pub n_beams: usize,
    /// `lidar.rate_hz`.
    pub lidar_rate_hz: f64,
    /// `lidar.max_range_m`.
    pub max_range_m: f64,
    /// `detector.rate_hz`.
    pub detector_rate_hz: f64,
    /// `detector.range_sigma_m`.
    pub detector_range_sigma_m: f64,
    /// `detector.bearing_sigma_rad`.
    pub detector_bearing_sigma_rad: f64,
}

impl SimMeta {
    /// Parses `meta.json` text.
    pub fn parse(text: &str, file: &str) -> Result<Self, DatasetError> {
        let v: serde_json::Value = serde_json::from_str(text)
            .map_err(|e| malformed(file, e.line(), format!("not JSON: {e}"), ""))?;
        let bad = |key: &str, want: &str| {
            malformed(file, 0, format!("key `{key}` is missing or not {want}"), "")
        };
        let num = |path: &[&str]| -> Result<f64, DatasetError> {
            let mut x = &v;
            for k in path {
                x = x.get(k).ok_or_else(|| bad(&path.join("."), "a number"))?;
            }
            x.as_f64().filter(|f| f.is_finite()).ok_or_else(|| bad(&path.join("."), "a number"))
        };
        let text_of = |key: &str| -> Result<String, DatasetError> {
            v.get(key)
                .and_then(|s| s.as_str())
                .map(str::to_owned)
                .ok_or_else(|| bad(key, "a string"))
        };
        let format = text_of("format")?;
        if !format.starts_with("slam-sim") {
            return Err(malformed(file, 0, format!("format `{format}` is not slam-sim's"), ""));
        }
        let n_beams = num(&["lidar", "n_beams"])?;
        if !(n_beams >= 1.0 && n_beams.fract() == 0.0 && n_beams <= 1e9) {
            return Err(bad("lidar.n_beams", "a positive integer"));
        }
        let positive = |x: f64, key: &str| {
            if x > 0.0 { Ok(x) } else { Err(bad(key, "positive")) }
        };
        Ok(Self {
            format,
            scenario: text_of("scenario")?,
            seed: v
                .get("seed")
                .and_then(|s| s.as_u64())
                .ok_or_else(|| bad("seed", "an integer"))?,
            duration_s: positive(num(&["duration_s"])?, "duration_s")?,
            n_beams: n_beams as usize,
            lidar_rate_hz: positive(num(&["lidar", "rate_hz"])?, "lidar.rate_hz")?,
            max_range_m: positive(num(&["lidar", "max_range_m"])?, "lidar.max_range_m")?,
            detector_rate_hz: positive(num(&["detector", "rate_hz"])?, "detector.rate_hz")?,
            detector_range_sigma_m: positive(
                num(&["detector", "range_sigma_m"])?,
                "detector.range_sigma_m",
            )?,
            detector_bearing_sigma_rad: positive(
                num(&["detector", "bearing_sigma_rad"])?,
                "detector.bearing_sigma_rad",
            )?,
        })
    }

    /// Reads `meta.json`.
    pub fn read(path: &Path) -> Result<Self, DatasetError> {
        Self::parse(&read_text(path)?, &path.display().to_string())
    }

    /// The detector's frame times (the simulator's sample times).
    pub fn detector_frames(&self) -> impl Iterator<Item = Timestamp> + use<> {
        let rate = self.detector_rate_hz;
        let n = (self.duration_s * rate - 1e-9).ceil().max(0.0) as usize;
        (0..n).map(move |k| Timestamp::from_nanos((k as f64 * 1e9 / rate).round() as i64))
    }

    /// The bearing of beam `k`, `−π + 2πk/N`.
    pub fn beam_bearing(&self, k: usize) -> f64 {
        -PI + 2.0 * PI * k as f64 / self.n_beams as f64
    }
}

/// What one beam reported.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SimRange {
    /// A range (m).
    Return(f64),
    /// `inf`: nothing within the maximum range.
    NoReturn,
    /// `nan`: a dropout.
    Dropout,
}

/// What a beam hit (the truth).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SimObject {
    /// Nothing (`n`, empty id).
    Nothing,
    /// Wall or door segment `w<i>` (static).
    Segment(u32),
    /// Landmark `l<i>` (static).
    Landmark(u32),
    /// Agent `a<i>` (moving).
    Agent(u32),
}

impl SimObject {
    /// Whether the object moves.
    pub fn is_moving(self) -> bool {
        matches!(self, SimObject::Agent(_))
    }
}

/// A row of `scans.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimBeam {
    /// 1-based line.
    pub line: usize,
    /// Firing time.
    pub t: Timestamp,
    /// Beam index in its sweep.
    pub beam: usize,
    /// The measurement.
    pub range: SimRange,
    /// What it hit.
    pub object: SimObject,
}

/// One sweep of `scans.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct SimSweep {
    /// 0-based sweep number.
    pub index: usize,
    /// Its beams, in firing order.
    pub beams: Vec<SimBeam>,
}

impl SimSweep {
    /// The scan event (see the module documentation).
    pub fn to_scan_event(&self, meta: &SimMeta) -> ScanEvent {
        let points = self
            .beams
            .iter()
            .filter_map(|b| match b.range {
                SimRange::Return(r) => {
                    let a = meta.beam_bearing(b.beam);
                    Some(TimedPoint {
                        t: b.t,
                        p_in_sensor: Point3::new(r * a.cos(), r * a.sin(), 0.0),
                    })
                }
                _ => None,
            })
            .collect();
        let stamp = self.beams.last().map_or(Timestamp::from_nanos(0), |b| b.t);
        ScanEvent {
            scan: TimedScan { stamp, points },
            base_from_sensor: Se3::identity(),
            beams: self.beams.len(),
            max_range_m: meta.max_range_m,
            odom_from_base: None,
        }
    }
}

/// A row of `odometry.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimOdometry {
    /// 1-based line.
    pub line: usize,
    /// The reading.
    pub odometry: WheelOdometry,
    /// Whether the wheels were slipping.
    pub slipping: bool,
    /// The true world pose.
    pub true_pose: Se2,
}

/// A row of `detections.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimDetection {
    /// 1-based line.
    pub line: usize,
    /// Frame time.
    pub t: Timestamp,
    /// Range (m).
    pub range_m: f64,
    /// Bearing in the sensor frame (rad).
    pub bearing_rad: f64,
    /// Diameter (m).
    pub diameter_m: f64,
    /// The landmark detected (the truth), `None` for clutter.
    pub landmark: Option<u32>,
}

/// A row of `groundtruth.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimGroundTruth {
    /// 1-based line.
    pub line: usize,
    /// Time (an IMU time).
    pub t: Timestamp,
    /// `world_from_body`.
    pub pose: Se2,
    /// World-frame velocity (m/s).
    pub velocity_m_s: Vector2<f64>,
    /// World-frame acceleration (m/s²).
    pub accel_m_s2: Vector2<f64>,
    /// Yaw rate (rad/s).
    pub yaw_rate_rad_s: f64,
    /// The true IMU biases.
    pub bias: ImuBias,
}

/// A row of `sweeps.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimSweepTruth {
    /// 1-based line.
    pub line: usize,
    /// Sweep number.
    pub sweep: usize,
    /// Time of the first beam.
    pub t_start: Timestamp,
    /// Time of the last beam.
    pub t_end: Timestamp,
    /// True pose at the first beam.
    pub start: Se2,
    /// True pose at the last beam.
    pub end: Se2,
}

/// The context of one CSV row, for parsing its fields with errors naming the line.
pub(crate) struct Row<'a> {
    file: &'a str,
    line_no: usize,
    line: &'a str,
    fields: &'a [&'a str],
}

impl Row<'_> {
    fn t(&self, k: usize) -> Result<Timestamp, DatasetError> {
        seconds(self.file, self.line_no, self.line, k, self.fields[k])
    }
    fn f(&self, k: usize, name: &'static str) -> Result<f64, DatasetError> {
        number(self.file, self.line_no, self.line, k, name, self.fields[k])
    }
    fn int(&self, k: usize, name: &'static str) -> Result<i64, DatasetError> {
        self.fields[k].parse::<i64>().map_err(|_| {
            self.bad(format!("field {} ({name}) = `{}` is not an integer", k + 1, self.fields[k]))
        })
    }
    fn bad(&self, reason: String) -> DatasetError {
        malformed(self.file, self.line_no, reason, self.line)
    }
}

/// Rows of a CSV with a required header, parsed by `parse`.
pub(crate) struct Csv<R, T, F> {
    lines: Lines<R>,
    header: &'static str,
    seen_header: bool,
    parse: F,
    _t: std::marker::PhantomData<fn() -> T>,
}

impl<R: BufRead, T, F> Csv<R, T, F>
where
    F: FnMut(&Row<'_>) -> Result<T, DatasetError>,
{
    fn new(reader: R, file: String, header: &'static str, parse: F) -> Self {
        Self {
            lines: Lines::new(reader, file),
            header,
            seen_header: false,
            parse,
            _t: std::marker::PhantomData,
        }
    }
}

impl<R: BufRead, T, F> Iterator for Csv<R, T, F>
where
    F: FnMut(&Row<'_>) -> Result<T, DatasetError>,
{
    type Item = Result<T, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let (line_no, raw, file) = match self.lines.next_line()? {
                Ok(x) => x,
                Err(e) => return Some(Err(e)),
            };
            let line = raw.trim();
            if line.is_empty() {
                continue;
            }
            if !self.seen_header {
                self.seen_header = true;
                if line != self.header {
                    return Some(Err(malformed(
                        file,
                        line_no,
                        format!("expected the header `{}`", self.header),
                        line,
                    )));
                }
                continue;
            }
            let fields: Vec<&str> = line.split(',').collect();
            let n = self.header.split(',').count();
            if fields.len() != n {
                return Some(Err(malformed(
                    file,
                    line_no,
                    format!(
                        "expected {n} comma-separated fields ({}), found {}",
                        self.header,
                        fields.len()
                    ),
                    line,
                )));
            }
            let row = Row { file, line_no, line, fields: &fields };
            return Some((self.parse)(&row));
        }
    }
}

fn object(row: &Row<'_>) -> Result<SimObject, DatasetError> {
    let (kind, id) = (row.fields[3], row.fields[4]);
    let index = |prefix: char| -> Result<u32, DatasetError> {
        id.strip_prefix(prefix)
            .and_then(|n| n.parse().ok())
            .ok_or_else(|| row.bad(format!("object `{id}` is not `{prefix}<index>`")))
    };
    let o = match id.chars().next() {
        None => SimObject::Nothing,
        Some('w') => SimObject::Segment(index('w')?),
        Some('l') => SimObject::Landmark(index('l')?),
        Some('a') => SimObject::Agent(index('a')?),
        Some(_) => return Err(row.bad(format!("object `{id}` is not w<i>, l<i>, a<i> or empty"))),
    };
    let expected = match o {
        SimObject::Nothing => "n",
        SimObject::Segment(_) | SimObject::Landmark(_) => "s",
        SimObject::Agent(_) => "m",
    };
    if kind != expected {
        return Err(row.bad(format!(
            "hit_kind `{kind}` does not match object `{id}` (expected `{expected}`)"
        )));
    }
    Ok(o)
}

fn beam(row: &Row<'_>) -> Result<SimBeam, DatasetError> {
    let range = match row.fields[2] {
        "inf" => SimRange::NoReturn,
        "nan" => SimRange::Dropout,
        _ => {
            let r = row.f(2, "range")?;
            if r < 0.0 {
                return Err(row.bad(format!("negative range {r}")));
            }
            SimRange::Return(r)
        }
    };
    let beam = row.int(1, "beam")?;
    let beam = usize::try_from(beam).map_err(|_| row.bad(format!("negative beam index {beam}")))?;
    Ok(SimBeam { line: row.line_no, t: row.t(0)?, beam, range, object: object(row)? })
}

/// Streams `scans.csv` as sweeps: beam indices must run `0 … n_beams − 1` in each sweep and
/// times must not decrease.
pub struct SimSweepReader {
    beams: Box<dyn Iterator<Item = Result<SimBeam, DatasetError>> + Send>,
    file: String,
    n_beams: usize,
    next_index: usize,
    prev_t: Option<Timestamp>,
}

impl SimSweepReader {
    /// Reads `scans.csv` text from `reader` for sweeps of `n_beams` beams.
    pub fn new<R: BufRead + Send + 'static>(
        reader: R,
        file: impl Into<String>,
        n_beams: usize,
    ) -> Self {
        let file = file.into();
        let beams = Box::new(Csv::new(reader, file.clone(), "t,beam,range,hit_kind,object", beam));
        Self { beams, file, n_beams, next_index: 0, prev_t: None }
    }
}

impl Iterator for SimSweepReader {
    type Item = Result<SimSweep, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        let mut beams = Vec::with_capacity(self.n_beams);
        while beams.len() < self.n_beams {
            let b = match self.beams.next() {
                None if beams.is_empty() => return None,
                None => {
                    let last: &SimBeam = beams.last()?;
                    return Some(Err(malformed(
                        &self.file,
                        last.line,
                        format!(
                            "the file ends inside a sweep ({} of {} beams)",
                            beams.len(),
                            self.n_beams
                        ),
                        "",
                    )));
                }
                Some(Err(e)) => return Some(Err(e)),
                Some(Ok(b)) => b,
            };
            if b.beam != beams.len() {
                return Some(Err(malformed(
                    &self.file,
                    b.line,
                    format!(
                        "beam {} where beam {} of {} was expected",
                        b.beam,
                        beams.len(),
                        self.n_beams
                    ),
                    "",
                )));
            }
            if let Some(prev) = self.prev_t
                && b.t < prev
            {
                return Some(Err(DatasetError::NonMonotonicTime {
                    file: self.file.clone(),
                    line: b.line,
                    prev,
                    got: b.t,
                }));
            }
            self.prev_t = Some(b.t);
            beams.push(b);
        }
        let index = self.next_index;
        self.next_index += 1;
        Some(Ok(SimSweep { index, beams }))
    }
}

fn increasing(
    row: &Row<'_>,
    prev: &mut Option<Timestamp>,
    t: Timestamp,
    strict: bool,
) -> Result<(), DatasetError> {
    if let Some(p) = *prev
        && (t < p || (strict && t == p))
    {
        return Err(DatasetError::NonMonotonicTime {
            file: row.file.to_owned(),
            line: row.line_no,
            prev: p,
            got: t,
        });
    }
    *prev = Some(t);
    Ok(())
}

/// Streams `odometry.csv`.
pub fn sim_odometry_from<R: BufRead + Send>(
    reader: R,
    file: impl Into<String>,
) -> impl Iterator<Item = Result<SimOdometry, DatasetError>> + Send {
    let mut prev = None;
    Csv::new(
        reader,
        file.into(),
        "t,x,y,yaw,v,w,slipping,true_x,true_y,true_yaw",
        move |row: &Row<'_>| {
            let t = row.t(0)?;
            increasing(row, &mut prev, t, true)?;
            let slipping = match row.fields[6] {
                "0" => false,
                "1" => true,
                other => return Err(row.bad(format!("slipping = `{other}` is not 0 or 1"))),
            };
            Ok(SimOdometry {
                line: row.line_no,
                odometry: WheelOdometry {
                    t,
                    odom_from_base: Se2::new(row.f(1, "x")?, row.f(2, "y")?, row.f(3, "yaw")?),
                    forward_m_s: row.f(4, "v")?,
                    yaw_rate_rad_s: row.f(5, "w")?,
                },
                slipping,
                true_pose: Se2::new(
                    row.f(7, "true_x")?,
                    row.f(8, "true_y")?,
                    row.f(9, "true_yaw")?,
                ),
            })
        },
    )
}

/// Streams `detections.csv`.
pub fn sim_detections_from<R: BufRead + Send>(
    reader: R,
    file: impl Into<String>,
) -> impl Iterator<Item = Result<SimDetection, DatasetError>> + Send {
    let mut prev = None;
    Csv::new(reader, file.into(), "t,range,bearing,diameter,landmark", move |row: &Row<'_>| {
        let t = row.t(0)?;
        increasing(row, &mut prev, t, false)?;
        let landmark = match row.int(4, "landmark")? {
            -1 => None,
            i => Some(
                u32::try_from(i)
                    .map_err(|_| row.bad(format!("landmark {i} is not an index or -1")))?,
            ),
        };
        let range_m = row.f(1, "range")?;
        let diameter_m = row.f(3, "diameter")?;
        if range_m < 0.0 || diameter_m < 0.0 {
            return Err(row.bad(format!("a negative range ({range_m}) or diameter ({diameter_m})")));
        }
        Ok(SimDetection {
            line: row.line_no,
            t,
            range_m,
            bearing_rad: row.f(2, "bearing")?,
            diameter_m,
            landmark,
        })
    })
}

/// Streams `groundtruth.csv`.
pub fn sim_groundtruth_from<R: BufRead + Send>(
    reader: R,
    file: impl Into<String>,
) -> impl Iterator<Item = Result<SimGroundTruth, DatasetError>> + Send {
    const NAMES: [&str; 15] = [
        "t", "x", "y", "yaw", "vx", "vy", "ax", "ay", "wz", "bax", "bay", "baz", "bgx", "bgy",
        "bgz",
    ];
    let mut prev = None;
    Csv::new(
        reader,
        file.into(),
        "t,x,y,yaw,vx,vy,ax,ay,wz,bax,bay,baz,bgx,bgy,bgz",
        move |row: &Row<'_>| {
            let t = row.t(0)?;
            increasing(row, &mut prev, t, true)?;
            let mut v = [0.0; 15];
            for k in 1..15 {
                v[k] = row.f(k, NAMES[k])?;
            }
            Ok(SimGroundTruth {
                line: row.line_no,
                t,
                pose: Se2::new(v[1], v[2], v[3]),
                velocity_m_s: Vector2::new(v[4], v[5]),
                accel_m_s2: Vector2::new(v[6], v[7]),
                yaw_rate_rad_s: v[8],
                bias: ImuBias::new(
                    Vector3::new(v[9], v[10], v[11]),
                    Vector3::new(v[12], v[13], v[14]),
                ),
            })
        },
    )
}

/// Streams `sweeps.csv`.
pub fn sim_sweep_truth_from<R: BufRead + Send>(
    reader: R,
    file: impl Into<String>,
) -> impl Iterator<Item = Result<SimSweepTruth, DatasetError>> + Send {
    Csv::new(
        reader,
        file.into(),
        "sweep,t_start,t_end,x_start,y_start,yaw_start,x_end,y_end,yaw_end",
        |row: &Row<'_>| {
            let sweep = row.int(0, "sweep")?;
            Ok(SimSweepTruth {
                line: row.line_no,
                sweep: usize::try_from(sweep)
                    .map_err(|_| row.bad(format!("negative sweep {sweep}")))?,
                t_start: row.t(1)?,
                t_end: row.t(2)?,
                start: Se2::new(row.f(3, "x_start")?, row.f(4, "y_start")?, row.f(5, "yaw_start")?),
                end: Se2::new(row.f(6, "x_end")?, row.f(7, "y_end")?, row.f(8, "yaw_end")?),
            })
        },
    )
}

/// The files of a simulator folder.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SimPaths {
    /// `meta.json`.
    pub meta: PathBuf,
    /// `scans.csv`.
    pub scans: PathBuf,
    /// `imu.csv`.
    pub imu: PathBuf,
    /// `odometry.csv`.
    pub odometry: PathBuf,
    /// `detections.csv`.
    pub detections: PathBuf,
    /// `groundtruth.csv`.
    pub groundtruth: PathBuf,
    /// `sweeps.csv`.
    pub sweeps: PathBuf,
}

impl SimPaths {
    /// The files of folder `dir`.
    pub fn new(dir: &Path) -> Self {
        Self {
            meta: dir.join("meta.json"),
            scans: dir.join("scans.csv"),
            imu: dir.join("imu.csv"),
            odometry: dir.join("odometry.csv"),
            detections: dir.join("detections.csv"),
            groundtruth: dir.join("groundtruth.csv"),
            sweeps: dir.join("sweeps.csv"),
        }
    }
    /// Whether `dir` holds a simulator folder (`meta.json` and `scans.csv`).
    pub fn is_sim_folder(dir: &Path) -> bool {
        let p = Self::new(dir);
        p.meta.is_file() && p.scans.is_file()
    }
}

fn open(path: &Path) -> Result<(TextSource, String), DatasetError> {
    let (source, _) = open_text(path)?;
    Ok((source, path.display().to_string()))
}

/// Groups detection rows into the detector's frames, empty ones included.
struct DetectionFrames<I: Iterator, T> {
    rows: std::iter::Peekable<I>,
    frames: T,
    file: String,
    meta: SimMeta,
}

impl<I, T> Iterator for DetectionFrames<I, T>
where
    I: Iterator<Item = Result<SimDetection, DatasetError>>,
    T: Iterator<Item = Timestamp>,
{
    type Item = Result<SensorEvent, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(Err(_)) = self.rows.peek()
            && let Some(Err(e)) = self.rows.next()
        {
            return Some(Err(e));
        }
        let Some(t) = self.frames.next() else {
            // Rows after the last frame.
            return match self.rows.next()? {
                Err(e) => Some(Err(e)),
                Ok(d) => Some(Err(malformed(
                    &self.file,
                    d.line,
                    format!("detection at {} is after the last detector frame", d.t),
                    "",
                ))),
            };
        };
        let mut detections = Vec::new();
        while let Some(Ok(d)) = self.rows.peek() {
            if d.t > t {
                break;
            }
            let d = *d;
            self.rows.next();
            if d.t < t {
                return Some(Err(malformed(
                    &self.file,
                    d.line,
                    format!(
                        "detection at {} is not at a detector frame time (next frame {t})",
                        d.t
                    ),
                    "",
                )));
            }
            match range_bearing(
                &self.file,
                d.line,
                d.t,
                d.range_m,
                d.bearing_rad,
                self.meta.detector_range_sigma_m,
                self.meta.detector_bearing_sigma_rad,
                Some(d.diameter_m),
            ) {
                Ok(det) => detections.push(det),
                Err(e) => return Some(Err(e)),
            }
        }
        Some(Ok(SensorEvent::Detections(slam_core::DetectionSet {
            t,
            base_from_sensor: Se3::identity(),
            detections,
        })))
    }
}

fn scan_events<'a>(
    sweeps: impl Iterator<Item = Result<SimSweep, DatasetError>> + Send + 'a,
    meta: SimMeta,
) -> EventStream<'a> {
    Box::new(sweeps.map(move |s| s.map(|s| SensorEvent::Scan(s.to_scan_event(&meta)))))
}

fn detection_events<'a>(
    rows: impl Iterator<Item = Result<SimDetection, DatasetError>> + Send + 'a,
    file: String,
    meta: SimMeta,
) -> EventStream<'a> {
    let frames: Vec<Timestamp> = meta.detector_frames().collect();
    Box::new(DetectionFrames { rows: rows.peekable(), frames: frames.into_iter(), file, meta })
}

/// Streams the time-ordered events of the simulator folder `dir`.
pub fn sim_events(dir: &Path) -> Result<Merged<'static>, DatasetError> {
    let p = SimPaths::new(dir);
    let meta = SimMeta::read(&p.meta)?;
    let (imu, _) = open_text(&p.imu)?;
    let imu: EventStream<'static> = Box::new(
        ImuCsvReader::new(imu, p.imu.display().to_string())
            .map(|r| r.map(|r| SensorEvent::Imu(r.sample))),
    );
    let (odo, odo_file) = open(&p.odometry)?;
    let odometry: EventStream<'static> = Box::new(
        sim_odometry_from(odo, odo_file).map(|r| r.map(|o| SensorEvent::Odometry(o.odometry))),
    );
    let (scans, scans_file) = open(&p.scans)?;
    let scans = scan_events(SimSweepReader::new(scans, scans_file, meta.n_beams), meta.clone());
    let (det, det_file) = open(&p.detections)?;
    let detections = detection_events(sim_detections_from(det, det_file.clone()), det_file, meta);
    Ok(Merged::new(vec![imu, odometry, scans, detections]))
}

/// A simulator folder in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct SimFolder {
    /// `meta.json`.
    pub meta: SimMeta,
    /// `scans.csv`, by sweep.
    pub sweeps: Vec<SimSweep>,
    /// `imu.csv`.
    pub imu: Vec<ImuRecord>,
    /// `odometry.csv`.
    pub odometry: Vec<SimOdometry>,
    /// `detections.csv`.
    pub detections: Vec<SimDetection>,
    /// `groundtruth.csv` (empty if absent).
    pub groundtruth: Vec<SimGroundTruth>,
    /// `sweeps.csv` (empty if absent).
    pub sweep_truth: Vec<SimSweepTruth>,
    detections_file: String,
}

impl SimFolder {
    /// Reads the folder `dir`.
    pub fn read(dir: &Path) -> Result<Self, DatasetError> {
        let p = SimPaths::new(dir);
        let meta = SimMeta::read(&p.meta)?;
        let (scans, scans_file) = open(&p.scans)?;
        let (imu, imu_file) = open(&p.imu)?;
        let (odo, odo_file) = open(&p.odometry)?;
        let (det, det_file) = open(&p.detections)?;
        let groundtruth = if p.groundtruth.is_file() {
            let (gt, gt_file) = open(&p.groundtruth)?;
            sim_groundtruth_from(gt, gt_file).collect::<Result<_, _>>()?
        } else {
            Vec::new()
        };
        let sweep_truth = if p.sweeps.is_file() {
            let (sw, sw_file) = open(&p.sweeps)?;
            sim_sweep_truth_from(sw, sw_file).collect::<Result<_, _>>()?
        } else {
            Vec::new()
        };
        Ok(Self {
            sweeps: SimSweepReader::new(scans, scans_file, meta.n_beams)
                .collect::<Result<_, _>>()?,
            imu: ImuCsvReader::new(imu, imu_file).collect::<Result<_, _>>()?,
            odometry: sim_odometry_from(odo, odo_file).collect::<Result<_, _>>()?,
            detections: sim_detections_from(det, det_file.clone()).collect::<Result<_, _>>()?,
            groundtruth,
            sweep_truth,
            meta,
            detections_file: det_file,
        })
    }

    /// The events, sorted by time (ties: IMU, odometry, scan, detections).
    pub fn events(&self) -> Result<Vec<SensorEvent>, DatasetError> {
        let mut all: Vec<(usize, SensorEvent)> = Vec::new();
        all.extend(self.imu.iter().map(|r| (0, SensorEvent::Imu(r.sample))));
        all.extend(self.odometry.iter().map(|o| (1, SensorEvent::Odometry(o.odometry))));
        all.extend(self.sweeps.iter().map(|s| (2, SensorEvent::Scan(s.to_scan_event(&self.meta)))));
        let rows = self.detections.iter().map(|d| Ok(*d));
        for e in detection_events(rows, self.detections_file.clone(), self.meta.clone()) {
            all.push((3, e?));
        }
        Ok(sort_events(all))
    }
}
