//! CARMEN logs (`.clf`, `.log`; plain, gzip or bzip2): `ODOM`, `FLASER`, `RLASER`,
//! `ROBOTLASER1` and `PARAM` messages, as records ([`CarmenReader`], streaming; [`CarmenLog`],
//! in memory) and as a [`SensorEvent`] stream ([`carmen_events`], [`CarmenLog::events`]).
//!
//! Every message ends with `ipc_timestamp ipc_hostname logger_timestamp`; times are read digit
//! by digit ([`Timestamp::parse_secs`]), so a scan's stamp equals, to the nanosecond, the time a
//! relations file names it by.
//!
//! * `ODOM x y theta tv rv accel`: an [`Odometry`](SensorEvent::Odometry) event, the pose as
//!   `odom_from_base`, `tv`/`rv` as forward speed and yaw rate.
//! * `FLASER n r_1 … r_n x y theta odom_x odom_y odom_theta` (front laser) and `RLASER` (rear, the
//!   same fields): no angle fields; beam `i` is at `−π/2 + i·δ` in the laser frame,
//!   anticlockwise, with `δ = π/n` for even `n` (n = 180: 1°, n = 360: 0.5°) and `δ = π/(n − 1)`
//!   for odd `n` (n = 181: 1°, n = 361: 0.5°, from −90° to +90° inclusive). The message holds
//!   no maximum range: beams at or above [`CarmenOptions::flaser_max_range_m`] (default 50 m)
//!   and beams ≤ 0 are "no return" and dropped from the scan (they are still counted in
//!   [`ScanEvent::beams`]). Intel's no-return beams read 81.83 m and its longest return is
//!   26.37 m; ACES's no-return beams read 50.00 m: 50 m is right for both.
//! * `ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n r_1 … r_n
//!   m e_1 … e_m laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv
//!   forward_safety_dist side_safety_dist turn_axis`: beam `i` at `start_angle + i·resolution`,
//!   the message's own `max_range`.
//! * `PARAM name value`: a record ([`CarmenParam`]), no event.
//! * Any other message (`SYNC`, `TRUEPOS`, `NMEA-GGA`, …) is **skipped and counted**: the
//!   reader yields it as [`CarmenMessage::Skipped`] with its kind (its fields are not parsed),
//!   [`CarmenLog::skipped`] counts them per kind, and the event stream leaves them out. A
//!   known kind that does not parse is an error, never skipped. Blank lines and `#` comments
//!   are ignored.
//!
//! In the event stream a laser message becomes a [`Scan`](SensorEvent::Scan): `scan.stamp` is
//! the `ipc_timestamp`; the points are the returns only, in the laser frame, **all stamped with
//! `scan.stamp`** (the log has no per-beam times, so a sweep cannot be deskewed from it); the
//! `odom_from_base` is the robot pose fields (`odom_x odom_y odom_theta` for FLASER/RLASER,
//! `robot_x robot_y robot_theta` for ROBOTLASER1); `base_from_sensor` is `robot⁻¹ · laser` from
//! the laser and robot pose fields when they differ, the identity when they are equal. In
//! intel and aces they are equal in every message (and both logs say
//! `PARAM robot_frontlaser_offset 0.0`), so the laser is the base. An `RLASER` is read the
//! same way, in the rear laser's own frame: its mounting (facing backwards) is known only if
//! the log writes its laser pose with the turned heading; a log that writes equal poses gets
//! the identity, which is wrong for a rear laser (neither shared log has one).
//!
//! The Intel log is not in time order (631 FLASER and 602 ODOM messages step back, by up to
//! 0.9 s): the streaming events go through [`Reordered`] (window
//! [`CarmenOptions::reorder_window`], default 2 s), the in-memory ones are sorted; both give the
//! same sequence. The records themselves are always in file order.

use std::collections::BTreeMap;
use std::f64::consts::{FRAC_PI_2, PI};
use std::io::BufRead;
use std::path::Path;

use slam_core::nalgebra::{Point3, Vector3};
use slam_core::{
    LieGroup, ScanEvent, Se2, Se3, SensorEvent, So3, TimeDelta, TimedPoint, TimedScan, Timestamp,
    WheelOdometry,
};

use crate::error::{DatasetError, malformed};
use crate::source::{Lines, TextSource, open_text};
use crate::stream::{DEFAULT_REORDER_WINDOW, Reordered, sort_events};
use crate::text::{number, seconds};

