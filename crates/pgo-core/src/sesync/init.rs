//! Initial rotations for the rank-`d` refinement ([`Initialization`]): chordal relaxation,
//! odometry along a spanning tree, seeded uniform random rotations, or the caller's.

use std::collections::VecDeque;

use faer::Side;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};
use nalgebra::{DMatrix, Matrix2, Matrix3, UnitQuaternion};

use super::certificate::project_to_rotation;
use super::{SeSyncError, SeSyncProblem};

/// Where [`solve`](super::solve) starts the rank-`d` refinement.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Initialization {
    /// The chordal relaxation (the default; SE-Sync's): the connection-Laplacian least squares
    /// with the first rotation fixed, each relaxed matrix projected to SO(d).
    #[default]
    Chordal,
    /// The measurements composed along a breadth-first spanning tree from pose 0, taking
    /// edges in their order (on a sequential graph whose odometry edges come first, as in the
    /// g2o benchmarks, this is dead reckoning).
    Odometry,
    /// Independent uniformly distributed rotations (pose 0 the identity) from a SplitMix64
    /// stream with this seed: a deliberately bad start, for tests and experiments.
    Random {
        /// The seed.
        seed: u64,
    },
    /// The caller's rotations, one `d × d` matrix per pose, each projected to SO(d) (a
    /// singular matrix is refused).
    Rotations(Vec<DMatrix<f64>>),
}

/// The initial rotations of `problem` (pose 0 the identity for every method but
/// [`Initialization::Rotations`]).
pub(crate) fn initial_rotations(
    problem: &SeSyncProblem,
    init: &Initialization,
) -> Result<Vec<DMatrix<f64>>, SeSyncError> {
    match init {
        Initialization::Chordal => chordal_rotations(problem),
        Initialization::Odometry => odometry_rotations(problem),
        Initialization::Random { seed } => Ok(random_rotations(problem, *seed)),
        Initialization::Rotations(given) => {
            let d = problem.dimension();
            if given.len() != problem.num_poses() || given.iter().any(|r| r.shape() != (d, d)) {
                return Err(SeSyncError::InvalidProblem(format!(
                    "expected {} initial rotations of {d} × {d}",
                    problem.num_poses()
                )));
            }
            given
                .iter()
                .enumerate()
                .map(|(p, r)| {
                    let singular = r.singular_values();
                    let usable =
                        r.iter().all(|v| v.is_finite()) && singular.min() > 1e-9 * singular.max();
                    usable.then(|| project_to_rotation(r)).flatten().ok_or_else(|| {
                        SeSyncError::InvalidProblem(format!(
                            "initial rotation {p} is degenerate or not finite"
                        ))
                    })
                })
                .collect()
        }
    }
}

/// `R_j = R_i R_ij` along a breadth-first spanning tree from pose 0.
fn odometry_rotations(problem: &SeSyncProblem) -> Result<Vec<DMatrix<f64>>, SeSyncError> {
    let (d, n) = (problem.dimension(), problem.num_poses());
    let mut adjacent: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (k, e) in problem.edges().iter().enumerate() {
        adjacent[e.i].push(k);
        adjacent[e.j].push(k);
    }
    let mut rotations: Vec<Option<DMatrix<f64>>> = vec![None; n];
    rotations[0] = Some(DMatrix::identity(d, d));
    let mut queue = VecDeque::from([0usize]);
    while let Some(p) = queue.pop_front() {
        let rp = rotations[p].clone().unwrap_or_else(|| DMatrix::identity(d, d));
        for &k in &adjacent[p] {
            let e = &problem.edges()[k];
            let (other, r) = if e.i == p {
                (e.j, &rp * &e.rotation)
            } else {
                (e.i, &rp * e.rotation.transpose())
            };
            if rotations[other].is_none() {
                // Re-project: a long chain of products drifts off SO(d) by rounding.
                rotations[other] = Some(project_to_rotation(&r).ok_or_else(|| {
                    SeSyncError::InvalidProblem(format!("measurement {k} is not a rotation"))
                })?);
                queue.push_back(other);
            }
        }
    }
    rotations.into_iter().map(|r| r.ok_or(SeSyncError::Disconnected)).collect()
}

/// SplitMix64: the next value of the stream, uniform in `[0, 1)`.
fn uniform(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    ((z >> 11) as f64) / (1u64 << 53) as f64
}

