//! Relations files of Kümmerle et al. 2009 (the CARMEN logs' `*.relations`): one relation per
//! line, `t1 t2 x y z roll pitch yaw`, the pose of the scan at `t2` in the frame of the scan at
//! `t1` (`δ = x(t1)⁻¹ · x(t2)`), with `t1`, `t2` the FLASER `ipc_timestamp`s of the raw log
//! (`../shared/datasets/README.md`, carmen/).
//!
//! The rotation is `Rz(yaw) · Ry(pitch) · Rx(roll)`; the published 2-D files have zero `z`,
//! `roll` and `pitch`. Unlike a trajectory, relations are in no particular order.

use std::path::Path;

use slam_core::nalgebra::Vector3;
use slam_core::{LieGroup, Se3, So3, Timestamp};

use crate::error::DatasetError;
use crate::text::{data_lines, fields, number, read_to_string, seconds};

/// The field names, in order.
const NAMES: [&str; 8] = ["t1", "t2", "x", "y", "z", "roll", "pitch", "yaw"];

/// One line of a relations file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelationRecord {
    /// 1-based line in the file.
    pub line: usize,
    /// Time of the scan whose frame the relation is expressed in.
    pub t_from: Timestamp,
    /// Time of the other scan.
    pub t_to: Timestamp,
    /// `from_from_to`: the pose at `t_to` in the frame of the pose at `t_from`.
    pub from_from_to: Se3,
}

/// Parses relations text; `file` names the source in errors.
pub fn parse_relations(text: &str, file: &str) -> Result<Vec<RelationRecord>, DatasetError> {
    let mut out = Vec::new();
    for (line_no, line) in data_lines(text) {
        let f = fields::<8>(file, line_no, line, "t1 t2 x y z roll pitch yaw")?;
        let t_from = seconds(file, line_no, line, 0, f[0])?;
        let t_to = seconds(file, line_no, line, 1, f[1])?;
        let mut v = [0.0; 6];
        for k in 0..6 {
            v[k] = number(file, line_no, line, k + 2, NAMES[k + 2], f[k + 2])?;
        }
        let [x, y, z, roll, pitch, yaw] = v;
        let rotation = So3::rz(yaw).compose(&So3::ry(pitch)).compose(&So3::rx(roll));
        out.push(RelationRecord {
            line: line_no,
            t_from,
            t_to,
            from_from_to: Se3::new(rotation, Vector3::new(x, y, z)),
        });
    }
    if out.is_empty() {
        return Err(DatasetError::Empty { file: file.to_owned(), what: "relations" });
    }
    Ok(out)
}

/// Reads a relations file.
pub fn read_relations(path: &Path) -> Result<Vec<RelationRecord>, DatasetError> {
    parse_relations(&read_to_string(path)?, &path.display().to_string())
}

/// The `roll, pitch, yaw` of `Rz(yaw) · Ry(pitch) · Rx(roll)` (pitch in `[−π/2, π/2]`).
pub fn roll_pitch_yaw(rotation: &So3) -> (f64, f64, f64) {
    let r = rotation.matrix();
    let pitch = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let roll = r[(2, 1)].atan2(r[(2, 2)]);
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    (roll, pitch, yaw)
}

/// Writes relations as text in the file format (times with nine decimals, numbers in Rust's
/// shortest round-trip form).
pub fn format_relations(relations: &[RelationRecord]) -> String {
    let mut out = String::new();
    for r in relations {
        let t = r.from_from_to.translation();
        let (roll, pitch, yaw) = roll_pitch_yaw(r.from_from_to.rotation());
        out.push_str(&format!(
            "{} {} {} {} {} {roll} {pitch} {yaw}\n",
            r.t_from, r.t_to, t.x, t.y, t.z
        ));
    }
    out
}