/// Default maximum range of FLASER/RLASER beams (m); see the module documentation.
pub const DEFAULT_FLASER_MAX_RANGE_M: f64 = 50.0;

/// How laser messages become scans.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarmenOptions {
    /// FLASER/RLASER beams at or above this range (m) are "no return" (ROBOTLASER1 carries its
    /// own maximum).
    pub flaser_max_range_m: f64,
    /// How far out of time order a message may be in the streaming event reader.
    pub reorder_window: TimeDelta,
}

impl Default for CarmenOptions {
    fn default() -> Self {
        Self {
            flaser_max_range_m: DEFAULT_FLASER_MAX_RANGE_M,
            reorder_window: DEFAULT_REORDER_WINDOW,
        }
    }
}

/// The trailer every CARMEN message ends with.
#[derive(Clone, Debug, PartialEq)]
pub struct CarmenStamp {
    /// `ipc_timestamp`: the time relations files refer to, and the event time.
    pub ipc_timestamp: Timestamp,
    /// `ipc_hostname`.
    pub hostname: String,
    /// `logger_timestamp` (seconds since the logger started).
    pub logger_timestamp: Timestamp,
}

/// An `ODOM` message.
#[derive(Clone, Debug, PartialEq)]
pub struct CarmenOdom {
    /// `x y theta`: the odometry pose.
    pub pose: Se2,
    /// `tv`: forward speed (m/s).
    pub tv_m_s: f64,
    /// `rv`: yaw rate (rad/s).
    pub rv_rad_s: f64,
    /// `accel` (m/s²).
    pub accel_m_s2: f64,
    /// The trailer.
    pub stamp: CarmenStamp,
}

/// Which laser message a [`CarmenLaser`] came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum LaserKind {
    /// `FLASER` (front laser).
    Front,
    /// `RLASER` (rear laser).
    Rear,
    /// `ROBOTLASER1`.
    Robot,
}

impl LaserKind {
    /// The message name.
    pub fn message(self) -> &'static str {
        match self {
            LaserKind::Front => "FLASER",
            LaserKind::Rear => "RLASER",
            LaserKind::Robot => "ROBOTLASER1",
        }
    }
}

/// A laser message (`FLASER`, `RLASER` or `ROBOTLASER1`).
#[derive(Clone, Debug, PartialEq)]
pub struct CarmenLaser {
    /// Which message.
    pub kind: LaserKind,
    /// Angle of the first beam in the laser frame (rad).
    pub start_angle_rad: f64,
    /// Angle between beams (rad), anticlockwise.
    pub angular_resolution_rad: f64,
    /// The message's maximum range (ROBOTLASER1 only).
    pub max_range_m: Option<f64>,
    /// The ranges as logged, no-return values included.
    pub ranges_m: Vec<f64>,
    /// ROBOTLASER1's remissions (empty for FLASER/RLASER).
    pub remissions: Vec<f64>,
    /// The laser's pose (`x y theta`, ROBOTLASER1 `laser_x laser_y laser_theta`).
    pub laser_pose: Se2,
    /// The robot's odometry pose (`odom_x odom_y odom_theta`, ROBOTLASER1 `robot_x …`).
    pub robot_pose: Se2,
    /// ROBOTLASER1's `tv rv` (m/s, rad/s).
    pub velocity: Option<(f64, f64)>,
    /// The trailer.
    pub stamp: CarmenStamp,
}

impl CarmenLaser {
    /// Angle of beam `i` in the laser frame.
    pub fn beam_angle(&self, i: usize) -> f64 {
        self.start_angle_rad + i as f64 * self.angular_resolution_rad
    }

    /// The mounting pose: `robot⁻¹ · laser` when the two pose fields differ, else identity.
    pub fn base_from_sensor(&self) -> Se3 {
        if self.laser_pose == self.robot_pose {
            return Se3::identity();
        }
        let d = self.robot_pose.inverse().compose(&self.laser_pose);
        let t = d.translation();
        Se3::new(So3::rz(d.angle_rad()), Vector3::new(t.x, t.y, 0.0))
    }

