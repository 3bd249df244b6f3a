//! Errors of the g2o reader and of the initial-guess builder.

use std::path::PathBuf;

/// The role a vertex id plays: the type of its vertex line, or the slot of the edge naming it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VertexRole {
    /// A planar pose (`VERTEX_SE2`, or a pose slot of `EDGE_SE2` / `EDGE_SE2_XY`).
    Se2Pose,
    /// A spatial pose (`VERTEX_SE3:QUAT`, or a slot of `EDGE_SE3:QUAT`).
    Se3Pose,
    /// A planar landmark (`VERTEX_XY`, or the point slot of `EDGE_SE2_XY`).
    PointXy,
}

impl core::fmt::Display for VertexRole {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Se2Pose => "an SE(2) pose (VERTEX_SE2)",
            Self::Se3Pose => "an SE(3) pose (VERTEX_SE3:QUAT)",
            Self::PointXy => "an XY landmark (VERTEX_XY)",
        })
    }
}

/// A g2o input error: the 1-based line it is on and what is wrong.
///
/// Whole-file problems ([`G2oErrorKind::Empty`]) name the last line (0 for empty text).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("line {line}: {kind}")]
pub struct G2oError {
    /// The 1-based line number.
    pub line: usize,
    /// What is wrong, with the offending text or value.
    pub kind: G2oErrorKind,
}

