//! TUM RGB-D trajectory files: one pose per line, `t tx ty tz qx qy qz qw`.
//!
//! `t` is decimal seconds (read digit by digit into nanoseconds), the translation is the body
//! origin in the world and the quaternion (Hamilton, **x y z w** order, as the TUM benchmark and
//! evo write it) the body orientation: the pose is `world_from_body`. The quaternion is
//! normalised on reading, as evo's `quaternion_matrix` does. Blank lines and `#` comments are
//! skipped; fields are separated by any whitespace.
//!
//! Stricter than evo: times must strictly increase (evo falls back to a linear search for
//! unsorted files), and a NaN or infinite field is an error naming its line.

use std::path::Path;

use slam_core::nalgebra::Vector3;
use slam_core::{Se3, So3, StampedPose, Trajectory};

use crate::error::{DatasetError, malformed};
use crate::text::{data_lines, fields, increasing, number, read_to_string, seconds};

/// The field names, in order.
const NAMES: [&str; 8] = ["t", "tx", "ty", "tz", "qx", "qy", "qz", "qw"];

/// Parses TUM text; `file` names the source in errors.
pub fn parse_tum(text: &str, file: &str) -> Result<Trajectory<Se3>, DatasetError> {
    let mut poses = Vec::new();
    let mut prev = None;
    for (line_no, line) in data_lines(text) {
        let f = fields::<8>(file, line_no, line, "t tx ty tz qx qy qz qw")?;
        let t = seconds(file, line_no, line, 0, f[0])?;
        let mut v = [0.0; 7];
        for k in 0..7 {
            v[k] = number(file, line_no, line, k + 1, NAMES[k + 1], f[k + 1])?;
        }
        increasing(file, line_no, prev, t)?;
        prev = Some(t);
        let [x, y, z, qx, qy, qz, qw] = v;
        let rotation = So3::from_quaternion_wxyz(qw, qx, qy, qz)
            .map_err(|_| DatasetError::ZeroQuaternion { file: file.to_owned(), line: line_no })?;
        poses.push(StampedPose { t, pose: Se3::new(rotation, Vector3::new(x, y, z)) });
    }
    if poses.is_empty() {
        return Err(DatasetError::Empty { file: file.to_owned(), what: "poses" });
    }
    // The times increase (checked line by line above), so this cannot fail.
    Trajectory::from_poses(poses).map_err(|e| malformed(file, 0, e.to_string(), ""))
}

/// Reads a TUM file.
pub fn read_tum(path: &Path) -> Result<Trajectory<Se3>, DatasetError> {
    parse_tum(&read_to_string(path)?, &path.display().to_string())
}

/// Writes a trajectory as TUM text: times with nine decimals, every other number in Rust's
/// shortest round-trip form, the quaternion with `qw ≥ 0`.
pub fn format_tum(trajectory: &Trajectory<Se3>) -> String {
    let mut out = String::with_capacity(trajectory.len() * 120);
    for p in trajectory {
        let t = p.pose.translation();
        let q = p.pose.rotation().to_quaternion();
        let (mut qx, mut qy, mut qz, mut qw) = (q.i, q.j, q.k, q.w);
        if qw < 0.0 {
            (qx, qy, qz, qw) = (-qx, -qy, -qz, -qw);
        }
        out.push_str(&format!("{} {} {} {} {qx} {qy} {qz} {qw}\n", p.t, t.x, t.y, t.z));
    }
    out
}

/// Writes a TUM file.
pub fn write_tum(path: &Path, trajectory: &Trajectory<Se3>) -> Result<(), DatasetError> {
    std::fs::write(path, format_tum(trajectory)).map_err(|e| DatasetError::io(path, &e))
}