    /// The scan event (see the module documentation).
    pub fn to_scan_event(&self, options: &CarmenOptions) -> ScanEvent {
        let max_range = self.max_range_m.unwrap_or(options.flaser_max_range_m);
        let t = self.stamp.ipc_timestamp;
        let points = self
            .ranges_m
            .iter()
            .enumerate()
            .filter(|(_, r)| **r > 0.0 && **r < max_range)
            .map(|(i, r)| {
                let a = self.beam_angle(i);
                TimedPoint { t, p_in_sensor: Point3::new(r * a.cos(), r * a.sin(), 0.0) }
            })
            .collect();
        ScanEvent {
            // Every coordinate is finite: the ranges and angles were checked on reading.
            scan: TimedScan { stamp: t, points },
            base_from_sensor: self.base_from_sensor(),
            beams: self.ranges_m.len(),
            max_range_m: max_range,
            odom_from_base: Some(self.robot_pose),
        }
    }
}

/// A `PARAM name value` message.
#[derive(Clone, Debug, PartialEq)]
pub struct CarmenParam {
    /// The parameter's name.
    pub name: String,
    /// Its value, as written.
    pub value: String,
}

/// One message of a CARMEN log.
#[derive(Clone, Debug, PartialEq)]
pub enum CarmenMessage {
    /// `ODOM`.
    Odom(CarmenOdom),
    /// `FLASER`, `RLASER` or `ROBOTLASER1`.
    Laser(CarmenLaser),
    /// `PARAM`.
    Param(CarmenParam),
    /// A message of another kind, skipped unparsed (see the module documentation).
    Skipped {
        /// Its first field (`SYNC`, `TRUEPOS`, …).
        kind: String,
    },
}

/// A message with its 1-based line.
#[derive(Clone, Debug, PartialEq)]
pub struct CarmenRecord {
    /// 1-based line in the (decompressed) file.
    pub line: usize,
    /// The message.
    pub message: CarmenMessage,
}

impl CarmenRecord {
    /// The sensor event of an `ODOM` or laser message; `None` for `PARAM` and skipped kinds.
    pub fn to_event(&self, options: &CarmenOptions) -> Option<SensorEvent> {
        match &self.message {
            CarmenMessage::Odom(o) => Some(SensorEvent::Odometry(WheelOdometry {
                t: o.stamp.ipc_timestamp,
                odom_from_base: o.pose,
                forward_m_s: o.tv_m_s,
                yaw_rate_rad_s: o.rv_rad_s,
            })),
            CarmenMessage::Laser(l) => Some(SensorEvent::Scan(l.to_scan_event(options))),
            CarmenMessage::Param(_) | CarmenMessage::Skipped { .. } => None,
        }
    }
}

/// The fields of one line, with helpers that name the line in errors.
struct Fields<'a> {
    file: &'a str,
    line_no: usize,
    line: &'a str,
    f: Vec<&'a str>,
}

