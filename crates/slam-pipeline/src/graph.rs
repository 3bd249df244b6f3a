//! Keyframe graph bookkeeping: keyframe ids and poses, odometry edges between consecutive
//! keyframes, loop edges, and the factor graph built from them.
//!
//! **API boundary.** slam-core has no SE(2) between factor of its own (pgo-core has one, and
//! the pipeline may not depend on pgo-core), so factor construction goes through the small
//! [`PoseGraphFactors`] trait, which `slam-cli` implements with pgo-core's `BetweenFactor` and
//! `PriorFactor`. The graph's cost is `½ Σ ρ(rᵀΩr)` with `r = Log(Z⁻¹ X_i⁻¹ X_j)`
//! (architecture.md §4); keyframe `k` is the variable `x{k}` (`Key::<Se2>::new(b'x', k)`).

use std::collections::BTreeMap;

use nalgebra::{DMatrix, Matrix3};
use slam_core::stages::StageError;
use slam_core::{
    Factor, FactorGraph, ImuBias, Key, NavState, NoiseModel, RobustKernel, Se2, Se3, Timestamp,
    Values,
};

use crate::error::PipelineError;

/// Builds the factors of the pose graph (see the module documentation).
pub trait PoseGraphFactors {
    /// Why a factor could not be built.
    type Error: StageError;
    /// `r = Log(Z⁻¹ X_from⁻¹ X_to)` with `Z = measured` (`from_from_to`), the noise model and
    /// the robust kernel given.
    fn between(
        &self,
        from: Key<Se2>,
        to: Key<Se2>,
        measured: Se2,
        noise: NoiseModel,
        kernel: RobustKernel,
    ) -> Result<Box<dyn Factor>, Self::Error>;
    /// `r = Log(Z⁻¹ X)`, a prior on one pose.
    fn prior(
        &self,
        key: Key<Se2>,
        prior: Se2,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, Self::Error>;
    /// Ties a navigation state to a planar pose: `r = Log((L(X) · C)⁻¹ · P)` (6-dimensional,
    /// SE(3)'s `[rotation; translation]`), `L` the lift of the planar pose to SE(3), `C =
    /// planar_from_body` and `P` the state's pose.
    fn planar_tie(
        &self,
        planar: Key<Se2>,
        state: Key<NavState>,
        planar_from_body: Se3,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, Self::Error>;
    /// A prior on a navigation state (9-dimensional, in its chart).
    fn nav_prior(
        &self,
        key: Key<NavState>,
        prior: NavState,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, Self::Error>;
    /// The state's velocity in its own body frame measured: `r = Rᵀ v − z` (3-dimensional).
    fn body_velocity(
        &self,
        key: Key<NavState>,
        measured: nalgebra::Vector3<f64>,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, Self::Error>;
    /// A prior on an IMU bias (6-dimensional, `[acc; gyro]`).
    fn bias_prior(
        &self,
        key: Key<ImuBias>,
        prior: ImuBias,
        noise: NoiseModel,
    ) -> Result<Box<dyn Factor>, Self::Error>;
}

/// The key of keyframe `id`.
pub fn keyframe_key(id: u64) -> Key<Se2> {
    Key::new(b'x', id as u32)
}

/// What an edge measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EdgeKind {
    /// Between consecutive keyframes, from the front end.
    Odometry,
    /// A verified loop closure (robust kernel).
    Loop,
}

/// One edge of the keyframe graph.
#[derive(Clone, Debug, PartialEq)]
pub struct GraphEdge {
    /// Odometry or loop.
    pub kind: EdgeKind,
    /// The older keyframe.
    pub from: u64,
    /// The newer keyframe.
    pub to: u64,
    /// `from_from_to` (sensor frames).
    pub measured: Se2,
    /// Information in SE(2)'s tangent order `[v_x, v_y, ω]`.
    pub information: Matrix3<f64>,
}

/// One keyframe.
#[derive(Clone, Debug, PartialEq)]
pub struct Keyframe {
    /// Its id: 0, 1, 2, … in stream order.
    pub id: u64,
    /// Its scan's stamp.
    pub stamp: Timestamp,
    /// The sensor pose in the map frame (optimised when loops closed).
    pub world_from_sensor: Se2,
    /// Its scan's points in the sensor frame (for the map).
    pub points: Vec<[f32; 2]>,
}

/// The keyframes and edges.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct KeyframeGraph {
    keyframes: Vec<Keyframe>,
    /// Per keyframe, the optimiser's value it was last taken from (`None`: never, or set
    /// since): [`KeyframeGraph::update_from`] rebuilds only the poses whose value changed.
    taken: Vec<Option<Se2>>,
    edges: Vec<GraphEdge>,
    loop_pairs: BTreeMap<(u64, u64), usize>,
}

fn information3(
    what: &'static str,
    from: u64,
    to: u64,
    m: &DMatrix<f64>,
    scale: f64,
) -> Result<Matrix3<f64>, PipelineError> {
    let noise = NoiseModel::from_information(m * scale)
        .map_err(|source| PipelineError::Information { what, from, to, source })?;
    if noise.dim() != 3 {
        return Err(PipelineError::Information {
            what,
            from,
            to,
            source: slam_core::NoiseModelError::NotSquare { rows: m.nrows(), cols: 3 },
        });
    }
    Ok(Matrix3::from_iterator(noise.information().iter().copied()))
}

impl KeyframeGraph {
    /// No keyframes.
    pub fn new() -> Self {
        Self::default()
    }
    /// The keyframes, by id.
    pub fn keyframes(&self) -> &[Keyframe] {
        &self.keyframes
    }
    /// The edges in insertion order.
    pub fn edges(&self) -> &[GraphEdge] {
        &self.edges
    }
    /// Number of loop edges.
    pub fn n_loops(&self) -> usize {
        self.loop_pairs.len()
    }
    /// The latest keyframe.
    pub fn last(&self) -> Option<&Keyframe> {
        self.keyframes.last()
    }
    /// Bytes held: the keyframes with their points (`f32`, as reserved), the edges and the
    /// loop index (a B-tree entry counted as its key and value plus two words).
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        self.keyframes.capacity() * size_of::<Keyframe>()
            + self.taken.capacity() * size_of::<Option<Se2>>()
            + self
                .keyframes
                .iter()
                .map(|k| k.points.capacity() * size_of::<[f32; 2]>())
                .sum::<usize>()
            + self.edges.capacity() * size_of::<GraphEdge>()
            + self.loop_pairs.len() * (size_of::<((u64, u64), usize)>() + 2 * size_of::<usize>())
    }
    /// Adds the next keyframe at `world_from_sensor` and returns its id.
    pub fn add_keyframe(
        &mut self,
        stamp: Timestamp,
        world_from_sensor: Se2,
        points: Vec<[f32; 2]>,
    ) -> u64 {
        let id = self.keyframes.len() as u64;
        self.keyframes.push(Keyframe { id, stamp, world_from_sensor, points });
        self.taken.push(None);
        id
    }
    /// Adds the odometry edge `from → from + 1` with information `information × scale`
    /// (validated: symmetric positive definite 3 × 3).
    pub fn add_odometry_edge(
        &mut self,
        from: u64,
        measured: Se2,
        information: &DMatrix<f64>,
        scale: f64,
    ) -> Result<(), PipelineError> {
        self.push_odometry_edge("odometry edge", from, from + 1, measured, information, scale)
    }
    /// Adds an odometry edge `from → to` between non-consecutive keyframes (the front end's
    /// relative pose of two keyframes of its local map), information `information × scale`.
    pub fn add_local_edge(
        &mut self,
        from: u64,
        to: u64,
        measured: Se2,
        information: &DMatrix<f64>,
        scale: f64,
    ) -> Result<(), PipelineError> {
        self.push_odometry_edge("local-map edge", from, to, measured, information, scale)
    }
    fn push_odometry_edge(
        &mut self,
        what: &'static str,
        from: u64,
        to: u64,
        measured: Se2,
        information: &DMatrix<f64>,
        scale: f64,
    ) -> Result<(), PipelineError> {
        let information = information3(what, from, to, information, scale)?;
        self.edges.push(GraphEdge { kind: EdgeKind::Odometry, from, to, measured, information });
        Ok(())
    }
    /// Adds a loop edge `matched → query`; a second closure of the same pair replaces nothing
    /// and is not added (returns `false`), nor is one naming an unknown keyframe, a keyframe
    /// with itself, or consecutive keyframes (the odometry edge holds those).
    pub fn add_loop_edge(
        &mut self,
        matched: u64,
        query: u64,
        matched_from_query: Se2,
        information: &DMatrix<f64>,
        scale: f64,
    ) -> Result<bool, PipelineError> {
        let n = self.keyframes.len() as u64;
        let (from, to) = (matched.min(query), matched.max(query));
        if to >= n || to - from < 2 || self.loop_pairs.contains_key(&(from, to)) {
            return Ok(false);
        }
        let measured =
            if from == matched { matched_from_query } else { matched_from_query.inverse_se2() };
        let information = information3("loop edge", from, to, information, scale)?;
        self.loop_pairs.insert((from, to), self.edges.len());
        self.edges.push(GraphEdge { kind: EdgeKind::Loop, from, to, measured, information });
        Ok(true)
    }
    /// The factor graph: a prior holding keyframe 0 where it is, every odometry edge, and
    /// every loop edge with `loop_kernel`; and the values (current keyframe poses).
    pub fn factor_graph<F: PoseGraphFactors>(
        &self,
        factors: &F,
        prior_sigma: f64,
        loop_kernel: RobustKernel,
        stamp: Timestamp,
    ) -> Result<(FactorGraph, Values), PipelineError> {
        let mut graph = FactorGraph::new();
        let mut values = Values::new();
        let mut done = 0;
        self.extend_factor_graph(
            factors,
            prior_sigma,
            loop_kernel,
            stamp,
            &mut graph,
            &mut values,
            &mut done,
        )?;
        Ok((graph, values))
    }
    /// Brings `graph` and `values`, built by earlier calls (or empty), up to date: the
    /// keyframes not yet in `values` at their current poses, the gauge prior if `graph` is
    /// empty, and the factors of the edges from `*edges_done` on (then `*edges_done` is the
    /// number of edges). The graph only grows, in the order [`Self::factor_graph`] builds it,
    /// which is what an incremental optimiser takes.
    #[allow(clippy::too_many_arguments)]
    pub fn extend_factor_graph<F: PoseGraphFactors>(
        &self,
        factors: &F,
        prior_sigma: f64,
        loop_kernel: RobustKernel,
        stamp: Timestamp,
        graph: &mut FactorGraph,
        values: &mut Values,
        edges_done: &mut usize,
    ) -> Result<(), PipelineError> {
        let stage = |e: F::Error| PipelineError::Stage {
            stage: "pose-graph factor construction",
            stamp,
            source: Box::new(e),
        };
        // keyframes enter the values in id order (other variables may be there too)
        let done = self.keyframes.partition_point(|k| values.contains(keyframe_key(k.id).id()));
        for k in &self.keyframes[done..] {
            values.insert(keyframe_key(k.id), k.world_from_sensor)?;
        }
        // the gauge prior, the first time keyframes enter (other factors, the IMU's, may be in
        // the graph already)
        if done == 0
            && let Some(first) = self.keyframes.first()
        {
            let noise = NoiseModel::isotropic(3, prior_sigma).map_err(|source| {
                PipelineError::Information { what: "gauge prior", from: 0, to: 0, source }
            })?;
            graph.add_boxed(
                factors
                    .prior(keyframe_key(first.id), first.world_from_sensor, noise)
                    .map_err(stage)?,
            );
        }
        for e in &self.edges[(*edges_done).min(self.edges.len())..] {
            let noise = NoiseModel::from_information(DMatrix::from_iterator(
                3,
                3,
                e.information.iter().copied(),
            ))
            .map_err(|source| PipelineError::Information {
                what: "edge",
                from: e.from,
                to: e.to,
                source,
            })?;
            let kernel = match e.kind {
                EdgeKind::Odometry => RobustKernel::none(),
                EdgeKind::Loop => loop_kernel,
            };
            graph.add_boxed(
                factors
                    .between(keyframe_key(e.from), keyframe_key(e.to), e.measured, noise, kernel)
                    .map_err(stage)?,
            );
        }
        *edges_done = self.edges.len();
        Ok(())
    }
    /// Takes the keyframe poses from optimised `values` and returns those that changed,
    /// `(id, world_from_sensor)` in id order. A pose is rebuilt only when its value differs
    /// from the one it was last taken from, so an incremental back end that moved a few
    /// keyframes costs a walk over the values, not a rebuild of every pose.
    pub fn update_from(&mut self, values: &Values) -> Result<Vec<(u64, Se2)>, PipelineError> {
        let mut changed = Vec::new();
        // the keyframes' keys in the values, in key order (= id order)
        let mut stored = values.iter().filter(|(k, _)| k.symbol() == b'x').peekable();
        for (k, taken) in self.keyframes.iter_mut().zip(&mut self.taken) {
            let key = keyframe_key(k.id).id();
            while stored.next_if(|(id, _)| *id < key).is_some() {}
            let value = match stored.next_if(|(id, _)| *id == key) {
                Some((_, v)) => v.as_any().downcast_ref::<Se2>(),
                None => None,
            };
            // a missing or mistyped value: the typed lookup names the error
            let value = match value {
                Some(v) => v,
                None => values.get(keyframe_key(k.id))?,
            };
            if taken.as_ref() == Some(value) {
                continue;
            }
            *taken = Some(*value);
            let v = value.to_xytheta();
            // Rebuilt from (x, y, θ): the rotation is exactly unit-norm again.
            k.world_from_sensor = Se2::new(v.x, v.y, v.z);
            changed.push((k.id, k.world_from_sensor));
        }
        Ok(changed)
    }
    /// Replaces keyframe poses directly (tests and external back ends).
    pub fn set_pose(&mut self, id: u64, world_from_sensor: Se2) {
        if let Some(k) = self.keyframes.get_mut(id as usize) {
            k.world_from_sensor = world_from_sensor;
            self.taken[id as usize] = None;
        }
    }
}

/// `inverse` without naming the trait at every call site.
trait InverseSe2 {
    fn inverse_se2(&self) -> Se2;
}
impl InverseSe2 for Se2 {
    fn inverse_se2(&self) -> Se2 {
        slam_core::LieGroup::inverse(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `update_from` rebuilds and returns only the poses whose value changed, and a pose set
    /// by hand is taken from the values again at the next update.
    #[test]
    fn update_from_returns_the_poses_that_moved() {
        let mut g = KeyframeGraph::default();
        let mut values = Values::new();
        for i in 0..4 {
            let pose = Se2::new(i as f64, 0.5 * i as f64, 0.1 * i as f64);
            let id = g.add_keyframe(Timestamp::from_nanos(i), pose, Vec::new());
            values.insert(keyframe_key(id), pose).unwrap();
        }
        // another symbol before and after the keyframes' does not confuse the walk
        values.insert(Key::<Se2>::new(b'a', 0), Se2::new(0.0, 0.0, 0.0)).unwrap();
        values.insert(Key::<Se2>::new(b'z', 9), Se2::new(0.0, 0.0, 0.0)).unwrap();
        let ids = |m: &[(u64, Se2)]| m.iter().map(|(id, _)| *id).collect::<Vec<_>>();
        assert_eq!(ids(&g.update_from(&values).unwrap()), [0, 1, 2, 3]);
        assert!(g.update_from(&values).unwrap().is_empty());
        let moved = Se2::new(7.0, 8.0, 0.3);
        values.update(keyframe_key(2), moved).unwrap();
        let m = g.update_from(&values).unwrap();
        assert_eq!(ids(&m), [2]);
        let v = moved.to_xytheta();
        assert_eq!(
            g.keyframes()[2].world_from_sensor.to_xytheta(),
            Se2::new(v.x, v.y, v.z).to_xytheta()
        );
        g.set_pose(1, Se2::new(-1.0, -1.0, 0.0));
        assert_eq!(ids(&g.update_from(&values).unwrap()), [1]);
        let v = values.get(keyframe_key(1)).unwrap().to_xytheta();
        let want = Se2::new(v.x, v.y, v.z).to_xytheta();
        assert_eq!(g.keyframes()[1].world_from_sensor.to_xytheta(), want);
        // a missing keyframe value is the typed lookup's error
        values.remove(keyframe_key(3).id());
        assert!(g.update_from(&values).is_err());
    }
}
