//! The data read from and written to a g2o file.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{Matrix2, Matrix3, Matrix6, Vector2};
use slam_core::{Se2, Se3};

use super::information::QuaternionSemantics;

/// Whether a graph holds planar (SE(2), with XY landmarks) or spatial (SE(3)) poses. A g2o file
/// holds one or the other, never both.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Dimension {
    /// `VERTEX_SE2`, `EDGE_SE2`, `VERTEX_XY`, `EDGE_SE2_XY`.
    Two,
    /// `VERTEX_SE3:QUAT`, `EDGE_SE3:QUAT`.
    Three,
}

/// A vertex: the initial (or optimised) value of one variable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Vertex {
    /// `VERTEX_SE2 id x y θ`: the pose `world_from_body` in the plane.
    Se2(Se2),
    /// `VERTEX_SE3:QUAT id x y z qx qy qz qw`: the pose `world_from_body` in space.
    Se3(Se3),
    /// `VERTEX_XY id x y`: a planar landmark position in the world frame.
    PointXy(Vector2<f64>),
}

impl Vertex {
    /// The planar pose, if this is a [`Vertex::Se2`].
    pub fn as_se2(&self) -> Option<&Se2> {
        match self {
            Self::Se2(pose) => Some(pose),
            _ => None,
        }
    }
    /// The spatial pose, if this is a [`Vertex::Se3`].
    pub fn as_se3(&self) -> Option<&Se3> {
        match self {
            Self::Se3(pose) => Some(pose),
            _ => None,
        }
    }
    /// The landmark position, if this is a [`Vertex::PointXy`].
    pub fn as_point_xy(&self) -> Option<&Vector2<f64>> {
        match self {
            Self::PointXy(point) => Some(point),
            _ => None,
        }
    }
    /// Whether this is a pose (SE(2) or SE(3)) rather than a landmark.
    pub fn is_pose(&self) -> bool {
        matches!(self, Self::Se2(_) | Self::Se3(_))
    }
}

/// One edge (measurement) of the graph.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Edge {
    /// The 1-based line of the file the edge was read from (0 for an edge built in memory);
    /// errors about the edge name this line.
    pub line: usize,
    /// What the edge measures.
    pub kind: EdgeKind,
}

/// The measurement of an edge and its information matrix.
#[derive(Clone, Copy, Debug, PartialEq)]
#[expect(
    clippy::large_enum_variant,
    reason = "a graph's edges are all 2-D or all 3-D; boxing would cost an allocation per edge"
)]
pub enum EdgeKind {
    /// `EDGE_SE2 from to dx dy dθ` + 6 information values: the measured pose of `to` in the
    /// frame of `from` (`from_from_to`).
    Se2 {
        /// The first pose.
        from: u32,
        /// The second pose.
        to: u32,
        /// `from_from_to`.
        measurement: Se2,
        /// Information in the SE(2) tangent order `[v_x, v_y, ω]`, which is the file's
        /// `(x, y, θ)` order.
        information: Matrix3<f64>,
    },
    /// `EDGE_SE3:QUAT from to x y z qx qy qz qw` + 21 information values: the measured pose of
    /// `to` in the frame of `from`.
    Se3 {
        /// The first pose.
        from: u32,
        /// The second pose.
        to: u32,
        /// `from_from_to`, its quaternion normalised on read.
        measurement: Se3,
        /// Information in our SE(3) tangent order `[rotation; translation]`: rows and columns
        /// 0–2 belong to the rotation vector, 3–5 to the translation. How it was converted from
        /// the file's `(x, y, z, q_x, q_y, q_z)` order is [`G2oGraph::quaternion_semantics`].
        information: Matrix6<f64>,
    },
    /// `EDGE_SE2_XY pose point zx zy I11 I12 I22`: the landmark `point` observed in the frame
    /// of `pose` (`z = pose⁻¹ · point`).
    Se2Xy {
        /// The observing pose.
        pose: u32,
        /// The landmark.
        point: u32,
        /// The landmark position in the frame of the pose.
        measurement: Vector2<f64>,
        /// Information in `(x, y)` order.
        information: Matrix2<f64>,
    },
}

