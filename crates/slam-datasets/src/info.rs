//! What a dataset holds (`slam dataset info PATH`): its kind, detected from the content, and
//! the counts of its sensor messages.
//!
//! A file's kind comes from its first data line (after decompression; blank lines and `#`
//! comments skipped), never from its name: a CARMEN message name (`ODOM`, `FLASER`, `RLASER`,
//! `ROBOTLASER1`, `PARAM`, `SYNC`, `TRUEPOS`, `NMEA-GGA`) is a CARMEN log; a line of seven
//! comma-separated numbers, or the header `t,ax,ay,az,gx,gy,gz`, is an IMU CSV. A folder's kind
//! comes from the files that define its format (see [`DatasetKind`]). Victoria Park counts its
//! odometry inputs, its detection frames and its GPS fixes (the raw laser is not shipped, so no
//! scans); MR.CLAM counts every robot's odometry and detection frames together, with the
//! reconstructed 50 Hz odometry times; a `slam-sim` folder counts its sweeps, odometry and IMU
//! rows and its detector frames (empty ones included).
//!
//! Counts: `scans` are laser messages, `odometry` odometry messages (not the poses embedded in
//! laser lines), `imu` IMU samples, `detections` detection frames, `positions` position fixes;
//! `duration_s` is the span (latest − earliest) of the sensor messages' timestamps, whatever
//! their order in the file.

use std::io::Read;
use std::path::Path;

use slam_core::{SensorEvent, Timestamp};

use crate::carmen::{CarmenMessage, CarmenReader};
use crate::error::DatasetError;
use crate::imu_csv::{IMU_CSV_HEADER, imu_csv_events};
use crate::mrclam::{MrClamOptions, is_mrclam, mrclam_events, mrclam_robots};
use crate::sim_folder::{SimPaths, sim_events};
use crate::source::open_text;
use crate::victoria_park::{VictoriaParkOptions, VictoriaParkPaths, victoria_park_events};

/// The kinds of dataset this crate reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DatasetKind {
    /// A CARMEN log (file).
    Carmen,
    /// A Victoria Park folder (`inputs.dat`, `measurements.dat`, `gps.dat`).
    VictoriaPark,
    /// An MR.CLAM folder (`Barcodes.dat` and `RobotN_Odometry.dat`, `RobotN_Measurement.dat`).
    MrClam,
    /// An IMU CSV file (`t,ax,ay,az,gx,gy,gz`).
    ImuCsv,
    /// A `slam sim` output folder (`meta.json`, `scans.csv`, …).
    SimFolder,
}

impl DatasetKind {
    /// The name printed by `slam dataset info`.
    pub fn name(self) -> &'static str {
        match self {
            DatasetKind::Carmen => "carmen",
            DatasetKind::VictoriaPark => "victoria-park",
            DatasetKind::MrClam => "mrclam",
            DatasetKind::ImuCsv => "imu-csv",
            DatasetKind::SimFolder => "slam-sim",
        }
    }
}

/// What a dataset holds.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetInfo {
    /// The kind.
    pub kind: DatasetKind,
    /// Laser messages (scans).
    pub scans: usize,
    /// Odometry messages.
    pub odometry: usize,
    /// IMU samples.
    pub imu: usize,
    /// Detection frames.
    pub detections: usize,
    /// Position fixes.
    pub positions: usize,
    /// Messages skipped as of an unknown kind (CARMEN `SYNC`, …).
    pub skipped: usize,
    /// Earliest sensor time.
    pub first: Option<Timestamp>,
    /// Latest sensor time.
    pub last: Option<Timestamp>,
}

impl DatasetInfo {
    fn new(kind: DatasetKind) -> Self {
        Self {
            kind,
            scans: 0,
            odometry: 0,
            imu: 0,
            detections: 0,
            positions: 0,
            skipped: 0,
            first: None,
            last: None,
        }
    }

    /// `last − first` in seconds (0 without messages).
    pub fn duration_s(&self) -> f64 {
        match (self.first, self.last) {
            // Through i128 nanoseconds, so 2691.296606 s prints as such.
            (Some(a), Some(b)) => {
                (i128::from(b.as_nanos()) - i128::from(a.as_nanos())) as f64 / 1e9
            }
            _ => 0.0,
        }
    }

