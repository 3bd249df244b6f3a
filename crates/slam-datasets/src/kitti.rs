//! KITTI odometry pose files: one pose per line, the first three rows of the 4×4 matrix
//! `world_from_body` written row-major (`r00 r01 r02 tx r10 r11 r12 ty r20 r21 r22 tz`).
//!
//! The files carry no time: frame `k` is the `k`-th line, and [`kitti_trajectory`] stamps it
//! with the `k`-th entry of a `times.txt` file ([`parse_kitti_times`], seconds, one per line) or,
//! without one, with `k` seconds, so that two KITTI files associate frame by frame.
//!
//! The ground-truth poses of the benchmark are of the **left camera** (`cam0`), not the LiDAR
//! (theory.md §F.5); convert with the calibration before comparing with LiDAR poses.
//!
//! The files are printed with about seven significant digits, so their rotation blocks are
//! orthonormal only to about 1e-6: a block within 1e-4 of a rotation is projected onto SO(3)
//! (the nearest rotation in the Frobenius norm), anything further is an error.

use std::path::Path;

use slam_core::nalgebra::{Matrix3, Vector3};
use slam_core::{Se3, So3, StampedPose, Timestamp, Trajectory};

use crate::error::{DatasetError, malformed};
use crate::text::{data_lines, fields, increasing, number, read_to_string, seconds};

/// How far from orthonormal (max |RᵀR − I|) a rotation block may be before it is rejected.
pub const KITTI_ORTHOGONALITY_TOLERANCE: f64 = 1e-4;

/// The field names, in order.
const NAMES: [&str; 12] =
    ["r00", "r01", "r02", "tx", "r10", "r11", "r12", "ty", "r20", "r21", "r22", "tz"];

/// Parses KITTI pose text; `file` names the source in errors.
pub fn parse_kitti(text: &str, file: &str) -> Result<Vec<Se3>, DatasetError> {
    let mut poses = Vec::new();
    for (line_no, line) in data_lines(text) {
        let f = fields::<12>(file, line_no, line, "row-major 3×4 [R | t]")?;
        let mut v = [0.0; 12];
        for k in 0..12 {
            v[k] = number(file, line_no, line, k, NAMES[k], f[k])?;
        }
        let r = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
        let orthogonality_error = (r.transpose() * r - Matrix3::identity()).amax();
        let determinant = r.determinant();
        if orthogonality_error > KITTI_ORTHOGONALITY_TOLERANCE || determinant <= 0.0 {
            return Err(DatasetError::NotARotation {
                file: file.to_owned(),
                line: line_no,
                orthogonality_error,
                determinant,
            });
        }
        let rotation = So3::from_matrix_orthonormalized(&r)
            .map_err(|e| malformed(file, line_no, format!("rotation block: {e}"), line))?;
        poses.push(Se3::new(rotation, Vector3::new(v[3], v[7], v[11])));
    }
    if poses.is_empty() {
        return Err(DatasetError::Empty { file: file.to_owned(), what: "poses" });
    }
    Ok(poses)
}

/// Reads a KITTI pose file.
pub fn read_kitti(path: &Path) -> Result<Vec<Se3>, DatasetError> {
    parse_kitti(&read_to_string(path)?, &path.display().to_string())
}

/// Parses a KITTI `times.txt` (decimal seconds, one per line, strictly increasing).
pub fn parse_kitti_times(text: &str, file: &str) -> Result<Vec<Timestamp>, DatasetError> {
    let mut times = Vec::new();
    for (line_no, line) in data_lines(text) {
        let [t] = fields::<1>(file, line_no, line, "t")?;
        let t = seconds(file, line_no, line, 0, t)?;
        increasing(file, line_no, times.last().copied(), t)?;
        times.push(t);
    }
    Ok(times)
}

/// Stamps KITTI poses: frame `k` at `times[k]`, or at `k` seconds without times. Errors when
/// the counts differ.
pub fn kitti_trajectory(
    poses: &[Se3],
    times: Option<&[Timestamp]>,
    file: &str,
) -> Result<Trajectory<Se3>, DatasetError> {
    if let Some(times) = times
        && times.len() != poses.len()
    {
        return Err(DatasetError::LengthMismatch {
            file: file.to_owned(),
            what: "times",
            expected: poses.len(),
            got: times.len(),
        });
    }
    let stamped = poses
        .iter()
        .enumerate()
        .map(|(k, pose)| {
            let t = match times {
                Some(times) => times[k],
                None => Timestamp::from_nanos(k as i64 * 1_000_000_000),
            };
            StampedPose { t, pose: *pose }
        })
        .collect();
    Trajectory::from_poses(stamped).map_err(|e| malformed(file, 0, e.to_string(), ""))
}

/// Writes poses as KITTI text, every number in Rust's shortest round-trip form.
pub fn format_kitti(poses: &[Se3]) -> String {
    let mut out = String::with_capacity(poses.len() * 200);
    for pose in poses {
        let r = pose.rotation().matrix();
        let t = pose.translation();
        for row in 0..3 {
            if row > 0 {
                out.push(' ');
            }
            out.push_str(&format!("{} {} {} {}", r[(row, 0)], r[(row, 1)], r[(row, 2)], t[row]));
        }
        out.push('\n');
    }
    out
}

/// Writes a KITTI pose file.
pub fn write_kitti(path: &Path, poses: &[Se3]) -> Result<(), DatasetError> {
    std::fs::write(path, format_kitti(poses)).map_err(|e| DatasetError::io(path, &e))
}
