//! UTIAS MR.CLAM (Dataset 1 as the shared folder holds it: robots 1-3, time-shifted to 0):
//! odometry, landmark measurements, ground truth, barcodes and landmark positions, as
//! streaming records, in memory ([`MrClam`]) and as one robot's [`SensorEvent`] stream
//! ([`mrclam_events`], [`MrClamRobot::events`]).
//!
//! | file | columns | record |
//! |---|---|---|
//! | `RobotN_Odometry.dat` | `t v ω` (m/s, rad/s) | [`MrClamOdometry`] → `Odometry` events |
//! | `RobotN_Measurement.dat` | `t barcode range bearing` (m, rad) | [`MrClamMeasurement`] → `Detections` events |
//! | `RobotN_Groundtruth.dat` | `t x y θ` (Vicon; m, rad) | [`MrClamPose`] |
//! | `Barcodes.dat` | `subject barcode` | [`MrClam::barcodes`] |
//! | `Landmark_Groundtruth.dat` | `subject x y σx σy` | [`MrClamLandmark`] |
//!
//! Subjects 1-5 are the robots (they move, and the others see them), 6-20 the static
//! landmarks. The surveyed positions of landmarks 11 and 17 are swapped in the file;
//! [`MrClam::landmark`] swaps them back unless told not to (the records keep the file's rows).
//!
//! * **Times.** The files print times with 5 significant digits, so beyond 1000 s they are
//!   rounded to 0.1 s and several odometry rows share a time. Odometry and ground truth are at
//!   exactly 50 Hz: their event times are reconstructed as `t₀ + k·period`
//!   ([`MrClamOptions::period`], default 20 ms; `None` keeps the printed times), and a row whose
//!   printed time is more than 0.05 s from its slot is an error naming its line. Measurement
//!   times are the printed ones; rows of one time are one camera frame.
//! * **Odometry** `(v, ω)` is integrated with the unicycle model by [`DeadReckoning`] (each
//!   reading held until the next, exact arcs): `odom_from_base` is the accumulated pose.
//! * **Detections** are range-bearing in the robot frame (`base_from_sensor` the identity), with
//!   covariance `diag(σ_r², σ_b²)`, `σ_r = max(0.06 m, 0.038·range)` and `σ_b = 0.01 rad` by
//!   default ([`MrClamOptions`], fitted to the shared README's robust spreads). The event
//!   vocabulary has no identity field: the barcode and subject stay in the records. Frames in
//!   which the camera saw nothing are not in the file.

use std::collections::BTreeMap;
use std::io::BufRead;
use std::path::{Path, PathBuf};

use slam_core::{LieGroup, Se2, Se3, SensorEvent, StampedPose, TimeDelta, Timestamp, Trajectory};

use crate::error::{DatasetError, malformed};
use crate::frames::{DeadReckoning, Frames, range_bearing};
use crate::rows::TimedRows;
use crate::source::{open_text, read_text};
use crate::stream::{EventStream, Merged, sort_events};
use crate::text::{data_lines, fields, number};

/// How the files become events.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MrClamOptions {
    /// The odometry and ground-truth period used to reconstruct their times (`None`: the
    /// printed times).
    pub period: Option<TimeDelta>,
    /// Smallest range standard deviation (m).
    pub range_sigma_floor_m: f64,
    /// Range standard deviation per metre of range.
    pub range_sigma_per_m: f64,
    /// Bearing standard deviation (rad).
    pub bearing_sigma_rad: f64,
}

impl Default for MrClamOptions {
    fn default() -> Self {
        Self {
            period: Some(TimeDelta::from_nanos(20_000_000)),
            range_sigma_floor_m: 0.06,
            range_sigma_per_m: 0.038,
            bearing_sigma_rad: 0.01,
        }
    }
}

/// How far a printed time may be from its reconstructed slot (the printing rounds to 0.1 s).
const SLOT_TOLERANCE: TimeDelta = TimeDelta::from_nanos(50_000_001);

/// A row of `RobotN_Odometry.dat`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MrClamOdometry {
    /// 1-based line.
    pub line: usize,
    /// The time as printed.
    pub t_printed: Timestamp,
    /// The event time (reconstructed, or the printed one).
    pub t: Timestamp,
    /// Forward speed (m/s).
    pub v_m_s: f64,
    /// Yaw rate (rad/s).
    pub omega_rad_s: f64,
}

/// A row of `RobotN_Groundtruth.dat`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MrClamPose {
    /// 1-based line.
    pub line: usize,
    /// The time as printed.
    pub t_printed: Timestamp,
    /// The reconstructed (or printed) time.
    pub t: Timestamp,
    /// The pose `world_from_base`.
    pub pose: Se2,
}

