//! Initial guesses for a g2o graph: the file's vertices, the odometry chain, or the chordal
//! relaxation (theory.md §E.5).

use std::collections::BTreeMap;

use slam_core::{LieGroup, Se2, Se3};

use crate::chordal::{
    ChordalError, RelativePose2, RelativePose3, chordal_initialization_2d,
    chordal_initialization_3d,
};
use crate::g2o::{
    Dimension, EdgeKind, G2oError, G2oGraph, InitialGuess, Vertex, complete_initial_guess,
};

/// Where the initial poses come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum InitMode {
    /// The file's vertices; missing ones from the odometry chain and a spanning tree.
    #[default]
    File,
    /// Ignore the file's pose vertices: compose the odometry chain (spanning tree where it is
    /// broken) from the lowest-id pose at its file value, or at the origin.
    Odometry,
    /// Chordal relaxation of the rotations, then translations by linear least squares,
    /// anchored at the gauge pose (the first `FIX`, else the lowest id) at its file value.
    Chordal,
}

/// Why an initial guess could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InitError {
    /// From the file's structure.
    #[error(transparent)]
    G2o(#[from] G2oError),
    /// From the chordal solver.
    #[error("chordal initialisation: {0}")]
    Chordal(#[from] ChordalError),
}

/// Fills the vertices of `g` according to `mode`; the report says where the poses came from
/// (for [`InitMode::Chordal`], the odometry counts describe only the landmarks' and the
/// fallback's share: every pose comes from the relaxation).
pub fn initialize(g: &mut G2oGraph, mode: InitMode) -> Result<InitialGuess, InitError> {
    match mode {
        InitMode::File => Ok(complete_initial_guess(g)?),
        InitMode::Odometry => {
            let anchor = g.pose_ids().into_iter().next().and_then(|id| g.vertex(id).copied());
            g.vertices.retain(|_, v| !v.is_pose());
            let report = complete_initial_guess(g)?;
            if let Some(a) = anchor {
                reanchor(g, a);
            }
            Ok(report)
        }
        InitMode::Chordal => {
            // Anything missing first (so every pose exists), then overwrite the poses.
            let report = complete_initial_guess(g)?;
            chordal(g)?;
            Ok(report)
        }
    }
}

/// Moves every vertex rigidly so that the lowest-id pose (which the odometry guess put at the
/// origin) sits at `anchor`.
fn reanchor(g: &mut G2oGraph, anchor: Vertex) {
    let Some(first) = g.pose_ids().into_iter().next() else { return };
    let moved: Vec<(u32, Vertex)> = g
        .vertices
        .iter()
        .map(|(id, v)| {
            let nv = match (anchor, g.vertices[&first], v) {
                (Vertex::Se2(a), Vertex::Se2(o), Vertex::Se2(p)) => {
                    Vertex::Se2(a.compose(&o.inverse()).compose(p))
                }
                (Vertex::Se2(a), Vertex::Se2(o), Vertex::PointXy(p)) => {
                    let t = a.compose(&o.inverse());
                    Vertex::PointXy(t.transform_point(&nalgebra::Point2::from(*p)).coords)
                }
                (Vertex::Se3(a), Vertex::Se3(o), Vertex::Se3(p)) => {
                    Vertex::Se3(a.compose(&o.inverse()).compose(p))
                }
                _ => *v,
            };
            (*id, nv)
        })
        .collect();
    for (id, v) in moved {
        g.set_vertex(id, v);
    }
}

fn chordal(g: &mut G2oGraph) -> Result<(), InitError> {
    let ids: Vec<u32> = g.pose_ids().into_iter().collect();
    let index: BTreeMap<u32, usize> = ids.iter().enumerate().map(|(i, id)| (*id, i)).collect();
    let anchor_id = g.fixed.iter().copied().find(|id| index.contains_key(id)).unwrap_or(ids[0]);
    let anchor = index[&anchor_id];
    match g.dimension {
        Dimension::Two => {
            let edges: Vec<RelativePose2> = g
                .edges
                .iter()
                .filter_map(|e| match e.kind {
                    EdgeKind::Se2 { from, to, measurement, information } => Some(RelativePose2 {
                        from: index[&from],
                        to: index[&to],
                        measurement,
                        information,
                    }),
                    _ => None,
                })
                .collect();
            let poses = chordal_initialization_2d(ids.len(), &edges, anchor)?;
            let base =
                g.vertex(anchor_id).and_then(Vertex::as_se2).copied().unwrap_or(Se2::identity());
            for (id, p) in ids.iter().zip(poses) {
                g.set_vertex(*id, Vertex::Se2(base.compose(&p)));
            }
        }
        Dimension::Three => {
            let edges: Vec<RelativePose3> = g
                .edges
                .iter()
                .filter_map(|e| match e.kind {
                    EdgeKind::Se3 { from, to, measurement, information } => Some(RelativePose3 {
                        from: index[&from],
                        to: index[&to],
                        measurement,
                        information,
                    }),
                    _ => None,
                })
                .collect();
            let poses = chordal_initialization_3d(ids.len(), &edges, anchor)?;
            let base =
                g.vertex(anchor_id).and_then(Vertex::as_se3).copied().unwrap_or(Se3::identity());
            for (id, p) in ids.iter().zip(poses) {
                g.set_vertex(*id, Vertex::Se3(base.compose(&p)));
            }
        }
    }
    Ok(())
}