impl<'a> Fields<'a> {
    fn num(&self, index: usize, name: &'static str) -> Result<f64, DatasetError> {
        number(self.file, self.line_no, self.line, index, name, self.f[index])
    }
    fn count(&self, index: usize, name: &'static str) -> Result<usize, DatasetError> {
        self.f[index].parse::<usize>().map_err(|_| {
            malformed(
                self.file,
                self.line_no,
                format!(
                    "field {} ({name}) = `{}` is not a non-negative integer",
                    index + 1,
                    self.f[index]
                ),
                self.line,
            )
        })
    }
    fn need(&self, n: usize, format: &str) -> Result<(), DatasetError> {
        if self.f.len() == n {
            Ok(())
        } else {
            Err(malformed(
                self.file,
                self.line_no,
                format!("expected {n} fields ({format}), found {}", self.f.len()),
                self.line,
            ))
        }
    }
    fn at_least(&self, n: usize, format: &str) -> Result<(), DatasetError> {
        if self.f.len() >= n {
            Ok(())
        } else {
            Err(malformed(
                self.file,
                self.line_no,
                format!("expected {n} fields ({format}), found {}", self.f.len()),
                self.line,
            ))
        }
    }
    fn pose(&self, start: usize, names: [&'static str; 3]) -> Result<Se2, DatasetError> {
        Ok(Se2::new(
            self.num(start, names[0])?,
            self.num(start + 1, names[1])?,
            self.num(start + 2, names[2])?,
        ))
    }
    fn ranges(&self, start: usize, n: usize, name: &'static str) -> Result<Vec<f64>, DatasetError> {
        (start..start + n).map(|k| self.num(k, name)).collect()
    }
    /// The trailer: the last three fields.
    fn stamp(&self) -> Result<CarmenStamp, DatasetError> {
        let n = self.f.len();
        Ok(CarmenStamp {
            ipc_timestamp: seconds(self.file, self.line_no, self.line, n - 3, self.f[n - 3])?,
            hostname: self.f[n - 2].to_owned(),
            logger_timestamp: seconds(self.file, self.line_no, self.line, n - 1, self.f[n - 1])?,
        })
    }
}

const TRAILER: &str = "ipc_timestamp ipc_hostname logger_timestamp";

/// Parses one non-blank, non-comment line.
pub fn parse_carmen_line(
    line: &str,
    file: &str,
    line_no: usize,
) -> Result<CarmenMessage, DatasetError> {
    let f: Vec<&str> = line.split_whitespace().collect();
    let fl = Fields { file, line_no, line, f };
    let kind = fl.f.first().copied().unwrap_or("");
    match kind {
        "ODOM" => {
            let format = "ODOM x y theta tv rv accel ipc_timestamp ipc_hostname logger_timestamp";
            fl.need(10, format)?;
            Ok(CarmenMessage::Odom(CarmenOdom {
                pose: fl.pose(1, ["x", "y", "theta"])?,
                tv_m_s: fl.num(4, "tv")?,
                rv_rad_s: fl.num(5, "rv")?,
                accel_m_s2: fl.num(6, "accel")?,
                stamp: fl.stamp()?,
            }))
        }
        "FLASER" | "RLASER" => {
            let format = "n r_1 … r_n x y theta odom_x odom_y odom_theta";
            fl.at_least(2, format)?;
            let n = fl.count(1, "n")?;
            if n == 0 {
                return Err(malformed(
                    file,
                    line_no,
                    "a laser message with no beams (n = 0)",
                    line,
                ));
            }
            fl.need(n + 11, &format!("{kind} {format} {TRAILER}, n = {n}"))?;
            let step = if n % 2 == 0 { PI / n as f64 } else { PI / (n - 1).max(1) as f64 };
            Ok(CarmenMessage::Laser(CarmenLaser {
                kind: if kind == "FLASER" { LaserKind::Front } else { LaserKind::Rear },
                start_angle_rad: -FRAC_PI_2,
                angular_resolution_rad: step,
                max_range_m: None,
                ranges_m: fl.ranges(2, n, "range")?,
                remissions: Vec::new(),
                laser_pose: fl.pose(n + 2, ["x", "y", "theta"])?,
                robot_pose: fl.pose(n + 5, ["odom_x", "odom_y", "odom_theta"])?,
                velocity: None,
                stamp: fl.stamp()?,
            }))
        }
        "ROBOTLASER1" => {
            let format = "ROBOTLASER1 type start_angle fov resolution max_range accuracy \
                          remission_mode n r_1 … r_n m e_1 … e_m laser_x laser_y laser_theta \
                          robot_x robot_y robot_theta tv rv forward_safety_dist \
                          side_safety_dist turn_axis";
            fl.at_least(9, format)?;
            let n = fl.count(8, "n")?;
            fl.at_least(n + 10, format)?;
            let m = fl.count(n + 9, "n_remissions")?;
            fl.need(n + m + 10 + 11 + 3, &format!("{format} {TRAILER}, n = {n}, m = {m}"))?;
            let start = fl.num(2, "start_angle")?;
            let resolution = fl.num(4, "resolution")?;
            let max_range = fl.num(5, "max_range")?;
            let p = n + m + 10;
            // Fields this reader does not keep must still be numbers.
            for (k, name) in [
                (1, "type"),
                (3, "fov"),
                (6, "accuracy"),
                (7, "remission_mode"),
                (p + 8, "forward_safety_dist"),
                (p + 9, "side_safety_dist"),
                (p + 10, "turn_axis"),
            ] {
                fl.num(k, name)?;
            }
            Ok(CarmenMessage::Laser(CarmenLaser {
                kind: LaserKind::Robot,
                start_angle_rad: start,
                angular_resolution_rad: resolution,
                max_range_m: Some(max_range),
                ranges_m: fl.ranges(9, n, "range")?,
                remissions: fl.ranges(n + 10, m, "remission")?,
                laser_pose: fl.pose(p, ["laser_x", "laser_y", "laser_theta"])?,
                robot_pose: fl.pose(p + 3, ["robot_x", "robot_y", "robot_theta"])?,
                velocity: Some((fl.num(p + 6, "tv")?, fl.num(p + 7, "rv")?)),
                stamp: fl.stamp()?,
            }))
        }
        "PARAM" => {
            // `PARAM name value ipc_hostname logger_timestamp` as the Intel and ACES logs
            // write it; a value may hold spaces.
            fl.at_least(5, "PARAM name value ipc_hostname logger_timestamp")?;
            let n = fl.f.len();
            Ok(CarmenMessage::Param(CarmenParam {
                name: fl.f[1].to_owned(),
                value: fl.f[2..n - 2].join(" "),
            }))
        }
        other => Ok(CarmenMessage::Skipped { kind: other.to_owned() }),
    }
}

/// Streams the messages of a CARMEN log in file order, one line at a time.
pub struct CarmenReader<R> {
    lines: Lines<R>,
}

impl<R: BufRead> CarmenReader<R> {
    /// Reads decompressed text from `reader`; `file` names it in errors.
    pub fn new(reader: R, file: impl Into<String>) -> Self {
        Self { lines: Lines::new(reader, file.into()) }
    }
    /// The file name used in errors.
    pub fn file(&self) -> &str {
        self.lines.file()
    }
}

impl CarmenReader<TextSource> {
    /// Opens a log, plain or compressed (detected from its first bytes).
    pub fn open(path: &Path) -> Result<Self, DatasetError> {
        let (source, _) = open_text(path)?;
        Ok(Self::new(source, path.display().to_string()))
    }
}

impl<R: BufRead> Iterator for CarmenReader<R> {
    type Item = Result<CarmenRecord, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let (line_no, line, file) = match self.lines.next_line()? {
                Ok(x) => x,
                Err(e) => return Some(Err(e)),
            };
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            return Some(
                parse_carmen_line(line, file, line_no)
                    .map(|message| CarmenRecord { line: line_no, message }),
            );
        }
    }
}