/// A row of `RobotN_Measurement.dat`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MrClamMeasurement {
    /// 1-based line.
    pub line: usize,
    /// Frame time.
    pub t: Timestamp,
    /// The barcode read.
    pub barcode: u32,
    /// Range (m).
    pub range_m: f64,
    /// Bearing, anticlockwise from the robot's x axis (rad).
    pub bearing_rad: f64,
}

/// A row of `Landmark_Groundtruth.dat`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MrClamLandmark {
    /// Subject number (6-20).
    pub subject: u32,
    /// Position (m).
    pub x_m: f64,
    /// Position (m).
    pub y_m: f64,
    /// Standard deviations of the survey (m).
    pub sigma_x_m: f64,
    /// Standard deviations of the survey (m).
    pub sigma_y_m: f64,
}

fn integer(file: &str, line: usize, name: &str, value: f64) -> Result<u32, DatasetError> {
    if value >= 0.0 && value.fract() == 0.0 && value <= f64::from(u32::MAX) {
        Ok(value as u32)
    } else {
        Err(malformed(file, line, format!("{name} {value} is not a non-negative integer"), ""))
    }
}

/// Puts rows on the `t₀ + k·period` grid (or keeps their time).
struct Slots {
    file: String,
    period: Option<TimeDelta>,
    t0: Option<Timestamp>,
    k: i64,
}

impl Slots {
    fn new(file: String, period: Option<TimeDelta>) -> Self {
        Self { file, period, t0: None, k: 0 }
    }
    fn slot(&mut self, line: usize, printed: Timestamp) -> Result<Timestamp, DatasetError> {
        let Some(period) = self.period else { return Ok(printed) };
        let t0 = *self.t0.get_or_insert(printed);
        let overflow = || malformed(&self.file, line, "time overflow", "");
        let t = period.checked_mul(self.k).and_then(|d| t0.checked_add(d)).ok_or_else(overflow)?;
        self.k += 1;
        let off = printed.checked_since(t).and_then(TimeDelta::checked_abs).ok_or_else(overflow)?;
        if off > SLOT_TOLERANCE {
            return Err(malformed(
                &self.file,
                line,
                format!(
                    "printed time {printed} is {off} from its slot {t} (row {} at {period} \
                     from {t0}): the rows are not at a fixed rate; read with period None",
                    self.k
                ),
                "",
            ));
        }
        Ok(t)
    }
}

/// Streams `RobotN_Odometry.dat` rows from a reader.
pub fn mrclam_odometry_from<R: BufRead + Send>(
    reader: R,
    file: impl Into<String>,
    period: Option<TimeDelta>,
) -> impl Iterator<Item = Result<MrClamOdometry, DatasetError>> + Send {
    let file = file.into();
    let mut slots = Slots::new(file.clone(), period);
    TimedRows::whitespace(reader, file, ["v", "omega"], "t v omega").map(move |r| {
        let (line, t_printed, [v_m_s, omega_rad_s]) = r?;
        let t = slots.slot(line, t_printed)?;
        Ok(MrClamOdometry { line, t_printed, t, v_m_s, omega_rad_s })
    })
}

/// Streams `RobotN_Groundtruth.dat` rows from a reader.
pub fn mrclam_groundtruth_from<R: BufRead + Send>(
    reader: R,
    file: impl Into<String>,
    period: Option<TimeDelta>,
) -> impl Iterator<Item = Result<MrClamPose, DatasetError>> + Send {
    let file = file.into();
    let mut slots = Slots::new(file.clone(), period);
    TimedRows::whitespace(reader, file, ["x", "y", "theta"], "t x y theta").map(move |r| {
        let (line, t_printed, [x, y, theta]) = r?;
        let t = slots.slot(line, t_printed)?;
        Ok(MrClamPose { line, t_printed, t, pose: Se2::new(x, y, theta) })
    })
}

/// Streams `RobotN_Measurement.dat` rows from a reader.
pub fn mrclam_measurements_from<R: BufRead + Send>(
    reader: R,
    file: impl Into<String>,
) -> impl Iterator<Item = Result<MrClamMeasurement, DatasetError>> + Send {
    let file = file.into();
    let name = file.clone();
    TimedRows::whitespace(reader, file, ["barcode", "range", "bearing"], "t barcode range bearing")
        .map(move |r| {
            let (line, t, [barcode, range_m, bearing_rad]) = r?;
            let barcode = integer(&name, line, "barcode", barcode)?;
            if range_m < 0.0 {
                return Err(malformed(&name, line, format!("negative range {range_m}"), ""));
            }
            Ok(MrClamMeasurement { line, t, barcode, range_m, bearing_rad })
        })
}