/// Uniform (Haar) random rotations: a uniform angle in 2-D, Shoemake's uniform unit quaternion
/// in 3-D. Pose 0 is the identity.
fn random_rotations(problem: &SeSyncProblem, seed: u64) -> Vec<DMatrix<f64>> {
    let (d, n) = (problem.dimension(), problem.num_poses());
    let mut state = seed;
    let tau = std::f64::consts::TAU;
    let mut out = vec![DMatrix::identity(d, d)];
    for _ in 1..n {
        let r = if d == 2 {
            let (s, c) = (tau * uniform(&mut state)).sin_cos();
            let m = Matrix2::new(c, -s, s, c);
            DMatrix::from_iterator(2, 2, m.iter().copied())
        } else {
            let (u1, u2, u3) = (uniform(&mut state), uniform(&mut state), uniform(&mut state));
            let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
            let q = nalgebra::Quaternion::new(
                b * (tau * u3).cos(),
                a * (tau * u2).sin(),
                a * (tau * u2).cos(),
                b * (tau * u3).sin(),
            );
            let m: Matrix3<f64> = *UnitQuaternion::new_normalize(q).to_rotation_matrix().matrix();
            DMatrix::from_iterator(3, 3, m.iter().copied())
        };
        out.push(r);
    }
    out
}

/// Chordal initialisation: `min Σ κ‖x_j − R_ijᵀ x_i‖²` per row `k` with `x_0 = e_k`, then
/// projection to SO(d).
pub(crate) fn chordal_rotations(problem: &SeSyncProblem) -> Result<Vec<DMatrix<f64>>, SeSyncError> {
    let (d, n) = (problem.dimension(), problem.num_poses());
    let m = d * (n - 1);
    let var = |p: usize| p.checked_sub(1);
    let mut t: Vec<Triplet<usize, usize, f64>> = Vec::new();
    let mut rhs = faer::Mat::<f64>::zeros(m, d);
    for e in problem.edges() {
        // κ‖x_j − Zᵀ x_i‖²: blocks (i,i) += κI, (j,j) += κI, (j,i) = −κZᵀ, (i,j) = −κZ.
        for a in 0..d {
            for p in [e.i, e.j] {
                if let Some(vp) = var(p) {
                    t.push(Triplet::new(vp * d + a, vp * d + a, e.kappa));
                }
            }
            for b in 0..d {
                let z = e.kappa * e.rotation[(a, b)];
                // Block (i, j) entry (a, b) = −κ Z[a, b]; (j, i) entry (b, a) the same.
                match (var(e.i), var(e.j)) {
                    (Some(vi), Some(vj)) => {
                        t.push(Triplet::new(vi * d + a, vj * d + b, -z));
                        t.push(Triplet::new(vj * d + b, vi * d + a, -z));
                    }
                    // x_0 = e_k is known: move −κZ x_0 to the right-hand side.
                    (Some(vi), None) => {
                        // Row (i, a), column (j = 0, b): rhs[(i a), k] += κ Z[a, b] δ_bk.
                        rhs[(vi * d + a, b)] += z;
                    }
                    (None, Some(vj)) => {
                        rhs[(vj * d + b, a)] += z;
                    }
                    (None, None) => {}
                }
            }
        }
    }
    t.retain(|x| x.row >= x.col);
    let h = SparseColMat::<usize, f64>::try_new_from_triplets(m, m, &t)
        .map_err(|e| SeSyncError::LinearAlgebra(format!("{e:?}")))?;
    let symbolic = SymbolicLlt::try_new(h.symbolic(), Side::Lower)
        .map_err(|e| SeSyncError::LinearAlgebra(format!("{e:?}")))?;
    let llt = Llt::try_new_with_symbolic(symbolic, h.as_ref(), Side::Lower)
        .map_err(|_| SeSyncError::Disconnected)?;
    llt.solve_in_place(rhs.as_mut());
    let mut rotations = vec![DMatrix::identity(d, d)];
    for p in 1..n {
        let mut mp = DMatrix::zeros(d, d);
        for k in 0..d {
            for a in 0..d {
                mp[(k, a)] = rhs[((p - 1) * d + a, k)];
            }
        }
        rotations.push(project_to_rotation(&mp).ok_or_else(|| {
            SeSyncError::InvalidProblem(format!("the relaxed rotation of pose {p} is degenerate"))
        })?);
    }
    Ok(rotations)
}
