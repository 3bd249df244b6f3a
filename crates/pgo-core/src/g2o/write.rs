//! The g2o writer.

use core::fmt::Write as _;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use nalgebra::SMatrix;
use slam_core::So3;

use super::types::{EdgeKind, G2oGraph, Vertex};

/// An `f64` in Rust's shortest round-trip form: plain (`{}`) for `0` and magnitudes in
/// `[1e-5, 1e16)`, scientific (`{:e}`) otherwise, so that neither tiny nor huge values are
/// written as hundreds of digits. Both forms read back to the same `f64`.
struct Num(f64);

impl core::fmt::Display for Num {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let magnitude = self.0.abs();
        if self.0 == 0.0 || (1e-5..1e16).contains(&magnitude) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

/// Appends ` v` for each value of the upper triangle of `m`, row by row.
fn push_upper_triangle<const D: usize>(line: &mut String, m: &SMatrix<f64, D, D>) {
    for i in 0..D {
        for j in i..D {
            let _ = write!(line, " {}", Num(m[(i, j)]));
        }
    }
}

/// Appends ` qx qy qz qw` of a rotation, with `qw ≥ 0`.
fn push_quaternion(line: &mut String, rotation: &So3) {
    let q = rotation.to_quaternion();
    let q = q.quaternion();
    let sign = if q.w.is_sign_negative() { -1.0 } else { 1.0 };
    let _ = write!(
        line,
        " {} {} {} {}",
        Num(sign * q.i),
        Num(sign * q.j),
        Num(sign * q.k),
        Num(sign * q.w)
    );
}

/// Formats the graph line by line (each line with its `\n`) into `sink`.
fn emit(graph: &G2oGraph, mut sink: impl FnMut(&str) -> io::Result<()>) -> io::Result<()> {
    let mut line = String::with_capacity(512);
    for (&id, vertex) in &graph.vertices {
        line.clear();
        match vertex {
            Vertex::Se2(pose) => {
                let v = pose.to_xytheta();
                let _ = write!(line, "VERTEX_SE2 {id} {} {} {}", Num(v.x), Num(v.y), Num(v.z));
            }
            Vertex::Se3(pose) => {
                let t = pose.translation();
                let _ = write!(line, "VERTEX_SE3:QUAT {id} {} {} {}", Num(t.x), Num(t.y), Num(t.z));
                push_quaternion(&mut line, pose.rotation());
            }
            Vertex::PointXy(p) => {
                let _ = write!(line, "VERTEX_XY {id} {} {}", Num(p.x), Num(p.y));
            }
        }
        line.push('\n');
        sink(&line)?;
    }
    for &id in &graph.fixed {
        line.clear();
        let _ = writeln!(line, "FIX {id}");
        sink(&line)?;
    }
    for edge in &graph.edges {
        line.clear();
        match &edge.kind {
            EdgeKind::Se2 { from, to, measurement, information } => {
                let v = measurement.to_xytheta();
                let _ = write!(line, "EDGE_SE2 {from} {to} {} {} {}", Num(v.x), Num(v.y), Num(v.z));
                push_upper_triangle(&mut line, information);
            }
            EdgeKind::Se3 { from, to, measurement, information } => {
                let t = measurement.translation();
                let _ = write!(
                    line,
                    "EDGE_SE3:QUAT {from} {to} {} {} {}",
                    Num(t.x),
                    Num(t.y),
                    Num(t.z)
                );
                push_quaternion(&mut line, measurement.rotation());
                let file = graph.quaternion_semantics.se3_information_to_file(information);
                push_upper_triangle(&mut line, &file);
            }
            EdgeKind::Se2Xy { pose, point, measurement, information } => {
                let z = measurement;
                let _ = write!(line, "EDGE_SE2_XY {pose} {point} {} {}", Num(z.x), Num(z.y));
                push_upper_triangle(&mut line, information);
            }
        }
        line.push('\n');
        sink(&line)?;
    }
    Ok(())
}

/// Writes the graph in g2o format: vertices in ascending id, then one `FIX id` line per fixed
/// id, then the edges in stored order. Tokens are `VERTEX_SE2`, `VERTEX_SE3:QUAT`, `VERTEX_XY`,
/// `EDGE_SE2`, `EDGE_SE3:QUAT`, `EDGE_SE2_XY`; angles in `(−π, π]`; quaternions as
/// `qx qy qz qw` with `qw ≥ 0`; `EDGE_SE3:QUAT` information converted back to the file order
/// with the graph's [`QuaternionSemantics`](super::QuaternionSemantics); every number in Rust's
/// shortest round-trip form (scientific notation below `1e-5` and from `1e16` in magnitude).
///
/// The output is buffered internally; `out` need not be.
///
/// # Errors
///
/// The errors of `out`.
pub fn write_g2o<W: Write + ?Sized>(graph: &G2oGraph, out: &mut W) -> io::Result<()> {
    let mut out = BufWriter::with_capacity(1 << 16, out);
    emit(graph, |line| out.write_all(line.as_bytes()))?;
    out.flush()
}

/// The graph as g2o text (see [`write_g2o`]).
pub fn to_g2o_string(graph: &G2oGraph) -> String {
    let mut text = String::new();
    // Appending to a String cannot fail.
    let _ = emit(graph, |line| {
        text.push_str(line);
        Ok(())
    });
    text
}

/// Writes the graph to a file, creating or truncating it (see [`write_g2o`]).
///
/// # Errors
///
/// When the file cannot be created or written.
pub fn write_g2o_file(graph: &G2oGraph, path: impl AsRef<Path>) -> io::Result<()> {
    let mut file = std::fs::File::create(path)?;
    write_g2o(graph, &mut file)
}