/// The files of robot `n` in folder `dir`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MrClamRobotPaths {
    /// `RobotN_Odometry.dat`.
    pub odometry: PathBuf,
    /// `RobotN_Measurement.dat`.
    pub measurements: PathBuf,
    /// `RobotN_Groundtruth.dat`.
    pub groundtruth: PathBuf,
}

impl MrClamRobotPaths {
    /// The files of robot `n`.
    pub fn new(dir: &Path, n: u32) -> Self {
        Self {
            odometry: dir.join(format!("Robot{n}_Odometry.dat")),
            measurements: dir.join(format!("Robot{n}_Measurement.dat")),
            groundtruth: dir.join(format!("Robot{n}_Groundtruth.dat")),
        }
    }
}

/// The robots (1-5) whose odometry and measurement files are in `dir`.
pub fn mrclam_robots(dir: &Path) -> Vec<u32> {
    (1..=5)
        .filter(|&n| {
            let p = MrClamRobotPaths::new(dir, n);
            p.odometry.is_file() && p.measurements.is_file()
        })
        .collect()
}

/// Whether `dir` is an MR.CLAM folder (barcodes and at least one robot).
pub fn is_mrclam(dir: &Path) -> bool {
    dir.join("Barcodes.dat").is_file() && !mrclam_robots(dir).is_empty()
}

fn detection_events<'a>(
    measurements: impl Iterator<Item = Result<MrClamMeasurement, DatasetError>> + Send + 'a,
    file: String,
    options: MrClamOptions,
) -> EventStream<'a> {
    let detections = measurements.map(move |r| {
        let m = r?;
        let sigma_r = options.range_sigma_floor_m.max(options.range_sigma_per_m * m.range_m);
        range_bearing(
            &file,
            m.line,
            m.t,
            m.range_m,
            m.bearing_rad,
            sigma_r,
            options.bearing_sigma_rad,
            None,
        )
    });
    Box::new(Frames::new(detections, Se3::identity()))
}

fn odometry_events<'a>(
    odometry: impl Iterator<Item = Result<MrClamOdometry, DatasetError>> + Send + 'a,
) -> EventStream<'a> {
    let mut dr = DeadReckoning::new();
    Box::new(odometry.map(move |r| {
        let o = r?;
        Ok(SensorEvent::Odometry(dr.step(o.t, o.v_m_s, o.omega_rad_s)))
    }))
}

/// Streams robot `n`'s time-ordered events (odometry, then detections at equal times).
pub fn mrclam_events(
    dir: &Path,
    n: u32,
    options: MrClamOptions,
) -> Result<Merged<'static>, DatasetError> {
    let p = MrClamRobotPaths::new(dir, n);
    let (odo, _) = open_text(&p.odometry)?;
    let (meas, _) = open_text(&p.measurements)?;
    let odometry = odometry_events(mrclam_odometry_from(
        odo,
        p.odometry.display().to_string(),
        options.period,
    ));
    let mfile = p.measurements.display().to_string();
    let detections =
        detection_events(mrclam_measurements_from(meas, mfile.clone()), mfile, options);
    Ok(Merged::new(vec![odometry, detections]))
}

/// One robot's files in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct MrClamRobot {
    /// The robot's subject number (1-5).
    pub id: u32,
    /// Odometry rows.
    pub odometry: Vec<MrClamOdometry>,
    /// Measurement rows.
    pub measurements: Vec<MrClamMeasurement>,
    /// Ground-truth rows (empty when the file is missing).
    pub groundtruth: Vec<MrClamPose>,
    measurements_file: String,
}

impl MrClamRobot {
    /// The number of camera frames (distinct measurement times).
    pub fn frames(&self) -> usize {
        let m = &self.measurements;
        (0..m.len()).filter(|&k| k == 0 || m[k - 1].t != m[k].t).count()
    }

    /// The ground truth as a trajectory (reconstructed times; an error if they do not
    /// increase, as with `period: None`).
    pub fn groundtruth_trajectory(&self) -> Result<Trajectory<Se2>, DatasetError> {
        Trajectory::from_poses(
            self.groundtruth.iter().map(|p| StampedPose { t: p.t, pose: p.pose }).collect(),
        )
        .map_err(|e| malformed(&self.measurements_file, 0, format!("ground truth: {e}"), ""))
    }

