//! The initial guess for graphs whose pose (or landmark) vertices are missing.

use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};

use nalgebra::Point2;
use slam_core::LieGroup;

use super::error::{G2oError, G2oErrorKind};
use super::types::{Dimension, EdgeKind, G2oGraph, Vertex};
use super::validate::check_references;

/// Where the vertices of a graph came from after [`complete_initial_guess`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InitialGuess {
    /// Poses that already had a vertex.
    pub poses_from_file: usize,
    /// Poses composed along the odometry chain (edges `i → i+1`), including the first pose
    /// when it was placed at the origin.
    pub poses_from_odometry: usize,
    /// Poses reached through the breadth-first spanning tree where the chain is broken.
    pub poses_from_spanning_tree: usize,
    /// Landmarks that already had a vertex.
    pub landmarks_from_file: usize,
    /// Landmarks placed from their first `EDGE_SE2_XY` observation (`pose · z`).
    pub landmarks_from_observations: usize,
}

/// A pose-pose edge: `from`, `to`, the measurement `from_from_to`.
struct PoseEdge<P> {
    from: u32,
    to: u32,
    measurement: P,
}

/// The poses computed so far and the counts of how.
struct Propagation<'a, P> {
    poses: BTreeMap<u32, P>,
    edges: &'a [PoseEdge<P>],
    /// `i ↦` index of the first edge `i → i+1` in file order.
    chain: HashMap<u32, usize>,
    n_odometry: usize,
    n_tree: usize,
}

impl<P: Clone> Propagation<'_, P> {
    /// Composes the chain `id → id+1 → …` while the next pose is missing and its odometry
    /// edge exists.
    fn extend_chain<const N: usize>(&mut self, missing: &HashSet<u32>, mut id: u32)
    where
        P: LieGroup<N>,
    {
        while let Some(&e) = self.chain.get(&id) {
            let next = self.edges[e].to;
            if !missing.contains(&next) || self.poses.contains_key(&next) {
                break;
            }
            let pose = self.poses[&id].compose(&self.edges[e].measurement);
            self.poses.insert(next, pose);
            self.n_odometry += 1;
            id = next;
        }
    }
}

/// Fills the missing pose vertices of `graph` (poses of type `P`, read from and written to
/// vertices by `as_pose` and `wrap`, measured by the edges `edge` selects) by [`propagate`];
/// returns how many came from the chain and from the tree, or `(unreachable id, root)`.
fn fill_poses<const N: usize, P: LieGroup<N> + Copy>(
    graph: &mut G2oGraph,
    pose_ids: &[u32],
    as_pose: fn(&Vertex) -> Option<&P>,
    wrap: fn(P) -> Vertex,
    edge: fn(&EdgeKind) -> Option<PoseEdge<P>>,
) -> Result<(usize, usize), (u32, u32)> {
    let known = graph.vertices.iter().filter_map(|(&id, v)| as_pose(v).map(|p| (id, *p))).collect();
    let edges: Vec<PoseEdge<P>> = graph.edges.iter().filter_map(|e| edge(&e.kind)).collect();
    let done = propagate(known, pose_ids, &edges)?;
    for (id, pose) in done.poses {
        graph.vertices.entry(id).or_insert(wrap(pose));
    }
    Ok((done.n_odometry, done.n_tree))
}

/// The result of [`propagate`]: every pose, and how many came from the chain and the tree.
struct Propagated<P> {
    poses: BTreeMap<u32, P>,
    n_odometry: usize,
    n_tree: usize,
}

/// The poses of the graph's pose ids without a vertex, by the chain-then-spanning-tree rule,
/// or `(lowest unreachable id, root)`.
fn propagate<const N: usize, P: LieGroup<N>>(
    known: BTreeMap<u32, P>,
    pose_ids: &[u32],
    edges: &[PoseEdge<P>],
) -> Result<Propagated<P>, (u32, u32)> {
    let Some(&root) = pose_ids.first() else {
        return Ok(Propagated { poses: known, n_odometry: 0, n_tree: 0 });
    };
    let missing: HashSet<u32> =
        pose_ids.iter().copied().filter(|id| !known.contains_key(id)).collect();
    let mut chain = HashMap::new();
    let mut adjacency: HashMap<u32, Vec<(u32, usize, bool)>> = HashMap::new();
    for (index, edge) in edges.iter().enumerate() {
        if edge.from.checked_add(1) == Some(edge.to) {
            chain.entry(edge.from).or_insert(index);
        }
        adjacency.entry(edge.from).or_default().push((edge.to, index, true));
        adjacency.entry(edge.to).or_default().push((edge.from, index, false));
    }
    // Neighbours in ascending id; between the same pair, the first edge in file order.
    for list in adjacency.values_mut() {
        list.sort_unstable_by_key(|&(neighbour, index, _)| (neighbour, index));
    }
    let mut state = Propagation { poses: known, edges, chain, n_odometry: 0, n_tree: 0 };
    if let std::collections::btree_map::Entry::Vacant(entry) = state.poses.entry(root) {
        entry.insert(P::identity());
        state.n_odometry += 1;
    }
    // The odometry chain from every known pose, in ascending id.
    for &id in pose_ids {
        if state.poses.contains_key(&id) {
            state.extend_chain(&missing, id);
        }
    }
    // Breadth-first spanning tree from the root where the chain is broken.
    if state.poses.len() < pose_ids.len() {
        let mut visited = HashSet::from([root]);
        let mut queue = VecDeque::from([root]);
        while let Some(u) = queue.pop_front() {
            let Some(neighbours) = adjacency.get(&u) else { continue };
            for &(v, index, forward) in neighbours {
                if !visited.insert(v) {
                    continue;
                }
                if !state.poses.contains_key(&v) {
                    let z = &edges[index].measurement;
                    let step = if forward { z.clone() } else { z.inverse() };
                    let pose = state.poses[&u].compose(&step);
                    state.poses.insert(v, pose);
                    state.n_tree += 1;
                    state.extend_chain(&missing, v);
                }
                queue.push_back(v);
            }
        }
    }
    if let Some(&id) = pose_ids.iter().find(|id| !state.poses.contains_key(id)) {
        return Err((id, root));
    }
    Ok(Propagated { poses: state.poses, n_odometry: state.n_odometry, n_tree: state.n_tree })
}