/// What is wrong with a line of a g2o file (or, for the initial guess, with the graph).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum G2oErrorKind {
    /// The first token of the line is not a supported g2o type.
    #[error(
        "unknown token `{token}`: supported are VERTEX_SE2, EDGE_SE2, VERTEX_SE3:QUAT, \
         EDGE_SE3:QUAT, VERTEX_XY, EDGE_SE2_XY (aliases VERTEX_POINT_XY, EDGE_SE2_POINT_XY) and \
         FIX; remove the line or convert it"
    )]
    UnknownToken {
        /// The token.
        token: String,
    },
    /// Fewer fields than the token needs.
    #[error("{token} needs {expected} fields after the token but the line has {found}")]
    TooFewFields {
        /// The token.
        token: &'static str,
        /// How many fields the token needs (at least this many for `FIX`).
        expected: usize,
        /// How many the line has.
        found: usize,
    },
    /// More fields than the token takes.
    #[error(
        "{token} takes {expected} fields after the token but the line has {found}; remove the \
         extra fields (or start a comment with `#`)"
    )]
    TooManyFields {
        /// The token.
        token: &'static str,
        /// How many fields the token takes.
        expected: usize,
        /// How many the line has.
        found: usize,
    },
    /// A field that should be a number is not one.
    #[error("{token} field `{field}` is `{text}`, which is not a number")]
    BadNumber {
        /// The token.
        token: &'static str,
        /// The name of the field.
        field: &'static str,
        /// The text of the field.
        text: String,
    },
    /// A number that is NaN or infinite.
    #[error("{token} field `{field}` is `{text}`, which is not finite; use a finite value")]
    NonFinite {
        /// The token.
        token: &'static str,
        /// The name of the field.
        field: &'static str,
        /// The text of the field.
        text: String,
    },
    /// A vertex id that is not an integer in `0..=u32::MAX`.
    #[error(
        "{token} field `{field}` is `{text}`, which is not a vertex id (an integer from 0 to \
         4294967295)"
    )]
    InvalidId {
        /// The token.
        token: &'static str,
        /// The name of the field.
        field: &'static str,
        /// The text of the field.
        text: String,
    },
    /// A quaternion with zero norm (it cannot be normalised).
    #[error(
        "{token} quaternion (qx, qy, qz, qw) = ({x}, {y}, {z}, {w}) has zero norm; give a unit \
         quaternion"
    )]
    BadQuaternion {
        /// The token.
        token: &'static str,
        /// `q_x`.
        x: f64,
        /// `q_y`.
        y: f64,
        /// `q_z`.
        z: f64,
        /// `q_w`.
        w: f64,
    },
    /// A second vertex line with an id already defined.
    #[error("vertex {id} is defined again (first on line {first_line}); ids must be unique")]
    DuplicateVertex {
        /// The id.
        id: u32,
        /// The line of the first definition.
        first_line: usize,
    },
    /// An edge (or the graph) uses an id in a role that contradicts its vertex type or an
    /// earlier use.
    #[error(
        "{token} uses vertex {id} as {expected}, but line {other_line} makes it {found}; an id \
         names one variable of one type"
    )]
    VertexTypeMismatch {
        /// The token of the line.
        token: &'static str,
        /// The id.
        id: u32,
        /// The role this line needs.
        expected: VertexRole,
        /// The role given elsewhere.
        found: VertexRole,
        /// The line that gave the other role (0 for a vertex built in memory).
        other_line: usize,
    },
    /// 2-D and 3-D types in one file.
    #[error(
        "{token} is {this_dimension}-D but line {first_line} ({first_token}) made this a \
         {first_dimension}-D file; a file holds either 2-D or 3-D types"
    )]
    MixedDimensions {
        /// The token of this line.
        token: &'static str,
        /// 2 or 3.
        this_dimension: u8,
        /// The first typed line.
        first_line: usize,
        /// Its token.
        first_token: &'static str,
        /// Its dimension, 2 or 3.
        first_dimension: u8,
    },
    /// An information matrix that is not (numerically) positive definite.
    #[error(
        "the information matrix is not positive definite: smallest eigenvalue {smallest} \
         (largest {largest}; need smallest > 1e-12 × largest); fix the file or read it with \
         `repair_non_pd` to replace it by the nearest positive-definite matrix"
    )]
    NonPositiveDefinite {
        /// The smallest eigenvalue (of the matrix in our tangent order).
        smallest: f64,
        /// The largest eigenvalue.
        largest: f64,
    },
    /// A non-positive-definite information matrix that cannot be repaired (no positive
    /// eigenvalue).
    #[error(
        "the information matrix has no positive eigenvalue (largest {largest}), so it cannot be \
         repaired; give this edge a positive-definite information matrix"
    )]
    UnrepairableInformation {
        /// The largest eigenvalue.
        largest: f64,
    },
    /// An edge or `FIX` naming an id that no vertex line defines, in a file that has vertex
    /// lines.
    #[error(
        "{token} names vertex {id}, which no vertex line defines; define it (a file without any \
         vertex lines gets its initial guess from the edges instead)"
    )]
    DanglingId {
        /// The token.
        token: &'static str,
        /// The id.
        id: u32,
    },
    /// An edge from a vertex to itself.
    #[error("{token} connects vertex {id} to itself; an edge needs two different vertices")]
    SelfLoop {
        /// The token.
        token: &'static str,
        /// The id.
        id: u32,
    },
    /// The text has no vertex and no edge.
    #[error("the file has no vertex and no edge line, so it is not a pose graph")]
    Empty,
    /// A pose without a vertex that no chain of edges connects to the first pose, so no initial
    /// guess can be built for it (the line is that of the first edge naming it).
    #[error(
        "pose {id} has no vertex and no chain of edges connects it to the first pose {root}; \
         give it a vertex line or connect it"
    )]
    Unreachable {
        /// The pose.
        id: u32,
        /// The first (lowest-id) pose, the root of the spanning tree.
        root: u32,
    },
}

impl G2oError {
    pub(crate) fn new(line: usize, kind: G2oErrorKind) -> Self {
        Self { line, kind }
    }
}

/// An error of [`read_g2o_file`](super::read_g2o_file): the file could not be read, or its
/// contents are not a valid g2o graph.
#[derive(Debug, thiserror::Error)]
pub enum G2oFileError {
    /// Opening or reading the file failed (including invalid UTF-8).
    ///
    /// The message includes the cause, so the cause is not also exposed as `source()` (error
    /// reporters that print the chain would repeat it).
    #[error("cannot read g2o file {}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        cause: std::io::Error,
    },
    /// The contents are malformed.
    #[error("{}: {cause}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The error, naming the line.
        cause: G2oError,
    },
}