    /// The events, sorted by time (ties: odometry first).
    pub fn events(&self, options: &MrClamOptions) -> Result<Vec<SensorEvent>, DatasetError> {
        let mut all = Vec::new();
        for e in odometry_events(self.odometry.iter().map(|o| Ok(*o))) {
            all.push((0, e?));
        }
        let meas = self.measurements.iter().map(|m| Ok(*m));
        for e in detection_events(meas, self.measurements_file.clone(), *options) {
            all.push((1, e?));
        }
        Ok(sort_events(all))
    }
}

/// An MR.CLAM folder in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct MrClam {
    /// `Barcodes.dat`: subject → barcode.
    pub barcodes: BTreeMap<u32, u32>,
    /// `Landmark_Groundtruth.dat` rows, as in the file.
    pub landmarks: Vec<MrClamLandmark>,
    /// The robots found (1-5), in order.
    pub robots: Vec<MrClamRobot>,
}

impl MrClam {
    /// Reads the folder `dir` with `options` (the period of the time reconstruction).
    pub fn read(dir: &Path, options: &MrClamOptions) -> Result<Self, DatasetError> {
        let barcodes_path = dir.join("Barcodes.dat");
        let file = barcodes_path.display().to_string();
        let mut barcodes = BTreeMap::new();
        for (line_no, line) in data_lines(&read_text(&barcodes_path)?) {
            let f = fields::<2>(&file, line_no, line, "subject barcode")?;
            let subject = integer(
                &file,
                line_no,
                "subject",
                number(&file, line_no, line, 0, "subject", f[0])?,
            )?;
            let barcode = integer(
                &file,
                line_no,
                "barcode",
                number(&file, line_no, line, 1, "barcode", f[1])?,
            )?;
            if barcodes.insert(subject, barcode).is_some() {
                return Err(malformed(
                    &file,
                    line_no,
                    format!("subject {subject} listed twice"),
                    line,
                ));
            }
        }
        let lm_path = dir.join("Landmark_Groundtruth.dat");
        let file = lm_path.display().to_string();
        let mut landmarks = Vec::new();
        if lm_path.is_file() {
            const NAMES: [&str; 5] = ["subject", "x", "y", "sigma_x", "sigma_y"];
            for (line_no, line) in data_lines(&read_text(&lm_path)?) {
                let f = fields::<5>(&file, line_no, line, "subject x y sigma_x sigma_y")?;
                let mut v = [0.0; 5];
                for k in 0..5 {
                    v[k] = number(&file, line_no, line, k, NAMES[k], f[k])?;
                }
                landmarks.push(MrClamLandmark {
                    subject: integer(&file, line_no, "subject", v[0])?,
                    x_m: v[1],
                    y_m: v[2],
                    sigma_x_m: v[3],
                    sigma_y_m: v[4],
                });
            }
        }
        let mut robots = Vec::new();
        for n in mrclam_robots(dir) {
            let p = MrClamRobotPaths::new(dir, n);
            let (odo, _) = open_text(&p.odometry)?;
            let (meas, _) = open_text(&p.measurements)?;
            let mfile = p.measurements.display().to_string();
            let groundtruth = if p.groundtruth.is_file() {
                let (gt, _) = open_text(&p.groundtruth)?;
                mrclam_groundtruth_from(gt, p.groundtruth.display().to_string(), options.period)
                    .collect::<Result<_, _>>()?
            } else {
                Vec::new()
            };
            robots.push(MrClamRobot {
                id: n,
                odometry: mrclam_odometry_from(
                    odo,
                    p.odometry.display().to_string(),
                    options.period,
                )
                .collect::<Result<_, _>>()?,
                measurements: mrclam_measurements_from(meas, mfile.clone())
                    .collect::<Result<_, _>>()?,
                groundtruth,
                measurements_file: mfile,
            });
        }
        Ok(Self { barcodes, landmarks, robots })
    }

    /// The subject a barcode names.
    pub fn subject_of(&self, barcode: u32) -> Option<u32> {
        self.barcodes.iter().find(|(_, b)| **b == barcode).map(|(s, _)| *s)
    }

    /// The surveyed position of landmark `subject`, with 11 and 17 swapped back when
    /// `fix_swap` (see the module documentation).
    pub fn landmark(&self, subject: u32, fix_swap: bool) -> Option<MrClamLandmark> {
        let row = match (fix_swap, subject) {
            (true, 11) => 17,
            (true, 17) => 11,
            (_, s) => s,
        };
        self.landmarks.iter().find(|l| l.subject == row).map(|l| MrClamLandmark { subject, ..*l })
    }
}