    fn saw(&mut self, t: Timestamp) {
        self.first = Some(self.first.map_or(t, |f| f.min(t)));
        self.last = Some(self.last.map_or(t, |l| l.max(t)));
    }

    /// Counts one event.
    pub fn count(&mut self, event: &SensorEvent) {
        match event {
            SensorEvent::Scan(_) => self.scans += 1,
            SensorEvent::Odometry(_) => self.odometry += 1,
            SensorEvent::Imu(_) => self.imu += 1,
            SensorEvent::Detections(_) => self.detections += 1,
            SensorEvent::Position(_) => self.positions += 1,
        }
        self.saw(event.time());
    }
}

/// The first data line of a file (at most 64 KiB are read).
fn first_data_line(path: &Path) -> Result<String, DatasetError> {
    let (source, _) = open_text(path)?;
    let mut head = Vec::new();
    source.take(1 << 16).read_to_end(&mut head).map_err(|e| DatasetError::io(path, &e))?;
    let text = String::from_utf8_lossy(&head);
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    Ok(text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .unwrap_or("")
        .to_owned())
}

const CARMEN_KINDS: [&str; 8] =
    ["ODOM", "FLASER", "RLASER", "ROBOTLASER1", "PARAM", "SYNC", "TRUEPOS", "NMEA-GGA"];

/// Detects the kind of the dataset at `path` from its content.
pub fn detect(path: &Path) -> Result<DatasetKind, DatasetError> {
    let unknown =
        |reason: String| DatasetError::UnknownKind { file: path.display().to_string(), reason };
    if path.is_dir() {
        if SimPaths::is_sim_folder(path) {
            return Ok(DatasetKind::SimFolder);
        }
        if VictoriaParkPaths::is_victoria_park(path) {
            return Ok(DatasetKind::VictoriaPark);
        }
        if is_mrclam(path) {
            return Ok(DatasetKind::MrClam);
        }
        return Err(unknown(
            "a folder of no known kind (Victoria Park: inputs.dat, measurements.dat, gps.dat; \
             MR.CLAM: Barcodes.dat, RobotN_Odometry.dat, RobotN_Measurement.dat; slam-sim: \
             meta.json, scans.csv)"
                .into(),
        ));
    }
    let line = first_data_line(path)?;
    let first = line.split_whitespace().next().unwrap_or("");
    if CARMEN_KINDS.contains(&first) {
        return Ok(DatasetKind::Carmen);
    }
    let csv: Vec<&str> = line.split(',').map(str::trim).collect();
    let header =
        csv.len() == 7 && csv.iter().zip(IMU_CSV_HEADER).all(|(a, b)| a.eq_ignore_ascii_case(b));
    if header || (csv.len() == 7 && csv.iter().all(|f| f.parse::<f64>().is_ok())) {
        return Ok(DatasetKind::ImuCsv);
    }
    let shown: String = line.chars().take(60).collect();
    Err(unknown(format!("its first data line is `{shown}`")))
}

/// Reads the dataset at `path` (of a detected kind) and counts what it holds.
pub fn dataset_info(path: &Path) -> Result<DatasetInfo, DatasetError> {
    let kind = detect(path)?;
    let mut info = DatasetInfo::new(kind);
    match kind {
        DatasetKind::Carmen => {
            for record in CarmenReader::open(path)? {
                match record?.message {
                    CarmenMessage::Odom(o) => {
                        info.odometry += 1;
                        info.saw(o.stamp.ipc_timestamp);
                    }
                    CarmenMessage::Laser(l) => {
                        info.scans += 1;
                        info.saw(l.stamp.ipc_timestamp);
                    }
                    CarmenMessage::Param(_) => {}
                    CarmenMessage::Skipped { .. } => info.skipped += 1,
                }
            }
        }
        DatasetKind::VictoriaPark => {
            for event in victoria_park_events(path, VictoriaParkOptions::default())? {
                info.count(&event?);
            }
        }
        DatasetKind::MrClam => {
            for robot in mrclam_robots(path) {
                for event in mrclam_events(path, robot, MrClamOptions::default())? {
                    info.count(&event?);
                }
            }
        }
        DatasetKind::SimFolder => {
            for event in sim_events(path)? {
                info.count(&event?);
            }
        }
        DatasetKind::ImuCsv => {
            for event in imu_csv_events(path)? {
                info.count(&event?);
            }
        }
    }
    Ok(info)
}