/// The time-ordered event stream of a CARMEN log (see the module documentation).
pub type CarmenEvents<R> = Reordered<CarmenEventRecords<R>>;

/// The `(line, event)` records of a log in file order (`ODOM` and laser messages only).
pub struct CarmenEventRecords<R> {
    reader: CarmenReader<R>,
    options: CarmenOptions,
}

impl<R: BufRead> Iterator for CarmenEventRecords<R> {
    type Item = Result<(usize, SensorEvent), DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.reader.next()? {
                Err(e) => return Some(Err(e)),
                Ok(record) => {
                    if let Some(event) = record.to_event(&self.options) {
                        return Some(Ok((record.line, event)));
                    }
                }
            }
        }
    }
}

/// The time-ordered events of a CARMEN reader.
pub fn carmen_events_from<R: BufRead>(
    reader: CarmenReader<R>,
    options: CarmenOptions,
) -> CarmenEvents<R> {
    let file = reader.file().to_owned();
    let window = options.reorder_window;
    Reordered::new(CarmenEventRecords { reader, options }, file, window)
}

/// Streams the time-ordered events of the log at `path`.
pub fn carmen_events(
    path: &Path,
    options: CarmenOptions,
) -> Result<CarmenEvents<TextSource>, DatasetError> {
    Ok(carmen_events_from(CarmenReader::open(path)?, options))
}

/// A whole CARMEN log in memory.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CarmenLog {
    /// The parsed messages (`ODOM`, lasers, `PARAM`) in file order.
    pub records: Vec<CarmenRecord>,
    /// How many messages of each other kind were skipped.
    pub skipped: BTreeMap<String, usize>,
}

impl CarmenLog {
    /// Reads every message of a reader; the first bad line is the error.
    pub fn from_reader<R: BufRead>(reader: CarmenReader<R>) -> Result<Self, DatasetError> {
        let mut log = CarmenLog::default();
        for record in reader {
            let record = record?;
            if let CarmenMessage::Skipped { kind } = &record.message {
                *log.skipped.entry(kind.clone()).or_insert(0) += 1;
            } else {
                log.records.push(record);
            }
        }
        Ok(log)
    }

