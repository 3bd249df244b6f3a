//! Consistency of the ids named by edges with the vertices.

use std::collections::{BTreeMap, HashMap};

use super::error::{G2oError, G2oErrorKind, VertexRole};
use super::types::{Dimension, Edge, EdgeKind, Vertex};

/// The role of a vertex.
pub(super) fn vertex_role(vertex: &Vertex) -> VertexRole {
    match vertex {
        Vertex::Se2(_) => VertexRole::Se2Pose,
        Vertex::Se3(_) => VertexRole::Se3Pose,
        Vertex::PointXy(_) => VertexRole::PointXy,
    }
}

/// The token an edge is written with.
pub(super) fn edge_token(kind: &EdgeKind) -> &'static str {
    match kind {
        EdgeKind::Se2 { .. } => "EDGE_SE2",
        EdgeKind::Se3 { .. } => "EDGE_SE3:QUAT",
        EdgeKind::Se2Xy { .. } => "EDGE_SE2_XY",
    }
}

/// The two (id, role) slots of an edge.
pub(super) fn edge_slots(kind: &EdgeKind) -> [(u32, VertexRole); 2] {
    match *kind {
        EdgeKind::Se2 { from, to, .. } => [(from, VertexRole::Se2Pose), (to, VertexRole::Se2Pose)],
        EdgeKind::Se3 { from, to, .. } => [(from, VertexRole::Se3Pose), (to, VertexRole::Se3Pose)],
        EdgeKind::Se2Xy { pose, point, .. } => {
            [(pose, VertexRole::Se2Pose), (point, VertexRole::PointXy)]
        }
    }
}

fn dimension_number(dimension: Dimension) -> u8 {
    match dimension {
        Dimension::Two => 2,
        Dimension::Three => 3,
    }
}

/// Checks, in edge order, that every edge fits the graph's dimension and names each id in a
/// role consistent with its vertex (or, for ids without a vertex, with its first use).
///
/// With `dangling_is_error`, an id without a vertex is an error when `vertices` is not empty.
/// Returns the roles of the ids that have no vertex, with the line of their first use.
pub(super) fn check_references(
    dimension: Dimension,
    vertices: &BTreeMap<u32, Vertex>,
    vertex_line: impl Fn(u32) -> usize,
    edges: &[Edge],
    dangling_is_error: bool,
) -> Result<HashMap<u32, (VertexRole, usize)>, G2oError> {
    let dangling_is_error = dangling_is_error && !vertices.is_empty();
    let mut implied: HashMap<u32, (VertexRole, usize)> = HashMap::new();
    for edge in edges {
        let token = edge_token(&edge.kind);
        let edge_dimension = edge.kind.dimension();
        if edge_dimension != dimension {
            return Err(G2oError::new(
                edge.line,
                G2oErrorKind::MixedDimensions {
                    token,
                    this_dimension: dimension_number(edge_dimension),
                    first_line: 0,
                    first_token: "the graph",
                    first_dimension: dimension_number(dimension),
                },
            ));
        }
        for (id, expected) in edge_slots(&edge.kind) {
            let (found, other_line) = match vertices.get(&id) {
                Some(vertex) => (vertex_role(vertex), vertex_line(id)),
                None if dangling_is_error => {
                    return Err(G2oError::new(edge.line, G2oErrorKind::DanglingId { token, id }));
                }
                None => *implied.entry(id).or_insert((expected, edge.line)),
            };
            if found != expected {
                return Err(G2oError::new(
                    edge.line,
                    G2oErrorKind::VertexTypeMismatch { token, id, expected, found, other_line },
                ));
            }
        }
    }
    Ok(implied)
}
