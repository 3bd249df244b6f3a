//! Reading and writing g2o pose-graph files.
//!
//! # Tokens
//!
//! | token | fields after the token |
//! |---|---|
//! | `VERTEX_SE2` | `id x y θ` |
//! | `EDGE_SE2` | `i j dx dy dθ I11 I12 I13 I22 I23 I33` |
//! | `VERTEX_SE3:QUAT` | `id x y z qx qy qz qw` |
//! | `EDGE_SE3:QUAT` | `i j x y z qx qy qz qw` and 21 information values |
//! | `VERTEX_XY` (alias on input: `VERTEX_POINT_XY`) | `id x y` |
//! | `EDGE_SE2_XY` (alias on input: `EDGE_SE2_POINT_XY`) | `i_pose j_point zx zy I11 I12 I22` |
//! | `FIX` | `id [id ...]` |
//!
//! Information matrices are given as their upper triangle, row by row
//! (`for i in 0..D { for j in i..D { Ω[i][j] = Ω[j][i] = value } }`, as g2o reads them).
//! `EDGE_SE2` information is in `(x, y, θ)` order, which is already the SE(2) tangent order
//! `[v_x, v_y, ω]` of `slam-core`; `EDGE_SE2_XY` information is in `(x, y)` order.
//! `EDGE_SE3:QUAT` information is in the file's `(x, y, z, q_x, q_y, q_z)` order and is stored
//! in the graph in *our* SE(3) tangent order `[rotation; translation]`; how the quaternion block
//! is interpreted is chosen with [`QuaternionSemantics`] (GTSAM 4.3's `readG2o` reading by
//! default, as `architecture.md` §4 says).
//!
//! Ids are `u32`. Blank lines and lines whose first token starts with `#` are skipped; a token
//! starting with `#` after the fields starts a trailing comment. Vertex and edge quaternions are
//! normalised on read (as g2o does). Every malformed line gives a [`G2oError`] naming its 1-based
//! line number and the offending text.
//!
//! Every information matrix must be positive definite (`λ_min > 10⁻¹² · λ_max`, see
//! [`PD_RELATIVE_EPSILON`]); [`ReadOptions::repair_non_pd`] replaces one that is not by the
//! nearest positive-definite matrix instead (see [`PD_REPAIR_RELATIVE_FLOOR`]) and counts it in
//! [`G2oGraph::pd_repairs`].
//!
//! Files with edges but no vertex lines are valid: [`complete_initial_guess`] then builds the
//! poses from the odometry chain and a breadth-first spanning tree.
//!
//! Writing ([`write_g2o`], [`to_g2o_string`]) emits the same tokens (always `VERTEX_XY` and
//! `EDGE_SE2_XY`), vertices in ascending id, then `FIX` lines, then the edges in stored order,
//! with every number in Rust's shortest round-trip formatting, so that a written graph reads back
//! with identical information matrices and measurements.

mod error;
mod guess;
mod information;
mod read;
mod types;
mod validate;
mod write;

pub use error::{G2oError, G2oErrorKind, G2oFileError, VertexRole};
pub use guess::{InitialGuess, complete_initial_guess};
pub use information::{PD_RELATIVE_EPSILON, PD_REPAIR_RELATIVE_FLOOR, QuaternionSemantics};
pub use read::{ReadOptions, read_g2o, read_g2o_file};
pub use types::{Dimension, Edge, EdgeKind, G2oGraph, Vertex};
pub use write::{to_g2o_string, write_g2o, write_g2o_file};
