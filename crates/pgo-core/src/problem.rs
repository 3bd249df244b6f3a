//! A g2o graph as an optimisation problem: factors, initial values and the gauge.
//!
//! Poses are keyed `x<id>` and landmarks `l<id>` with the g2o vertex id as index. Edges become
//! [`BetweenFactor`]s and [`PointObservationFactor`]s with the edge's information and the chosen
//! robust kernel (3-D edges optionally g2o's own error, [`Se3EdgeError`]). The gauge is the file's `FIX` set; a file without `FIX` gets its lowest-id
//! pose fixed (what GTSAM's reference script does with a tight prior on the first pose).

use std::collections::BTreeSet;

use nalgebra::{DMatrix, Vector2};
use slam_core::graph::{FactorGraph, Key, KeyId, NoiseModel, RobustKernel, Values};
use slam_core::{Se2, Se3};

use crate::error::PgoError;
use crate::factors::{BetweenFactor, PointObservationFactor, QuaternionErrorBetweenFactor};
use crate::g2o::{EdgeKind, G2oGraph, Vertex};

/// The key of pose `id`.
pub fn pose_key(id: u32) -> KeyId {
    KeyId::new(b'x', id)
}

/// The key of landmark `id`.
pub fn landmark_key(id: u32) -> KeyId {
    KeyId::new(b'l', id)
}

/// A pose graph ready for [`crate::Optimizer`].
#[derive(Debug)]
pub struct Problem {
    /// One factor per edge, in file order.
    pub graph: FactorGraph,
    /// The vertices' values.
    pub values: Values,
    /// The gauge: held constant.
    pub fixed: BTreeSet<KeyId>,
}

fn noise(information: DMatrix<f64>, line: usize) -> Result<NoiseModel, PgoError> {
    NoiseModel::from_information(information)
        .map_err(|e| PgoError::Input(format!("line {line}: information matrix: {e}")))
}

/// The error an `EDGE_SE3:QUAT` edge becomes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Se3EdgeError {
    /// The SE(3) logarithm ([`BetweenFactor`], GTSAM's error) with the edge's information as
    /// it was read ([`crate::g2o::QuaternionSemantics`]): the project's default.
    #[default]
    Log,
    /// g2o's own `EdgeSE3` error `[t; q_xyz]` ([`QuaternionErrorBetweenFactor`]) with the
    /// file's information matrix as the line holds it (whatever the reading semantics: the
    /// conversion is undone exactly), so that the cost is g2o's `χ²/2` on the same graph.
    G2o,
}

impl Problem {
    /// Builds the problem with [`Se3EdgeError::Log`]; every edge's vertices must exist (run
    /// [`crate::g2o::complete_initial_guess`] first for files without vertices).
    pub fn from_g2o(g: &G2oGraph, kernel: RobustKernel) -> Result<Self, PgoError> {
        Self::from_g2o_with(g, kernel, Se3EdgeError::Log)
    }

    /// As [`Self::from_g2o`], with `se3_error` choosing the error of the 3-D edges.
    pub fn from_g2o_with(
        g: &G2oGraph,
        kernel: RobustKernel,
        se3_error: Se3EdgeError,
    ) -> Result<Self, PgoError> {
        let mut values = Values::new();
        for (id, v) in &g.vertices {
            match v {
                Vertex::Se2(p) => values.insert(Key::<Se2>::from_id(pose_key(*id)), *p)?,
                Vertex::Se3(p) => values.insert(Key::<Se3>::from_id(pose_key(*id)), *p)?,
                Vertex::PointXy(p) => {
                    values.insert(Key::<Vector2<f64>>::from_id(landmark_key(*id)), *p)?
                }
            }
        }
        let mut graph = FactorGraph::new();
        for e in &g.edges {
            let missing = |id: u32| {
                PgoError::Input(format!(
                    "line {}: edge names vertex {id}, which has no value",
                    e.line
                ))
            };
            let (a, b) = e.kind.vertex_ids();
            for id in [a, b] {
                if !g.vertices.contains_key(&id) {
                    return Err(missing(id));
                }
            }
            match &e.kind {
                EdgeKind::Se2 { from, to, measurement, information } => {
                    let n =
                        noise(DMatrix::from_column_slice(3, 3, information.as_slice()), e.line)?;
                    let f = BetweenFactor::new(
                        Key::<Se2>::from_id(pose_key(*from)),
                        Key::from_id(pose_key(*to)),
                        *measurement,
                        n,
                    )?;
                    graph.add(f.with_kernel(kernel));
                }
                EdgeKind::Se3 { from, to, measurement, information } => {
                    let (from, to) =
                        (Key::<Se3>::from_id(pose_key(*from)), Key::from_id(pose_key(*to)));
                    match se3_error {
                        Se3EdgeError::Log => {
                            let n = noise(
                                DMatrix::from_column_slice(6, 6, information.as_slice()),
                                e.line,
                            )?;
                            let f = BetweenFactor::new(from, to, *measurement, n)?;
                            graph.add(f.with_kernel(kernel));
                        }
                        Se3EdgeError::G2o => {
                            let file = g.quaternion_semantics.se3_information_to_file(information);
                            let n =
                                noise(DMatrix::from_column_slice(6, 6, file.as_slice()), e.line)?;
                            let f = QuaternionErrorBetweenFactor::new(from, to, *measurement, n)?;
                            graph.add(f.with_kernel(kernel));
                        }
                    }
                }
                EdgeKind::Se2Xy { pose, point, measurement, information } => {
                    let n =
                        noise(DMatrix::from_column_slice(2, 2, information.as_slice()), e.line)?;
                    let f = PointObservationFactor::new(
                        Key::<Se2>::from_id(pose_key(*pose)),
                        Key::<Vector2<f64>>::from_id(landmark_key(*point)),
                        *measurement,
                        n,
                    )?;
                    graph.add(f.with_kernel(kernel));
                }
            }
        }
        let mut fixed: BTreeSet<KeyId> = g
            .fixed
            .iter()
            .map(|id| match g.vertices.get(id) {
                Some(Vertex::PointXy(_)) => landmark_key(*id),
                _ => pose_key(*id),
            })
            .collect();
        if fixed.is_empty() {
            let first = g.vertices.iter().find(|(_, v)| v.is_pose()).map(|(id, _)| *id);
            fixed.extend(first.map(pose_key));
        }
        Ok(Self { graph, values, fixed })
    }

    /// Writes the optimised values back into the vertices of `g`.
    pub fn store_into(&self, g: &mut G2oGraph) -> Result<(), PgoError> {
        let ids: Vec<(u32, Vertex)> = g.vertices.iter().map(|(k, v)| (*k, *v)).collect();
        for (id, v) in ids {
            let nv = match v {
                Vertex::Se2(_) => Vertex::Se2(*self.values.get(Key::<Se2>::from_id(pose_key(id)))?),
                Vertex::Se3(_) => Vertex::Se3(*self.values.get(Key::<Se3>::from_id(pose_key(id)))?),
                Vertex::PointXy(_) => Vertex::PointXy(
                    *self.values.get(Key::<Vector2<f64>>::from_id(landmark_key(id)))?,
                ),
            };
            g.set_vertex(id, nv);
        }
        Ok(())
    }
}