impl EdgeKind {
    /// The two vertex ids `(first, second)`: `(from, to)` or `(pose, point)`.
    pub fn vertex_ids(&self) -> (u32, u32) {
        match *self {
            Self::Se2 { from, to, .. } | Self::Se3 { from, to, .. } => (from, to),
            Self::Se2Xy { pose, point, .. } => (pose, point),
        }
    }
    /// The dimension of the graph this edge can belong to.
    pub fn dimension(&self) -> Dimension {
        match self {
            Self::Se2 { .. } | Self::Se2Xy { .. } => Dimension::Two,
            Self::Se3 { .. } => Dimension::Three,
        }
    }
}

/// A pose graph as read from a g2o file. Pure data: every field is public, and the graph is
/// written back by [`write_g2o`](super::write_g2o) exactly as it stands (for instance after
/// replacing the vertices by optimised values with [`G2oGraph::set_vertex`]).
#[derive(Clone, Debug, PartialEq)]
pub struct G2oGraph {
    /// Planar or spatial.
    pub dimension: Dimension,
    /// The vertices by id. Files without vertex lines leave this empty until
    /// [`complete_initial_guess`](super::complete_initial_guess) fills it.
    pub vertices: BTreeMap<u32, Vertex>,
    /// The edges in file order.
    pub edges: Vec<Edge>,
    /// Ids named by `FIX` lines (held constant by the optimiser: the gauge).
    pub fixed: BTreeSet<u32>,
    /// How many information matrices were not positive definite and were repaired
    /// (only with [`ReadOptions::repair_non_pd`](super::ReadOptions::repair_non_pd)).
    pub pd_repairs: usize,
    /// How `EDGE_SE3:QUAT` information was converted on read; writing applies the inverse.
    pub quaternion_semantics: QuaternionSemantics,
}

impl G2oGraph {
    /// An empty graph, to be filled in memory.
    pub fn new(dimension: Dimension, quaternion_semantics: QuaternionSemantics) -> Self {
        Self {
            dimension,
            vertices: BTreeMap::new(),
            edges: Vec::new(),
            fixed: BTreeSet::new(),
            pd_repairs: 0,
            quaternion_semantics,
        }
    }

    /// Inserts or replaces the vertex `id`, returning the previous value.
    pub fn set_vertex(&mut self, id: u32, vertex: Vertex) -> Option<Vertex> {
        self.vertices.insert(id, vertex)
    }

    /// The vertex `id`, if present.
    pub fn vertex(&self, id: u32) -> Option<&Vertex> {
        self.vertices.get(&id)
    }

    /// The number of pose vertices (SE(2) or SE(3)).
    pub fn n_poses(&self) -> usize {
        self.vertices.values().filter(|v| v.is_pose()).count()
    }

    /// The number of landmark vertices.
    pub fn n_landmarks(&self) -> usize {
        self.vertices.values().filter(|v| !v.is_pose()).count()
    }

    /// The ids of the poses named anywhere in the graph (by a pose vertex or by the pose slot
    /// of an edge), ascending.
    pub fn pose_ids(&self) -> BTreeSet<u32> {
        let mut ids: BTreeSet<u32> =
            self.vertices.iter().filter(|(_, v)| v.is_pose()).map(|(&id, _)| id).collect();
        for edge in &self.edges {
            match edge.kind {
                EdgeKind::Se2 { from, to, .. } | EdgeKind::Se3 { from, to, .. } => {
                    ids.insert(from);
                    ids.insert(to);
                }
                EdgeKind::Se2Xy { pose, .. } => {
                    ids.insert(pose);
                }
            }
        }
        ids
    }
}