    /// Reads the log at `path` (plain or compressed).
    pub fn read(path: &Path) -> Result<Self, DatasetError> {
        Self::from_reader(CarmenReader::open(path)?)
    }

    /// Parses log text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, DatasetError> {
        Self::from_reader(CarmenReader::new(text.as_bytes(), file))
    }

    /// The `ODOM` messages.
    pub fn odometry(&self) -> impl Iterator<Item = &CarmenOdom> {
        self.records.iter().filter_map(|r| match &r.message {
            CarmenMessage::Odom(o) => Some(o),
            _ => None,
        })
    }

    /// The laser messages of one kind.
    pub fn lasers(&self, kind: LaserKind) -> impl Iterator<Item = &CarmenLaser> {
        self.records.iter().filter_map(move |r| match &r.message {
            CarmenMessage::Laser(l) if l.kind == kind => Some(l),
            _ => None,
        })
    }

    /// The `PARAM` messages.
    pub fn params(&self) -> impl Iterator<Item = &CarmenParam> {
        self.records.iter().filter_map(|r| match &r.message {
            CarmenMessage::Param(p) => Some(p),
            _ => None,
        })
    }

    /// The events, sorted by time (stable: file order among equal times).
    pub fn events(&self, options: &CarmenOptions) -> Vec<SensorEvent> {
        sort_events(
            self.records.iter().filter_map(|r| r.to_event(options).map(|e| (r.line, e))).collect(),
        )
    }
}

/// Writes a message as a log line (no end of line), every number in Rust's shortest
/// round-trip form and times with nine decimals, so that [`parse_carmen_line`] reads back the
/// same message. FLASER/RLASER angles are implied by `n` and not written; ROBOTLASER1's
/// fields this reader does not keep are written as `0` (type, accuracy, remission mode,
/// safety distances, turn axis) and `fov` as `n · resolution`; a `PARAM` gets the trailer
/// `nohost 0`. `None` for a skipped message.
pub fn format_carmen_message(message: &CarmenMessage) -> Option<String> {
    use std::fmt::Write;
    fn pose(out: &mut String, p: &Se2) {
        let t = p.translation();
        let _ = write!(out, " {} {} {}", t.x, t.y, p.angle_rad());
    }
    fn stamp(out: &mut String, s: &CarmenStamp) {
        let _ = write!(out, " {} {} {}", s.ipc_timestamp, s.hostname, s.logger_timestamp);
    }
    let mut out = String::new();
    match message {
        CarmenMessage::Odom(o) => {
            out.push_str("ODOM");
            pose(&mut out, &o.pose);
            let _ = write!(out, " {} {} {}", o.tv_m_s, o.rv_rad_s, o.accel_m_s2);
            stamp(&mut out, &o.stamp);
        }
        CarmenMessage::Laser(l) => match l.kind {
            LaserKind::Front | LaserKind::Rear => {
                let _ = write!(out, "{} {}", l.kind.message(), l.ranges_m.len());
                for r in &l.ranges_m {
                    let _ = write!(out, " {r}");
                }
                pose(&mut out, &l.laser_pose);
                pose(&mut out, &l.robot_pose);
                stamp(&mut out, &l.stamp);
            }
            LaserKind::Robot => {
                let n = l.ranges_m.len();
                let _ = write!(
                    out,
                    "ROBOTLASER1 0 {} {} {} {} 0 0 {n}",
                    l.start_angle_rad,
                    n as f64 * l.angular_resolution_rad,
                    l.angular_resolution_rad,
                    l.max_range_m.unwrap_or(DEFAULT_FLASER_MAX_RANGE_M),
                );
                for r in &l.ranges_m {
                    let _ = write!(out, " {r}");
                }
                let _ = write!(out, " {}", l.remissions.len());
                for e in &l.remissions {
                    let _ = write!(out, " {e}");
                }
                pose(&mut out, &l.laser_pose);
                pose(&mut out, &l.robot_pose);
                let (tv, rv) = l.velocity.unwrap_or((0.0, 0.0));
                let _ = write!(out, " {tv} {rv} 0 0 0");
                stamp(&mut out, &l.stamp);
            }
        },
        CarmenMessage::Param(p) => {
            let _ = write!(out, "PARAM {} {} nohost 0", p.name, p.value);
        }
        CarmenMessage::Skipped { .. } => return None,
    }
    Some(out)
}