/// Fills in the vertices a graph is missing, so that it can be optimised: the poses of a file
/// with edges but no vertex lines (or any pose id without a vertex), and landmarks without a
/// vertex. Vertices already present are kept unchanged.
///
/// The rule (deterministic):
/// 1. The first pose is the lowest pose id; if it has no vertex it is placed at the origin.
/// 2. The odometry chain: from every pose with a value, in ascending id, the pose `i + 1` is
///    `pose_i · Z` with `Z` the first edge `i → i+1` in file order, as long as such edges exist.
/// 3. Where the chain is broken, a breadth-first spanning tree from the first pose over the
///    pose-pose edges in either direction (a measurement traversed backwards is inverted):
///    neighbours are visited in ascending id, and between the same two poses the first edge in
///    file order is used. Each pose the tree reaches is followed by its own odometry chain
///    (step 2) before the search goes on.
/// 4. Landmarks without a vertex are placed at `pose · z` of their first `EDGE_SE2_XY`
///    observation in file order.
///
/// # Errors
///
/// [`G2oErrorKind::Unreachable`] for the lowest pose without a vertex that no edge path joins
/// to the first pose (naming the line of the first edge that names it);
/// [`G2oErrorKind::VertexTypeMismatch`] or [`G2oErrorKind::MixedDimensions`] for a graph built
/// in memory whose edges contradict its vertices or its dimension.
pub fn complete_initial_guess(graph: &mut G2oGraph) -> Result<InitialGuess, G2oError> {
    check_references(graph.dimension, &graph.vertices, |_| 0, &graph.edges, false)?;
    let pose_ids: Vec<u32> = graph.pose_ids().into_iter().collect();
    let mut report = InitialGuess {
        poses_from_file: pose_ids.iter().filter(|id| graph.vertices.contains_key(id)).count(),
        landmarks_from_file: graph.n_landmarks(),
        ..InitialGuess::default()
    };
    let unreachable = |graph: &G2oGraph, (id, root): (u32, u32)| {
        let line = graph
            .edges
            .iter()
            .find(|e| {
                let (a, b) = e.kind.vertex_ids();
                a == id || b == id
            })
            .map_or(0, |e| e.line);
        G2oError::new(line, G2oErrorKind::Unreachable { id, root })
    };
    if report.poses_from_file < pose_ids.len() {
        let done = match graph.dimension {
            Dimension::Two => {
                fill_poses(graph, &pose_ids, Vertex::as_se2, Vertex::Se2, |k| match *k {
                    EdgeKind::Se2 { from, to, measurement, .. } => {
                        Some(PoseEdge { from, to, measurement })
                    }
                    _ => None,
                })
            }
            Dimension::Three => {
                fill_poses(graph, &pose_ids, Vertex::as_se3, Vertex::Se3, |k| match *k {
                    EdgeKind::Se3 { from, to, measurement, .. } => {
                        Some(PoseEdge { from, to, measurement })
                    }
                    _ => None,
                })
            }
        };
        let (n_odometry, n_tree) = done.map_err(|e| unreachable(graph, e))?;
        report.poses_from_odometry = n_odometry;
        report.poses_from_spanning_tree = n_tree;
    }
    // Landmarks from their first observation; every pose has a value by now.
    let mut landmarks = Vec::new();
    let mut seen = HashSet::new();
    for edge in &graph.edges {
        if let EdgeKind::Se2Xy { pose, point, measurement, .. } = edge.kind {
            if graph.vertices.contains_key(&point) || !seen.insert(point) {
                continue;
            }
            if let Some(Vertex::Se2(x)) = graph.vertices.get(&pose) {
                let p = x.transform_point(&Point2::from(measurement)).coords;
                landmarks.push((point, p));
            }
        }
    }
    report.landmarks_from_observations = landmarks.len();
    for (id, p) in landmarks {
        graph.vertices.insert(id, Vertex::PointXy(p));
    }
    Ok(report)
}
