//! IMU CSV files: `t,ax,ay,az,gx,gy,gz` (seconds; specific force in m/s², angular rate in
//! rad/s, in the IMU frame), as `slam-sim` writes `imu.csv` and as
//! `../shared/datasets/imu/imu_seed0_10s.csv` is.
//!
//! An optional first data line with exactly these column names (any case) is a header; blank
//! lines and `#` comments are skipped; fields are trimmed. Times are read exactly and must
//! strictly increase; a row that does not parse, has a NaN or infinity, or goes back in time is
//! an error naming its line. The same reading as `slam preint --csv`.

use std::io::BufRead;
use std::path::Path;

use slam_core::nalgebra::Vector3;
use slam_core::{ImuSample, SensorEvent};

use crate::error::DatasetError;
use crate::rows::{Order, Separator, TimedRows};
use crate::source::{Lines, TextSource, open_text};

/// The column names.
pub const IMU_CSV_HEADER: [&str; 7] = ["t", "ax", "ay", "az", "gx", "gy", "gz"];

/// One row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuRecord {
    /// 1-based line.
    pub line: usize,
    /// The sample.
    pub sample: ImuSample,
}

/// Streams the rows of an IMU CSV.
pub struct ImuCsvReader<R> {
    rows: TimedRows<R, 6>,
}

impl<R: BufRead> ImuCsvReader<R> {
    /// Reads decompressed text from `reader`; `file` names it in errors.
    pub fn new(reader: R, file: impl Into<String>) -> Self {
        let rows = TimedRows::new(
            Lines::new(reader, file.into()),
            ["ax", "ay", "az", "gx", "gy", "gz"],
            "t,ax,ay,az,gx,gy,gz",
            Separator::Comma,
            Order::Increasing,
        )
        .with_header(&IMU_CSV_HEADER);
        Self { rows }
    }
}

impl ImuCsvReader<TextSource> {
    /// Opens a file (plain or compressed).
    pub fn open(path: &Path) -> Result<Self, DatasetError> {
        let (source, _) = open_text(path)?;
        Ok(Self::new(source, path.display().to_string()))
    }
}

impl<R: BufRead> Iterator for ImuCsvReader<R> {
    type Item = Result<ImuRecord, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        Some(self.rows.next()?.map(|(line, t, v)| ImuRecord {
            line,
            sample: ImuSample {
                t,
                accel_m_s2: Vector3::new(v[0], v[1], v[2]),
                gyro_rad_s: Vector3::new(v[3], v[4], v[5]),
            },
        }))
    }
}

/// Reads a whole IMU CSV; an error if it has no rows.
pub fn read_imu_csv(path: &Path) -> Result<Vec<ImuRecord>, DatasetError> {
    let rows: Vec<ImuRecord> = ImuCsvReader::open(path)?.collect::<Result<_, _>>()?;
    if rows.is_empty() {
        return Err(DatasetError::Empty { file: path.display().to_string(), what: "IMU rows" });
    }
    Ok(rows)
}

/// Parses IMU CSV text; `file` names it in errors.
pub fn parse_imu_csv(text: &str, file: &str) -> Result<Vec<ImuRecord>, DatasetError> {
    let rows: Vec<ImuRecord> =
        ImuCsvReader::new(text.as_bytes(), file).collect::<Result<_, _>>()?;
    if rows.is_empty() {
        return Err(DatasetError::Empty { file: file.to_owned(), what: "IMU rows" });
    }
    Ok(rows)
}

/// The `Imu` events of an IMU CSV, streamed (already in time order).
pub fn imu_csv_events(
    path: &Path,
) -> Result<impl Iterator<Item = Result<SensorEvent, DatasetError>> + Send + use<>, DatasetError> {
    Ok(ImuCsvReader::open(path)?.map(|r| r.map(|r| SensorEvent::Imu(r.sample))))
}
