//! Chordal initialisation of 2-D and 3-D pose graphs (Carlone, Tron, Daniilidis, Dellaert,
//! "Initialization techniques for 3D SLAM: a survey on rotation estimation and its use in pose
//! graph optimization", ICRA 2015; theory.md §E.5).
//!
//! Given relative-pose measurements `Z_ij = i_from_j` and one anchor pose fixed at the identity,
//! the initial guess is computed in three linear steps, with no initial guess and no iterations:
//!
//! 1. **Rotation relaxation.** Minimise `Σ κ_ij ‖M_j − M_i R^Z_ij‖²_F` over *unconstrained*
//!    `d × d` matrices `M_i` with `M_anchor = I`. The cost separates over the `d` rows of the
//!    `M_i`: row `r` of every `M_i` (as a column `x_i`) enters only through
//!    `Σ κ_ij ‖x_j − R^Zᵀ_ij x_i‖²`, with `x_anchor = e_r`. So the `d²`-unknowns-per-pose problem
//!    is `d` problems with `d` unknowns per pose sharing one normal matrix (the connection
//!    Laplacian of theory.md §E.6 with the anchor's rows and columns removed): it is factored
//!    once by sparse Cholesky (faer, AMD ordering) and solved for `d` right-hand sides.
//! 2. **Projection.** Each `M_i` is replaced by the nearest rotation in the Frobenius norm:
//!    `U diag(1, …, det(UVᵀ)) Vᵀ` from the SVD in 3-D ([`So3::from_matrix_orthonormalized`]);
//!    in 2-D, `θ = atan2(m₁₀ − m₀₁, m₀₀ + m₁₁)`, which maximises `tr(R(θ)ᵀ M)` exactly.
//! 3. **Translations.** With the rotations fixed, the translation part of the pose-graph
//!    residual `Log(Z⁻¹ X_i⁻¹ X_j)` is, to first order in the rotation error,
//!    `e_ij = R^Zᵀ (R_iᵀ (t_j − t_i) − t^Z)`, linear in the translations. Minimising
//!    `Σ e_ijᵀ Ω^t_ij e_ij` with `t_anchor = 0` is one sparse SPD system with `d` unknowns per
//!    pose; its sparsity pattern is step 1's, so step 1's symbolic factorisation is reused.
//!    `Ω^t` is the translation block of the information (the information of the translation
//!    given a zero rotation residual; cross terms between rotation and translation are
//!    dropped, as the rotation residual is taken as zero). It weights `e_ij`,
//!    which lives in the frame of `X_i Z_ij` (≈ frame `j`), so in frame `i` the weight is
//!    `R^Z Ω^t R^Zᵀ` and in the world `(R_i R^Z) Ω^t (R_i R^Z)ᵀ`; for an isotropic `Ω^t` the
//!    rotation drops out.
//!
//! # Rotation weights κ_ij
//!
//! Write the rotation residual `E = (R_i Z)⁻¹ R_j = Exp(θ)`. Then
//! `‖R_j − R_i Z‖²_F = ‖R_i Z (E − I)‖²_F = ‖E − I‖²_F = 2 tr(I − E) = 4 (1 − cos ‖θ‖)
//! = 2‖θ‖² − ‖θ‖⁴/6 + …` — in 2-D (`tr E = 2 cos θ`) and in 3-D (`tr E = 1 + 2 cos θ`) alike.
//! For an isotropic rotation information `Ω_rot = ω I_k` (`k = 1` in 2-D, `3` in 3-D) the
//! geodesic cost of the edge is `½ θᵀ Ω_rot θ = ½ ω ‖θ‖²`, so `κ = ω / 4` makes the chordal
//! term `κ ‖R_j − R_i Z‖²_F = ½ θᵀ Ω_rot θ + O(‖θ‖⁴)`. For an anisotropic `Ω_rot` the default
//! ([`RotationWeighting::MeanInformation`]) replaces `ω` by the mean eigenvalue
//! `tr(Ω_rot) / k` (the average of `uᵀ Ω_rot u` over unit directions `u`):
//!
//! `κ_ij = tr(Ω_rot) / (4 k)`.
//!
//! [`RotationWeighting::MeanCovariance`] uses the precision of the mean variance instead,
//! `κ_ij = k / (4 tr(Ω_rot⁻¹))`, which is proportional to SE-Sync's isotropic weight (theory.md
//! §E.2; SE-Sync's objective has no ½), and [`RotationWeighting::Unit`] sets every `κ_ij = 1`.
//! A common factor of all `κ_ij` (or of all `Ω^t`) does not change the result; only their
//! ratios do.
//!
//! The information matrices are read in the crate's tangent orders: SE(3) `[ω; v]` (rotation
//! block first), SE(2) `[x, y, θ]`. Only their symmetric part is used, and it must be positive
//! definite.
//!
//! Noise-free measurements of any connected graph are recovered exactly (up to round-off): the
//! true rotations give zero relaxed cost, the true translations zero translation cost, and both
//! linear systems are positive definite when every pose is connected to the anchor.

use std::collections::VecDeque;

use faer::Side;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::LltError;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};
use nalgebra::{Matrix2, Matrix3, Matrix6, SMatrix, SVector};
use slam_core::{LieGroup, Se2, Se3, So2, So3};

/// One 3-D relative-pose measurement between poses `from` and `to` (indices into
/// `0..n_poses`): `measurement` is `from_T_to`, the pose of `to` in the frame of `from`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelativePose3 {
    /// Index of the pose the measurement is expressed in (`i`).
    pub from: usize,
    /// Index of the measured pose (`j`).
    pub to: usize,
    /// `Z_ij = from_T_to`.
    pub measurement: Se3,
    /// Information of the residual `Log(Z⁻¹ X_i⁻¹ X_j)`, in the tangent order `[ω; v]`
    /// (rotation block first).
    pub information: Matrix6<f64>,
}

/// One 2-D relative-pose measurement between poses `from` and `to` (indices into
/// `0..n_poses`): `measurement` is `from_T_to`, the pose of `to` in the frame of `from`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelativePose2 {
    /// Index of the pose the measurement is expressed in (`i`).
    pub from: usize,
    /// Index of the measured pose (`j`).
    pub to: usize,
    /// `Z_ij = from_T_to`.
    pub measurement: Se2,
    /// Information of the residual, in the tangent order `[x, y, θ]`.
    pub information: Matrix3<f64>,
}

/// How the rotation weight `κ_ij` of an edge comes from the rotation block `Ω_rot` of its
/// information (`k × k`, `k = 1` in 2-D and `3` in 3-D); see the [module documentation](self)
/// for the derivation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RotationWeighting {
    /// `κ = tr(Ω_rot) / (4k)`: the chordal term matches `½ θᵀ Ω_rot θ` to second order for an
    /// isotropic `Ω_rot`, and uses its mean eigenvalue otherwise.
    #[default]
    MeanInformation,
    /// `κ = k / (4 tr(Ω_rot⁻¹))`: the precision of the mean variance (proportional to
    /// SE-Sync's isotropic rotation weight).
    MeanCovariance,
    /// `κ = 1` for every edge (the information only weights the translations).
    Unit,
}

/// Options of the chordal initialisation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ChordalOptions {
    /// How rotation weights are derived from the information matrices.
    pub rotation_weighting: RotationWeighting,
}

/// The linear system that failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChordalStage {
    /// Step 1, the relaxed rotation least-squares problem.
    Rotations,
    /// Step 3, the translation least-squares problem.
    Translations,
}

impl core::fmt::Display for ChordalStage {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Rotations => "rotation relaxation",
            Self::Translations => "translation",
        })
    }
}

/// Why a chordal initialisation failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ChordalError {
    /// `n_poses` was zero.
    #[error("the pose graph has no poses; pass n_poses of at least 1")]
    NoPoses,
    /// The anchor index is not a pose.
    #[error(
        "anchor pose {anchor} is out of range for {n_poses} poses; choose an anchor in 0..{n_poses}"
    )]
    AnchorOutOfRange {
        /// The anchor index given.
        anchor: usize,
        /// The number of poses.
        n_poses: usize,
    },
    /// An edge names a pose that does not exist.
    #[error(
        "edge {edge_idx} ({from} -> {to}) names a pose outside 0..{n_poses}; renumber the poses or raise n_poses"
    )]
    EdgeIndexOutOfRange {
        /// Position of the edge in the input slice.
        edge_idx: usize,
        /// Its `from` index.
        from: usize,
        /// Its `to` index.
        to: usize,
        /// The number of poses.
        n_poses: usize,
    },
    /// An edge holds a NaN or infinite value.
    #[error("edge {edge_idx} has a non-finite {what}; fix or drop the edge")]
    NonFinite {
        /// Position of the edge in the input slice.
        edge_idx: usize,
        /// Which part of the edge: `"measurement rotation"`, `"measurement translation"` or
        /// `"information"`.
        what: &'static str,
    },
    /// An edge's information matrix (its symmetric part) is not positive definite.
    #[error(
        "edge {edge_idx} has an information matrix that is not positive definite; repair or drop the edge"
    )]
    InformationNotPositiveDefinite {
        /// Position of the edge in the input slice.
        edge_idx: usize,
    },
    /// Some pose has no path of edges to the anchor, so its pose is not determined.
    #[error(
        "pose {pose_idx} is not connected to anchor pose {anchor} ({n_disconnected} poses are not); add edges to them or initialise each connected component separately"
    )]
    Disconnected {
        /// The lowest-numbered pose not connected to the anchor.
        pose_idx: usize,
        /// The anchor.
        anchor: usize,
        /// How many poses are not connected to the anchor.
        n_disconnected: usize,
    },
    /// The sparse Cholesky factorisation found the system not positive definite (numerically
    /// singular, e.g. weights spanning too many orders of magnitude).
    #[error(
        "the {stage} system is numerically singular; check that the information matrices are well scaled"
    )]
    Singular {
        /// Which system.
        stage: ChordalStage,
    },
    /// The sparse linear algebra failed for a non-numerical reason (allocation, index overflow).
    #[error("the sparse {stage} solve failed: {message}; reduce the problem size or free memory")]
    LinearAlgebra {
        /// Which system.
        stage: ChordalStage,
        /// faer's message.
        message: String,
    },
    /// A relaxed rotation matrix could not be projected to a rotation (zero or non-finite).
    #[error(
        "the relaxed rotation of pose {pose_idx} is degenerate; the rotation measurements around it are inconsistent"
    )]
    DegenerateRotation {
        /// The pose.
        pose_idx: usize,
    },
}

/// Chordal initialisation of a 3-D pose graph with the default [`ChordalOptions`]; pose
/// `anchor` is fixed at the identity. Returns one `world_from_pose` per pose, with the world
/// frame the anchor's.
///
/// # Errors
///
/// See [`ChordalError`]: invalid sizes or indices, non-finite or non-positive-definite input,
/// poses not connected to the anchor, or a numerically singular system.
pub fn chordal_initialization_3d(
    n_poses: usize,
    edges: &[RelativePose3],
    anchor: usize,
) -> Result<Vec<Se3>, ChordalError> {
    chordal_initialization_3d_with_options(n_poses, edges, anchor, &ChordalOptions::default())
}

/// Chordal initialisation of a 2-D pose graph with the default [`ChordalOptions`]; pose
/// `anchor` is fixed at the identity. Returns one `world_from_pose` per pose.
///
/// # Errors
///
/// As [`chordal_initialization_3d`].
pub fn chordal_initialization_2d(
    n_poses: usize,
    edges: &[RelativePose2],
    anchor: usize,
) -> Result<Vec<Se2>, ChordalError> {
    chordal_initialization_2d_with_options(n_poses, edges, anchor, &ChordalOptions::default())
}

/// [`chordal_initialization_3d`] with explicit options.
///
/// # Errors
///
/// As [`chordal_initialization_3d`].
pub fn chordal_initialization_3d_with_options(
    n_poses: usize,
    edges: &[RelativePose3],
    anchor: usize,
    options: &ChordalOptions,
) -> Result<Vec<Se3>, ChordalError> {
    check_sizes(n_poses, anchor)?;
    let mut data = Vec::with_capacity(edges.len());
    for (edge_idx, e) in edges.iter().enumerate() {
        check_indices(edge_idx, e.from, e.to, n_poses)?;
        let rot = *e.measurement.rotation().matrix();
        let trans = *e.measurement.translation();
        check_finite(edge_idx, &rot, &trans, e.information.as_slice())?;
        let info = symmetric_positive_definite(edge_idx, &e.information)?;
        let omega_rot: Matrix3<f64> = info.fixed_view::<3, 3>(0, 0).into_owned();
        let omega_t: Matrix3<f64> = info.fixed_view::<3, 3>(3, 3).into_owned();
        let kappa = rotation_weight(options.rotation_weighting, &omega_rot, edge_idx)?;
        data.push(EdgeData { i: e.from, j: e.to, rot, trans, kappa, omega_t });
    }
    check_connected(n_poses, anchor, &data)?;

    let (relaxed, symbolic) = solve_rotations::<3>(n_poses, anchor, &data)?;
    let mut rotations = Vec::with_capacity(n_poses);
    for (pose_idx, m) in relaxed.iter().enumerate() {
        let r = if pose_idx == anchor {
            So3::identity()
        } else {
            So3::from_matrix_orthonormalized(m)
                .map_err(|_| ChordalError::DegenerateRotation { pose_idx })?
        };
        rotations.push(r);
    }
    let rot_matrices: Vec<Matrix3<f64>> = rotations.iter().map(|r| *r.matrix()).collect();
    let translations = solve_translations::<3>(n_poses, anchor, &data, &rot_matrices, symbolic)?;
    Ok(rotations.into_iter().zip(translations).map(|(r, t)| Se3::new(r, t)).collect())
}

/// [`chordal_initialization_2d`] with explicit options.
///
/// # Errors
///
/// As [`chordal_initialization_3d`].
pub fn chordal_initialization_2d_with_options(
    n_poses: usize,
    edges: &[RelativePose2],
    anchor: usize,
    options: &ChordalOptions,
) -> Result<Vec<Se2>, ChordalError> {
    check_sizes(n_poses, anchor)?;
    let mut data = Vec::with_capacity(edges.len());
    for (edge_idx, e) in edges.iter().enumerate() {
        check_indices(edge_idx, e.from, e.to, n_poses)?;
        let rot = e.measurement.rotation().matrix();
        let trans = *e.measurement.translation();
        check_finite(edge_idx, &rot, &trans, e.information.as_slice())?;
        let info = symmetric_positive_definite(edge_idx, &e.information)?;
        let omega_rot = SMatrix::<f64, 1, 1>::new(info[(2, 2)]);
        let omega_t: Matrix2<f64> = info.fixed_view::<2, 2>(0, 0).into_owned();
        let kappa = rotation_weight(options.rotation_weighting, &omega_rot, edge_idx)?;
        data.push(EdgeData { i: e.from, j: e.to, rot, trans, kappa, omega_t });
    }
    check_connected(n_poses, anchor, &data)?;

    let (relaxed, symbolic) = solve_rotations::<2>(n_poses, anchor, &data)?;
    let mut rotations = Vec::with_capacity(n_poses);
    for (pose_idx, m) in relaxed.iter().enumerate() {
        let r = if pose_idx == anchor {
            So2::identity()
        } else {
            // argmax_θ tr(R(θ)ᵀ M) = atan2(m10 − m01, m00 + m11): the Frobenius projection.
            So2::from_cos_sin(m[(0, 0)] + m[(1, 1)], m[(1, 0)] - m[(0, 1)])
                .map_err(|_| ChordalError::DegenerateRotation { pose_idx })?
        };
        rotations.push(r);
    }
    let rot_matrices: Vec<Matrix2<f64>> = rotations.iter().map(So2::matrix).collect();
    let translations = solve_translations::<2>(n_poses, anchor, &data, &rot_matrices, symbolic)?;
    Ok(rotations.into_iter().zip(translations).map(|(r, t)| Se2::from_parts(r, t)).collect())
}

/// A validated edge: indices, measured rotation and translation, rotation weight and
/// translation information.
struct EdgeData<const D: usize> {
    i: usize,
    j: usize,
    rot: SMatrix<f64, D, D>,
    trans: SVector<f64, D>,
    kappa: f64,
    omega_t: SMatrix<f64, D, D>,
}

fn check_sizes(n_poses: usize, anchor: usize) -> Result<(), ChordalError> {
    if n_poses == 0 {
        return Err(ChordalError::NoPoses);
    }
    if anchor >= n_poses {
        return Err(ChordalError::AnchorOutOfRange { anchor, n_poses });
    }
    Ok(())
}

fn check_indices(
    edge_idx: usize,
    from: usize,
    to: usize,
    n_poses: usize,
) -> Result<(), ChordalError> {
    if from >= n_poses || to >= n_poses {
        return Err(ChordalError::EdgeIndexOutOfRange { edge_idx, from, to, n_poses });
    }
    Ok(())
}

fn check_finite<const D: usize>(
    edge_idx: usize,
    rot: &SMatrix<f64, D, D>,
    trans: &SVector<f64, D>,
    information: &[f64],
) -> Result<(), ChordalError> {
    if rot.iter().any(|v| !v.is_finite()) {
        return Err(ChordalError::NonFinite { edge_idx, what: "measurement rotation" });
    }
    if trans.iter().any(|v| !v.is_finite()) {
        return Err(ChordalError::NonFinite { edge_idx, what: "measurement translation" });
    }
    if information.iter().any(|v| !v.is_finite()) {
        return Err(ChordalError::NonFinite { edge_idx, what: "information" });
    }
    Ok(())
}

/// The symmetric part of `information`, checked positive definite.
fn symmetric_positive_definite<const N: usize>(
    edge_idx: usize,
    information: &SMatrix<f64, N, N>,
) -> Result<SMatrix<f64, N, N>, ChordalError> {
    let sym = (information + information.transpose()) * 0.5;
    if nalgebra::Cholesky::new(sym).is_none() {
        return Err(ChordalError::InformationNotPositiveDefinite { edge_idx });
    }
    Ok(sym)
}

/// `κ` from the (positive-definite) rotation block, per [`RotationWeighting`].
fn rotation_weight<const K: usize>(
    weighting: RotationWeighting,
    omega_rot: &SMatrix<f64, K, K>,
    edge_idx: usize,
) -> Result<f64, ChordalError> {
    let k = K as f64;
    let kappa = match weighting {
        RotationWeighting::MeanInformation => omega_rot.trace() / (4.0 * k),
        RotationWeighting::MeanCovariance => {
            let Some(chol) = nalgebra::Cholesky::new(*omega_rot) else {
                return Err(ChordalError::InformationNotPositiveDefinite { edge_idx });
            };
            k / (4.0 * chol.inverse().trace())
        }
        RotationWeighting::Unit => 1.0,
    };
    if kappa.is_finite() && kappa > 0.0 {
        Ok(kappa)
    } else {
        Err(ChordalError::InformationNotPositiveDefinite { edge_idx })
    }
}

/// Breadth-first search from the anchor; errors naming the lowest unreached pose.
fn check_connected<const D: usize>(
    n_poses: usize,
    anchor: usize,
    edges: &[EdgeData<D>],
) -> Result<(), ChordalError> {
    // Compressed adjacency lists (both directions).
    let mut degree = vec![0usize; n_poses + 1];
    for e in edges {
        degree[e.i + 1] += 1;
        degree[e.j + 1] += 1;
    }
    for k in 0..n_poses {
        degree[k + 1] += degree[k];
    }
    let offsets = degree;
    let mut fill = offsets.clone();
    let mut neighbours = vec![0usize; offsets[n_poses]];
    for e in edges {
        neighbours[fill[e.i]] = e.j;
        fill[e.i] += 1;
        neighbours[fill[e.j]] = e.i;
        fill[e.j] += 1;
    }
    let mut reached = vec![false; n_poses];
    reached[anchor] = true;
    let mut queue = VecDeque::from([anchor]);
    while let Some(p) = queue.pop_front() {
        for &q in &neighbours[offsets[p]..offsets[p + 1]] {
            if !reached[q] {
                reached[q] = true;
                queue.push_back(q);
            }
        }
    }
    let n_disconnected = reached.iter().filter(|r| !**r).count();
    match reached.iter().position(|r| !*r) {
        Some(pose_idx) => Err(ChordalError::Disconnected { pose_idx, anchor, n_disconnected }),
        None => Ok(()),
    }
}

/// Index of pose `p` among the unknowns (the anchor is not one).
fn variable(p: usize, anchor: usize) -> Option<usize> {
    match p.cmp(&anchor) {
        core::cmp::Ordering::Less => Some(p),
        core::cmp::Ordering::Equal => None,
        core::cmp::Ordering::Greater => Some(p - 1),
    }
}

/// Solution blocks of a [`NormalEquations`] (one per unknown pose) and the symbolic
/// factorisation used, for reuse by a system with the same pattern.
type Solved<const D: usize, const M: usize> = (Vec<SMatrix<f64, D, M>>, Option<SymbolicLlt<usize>>);

/// Normal equations `H X = B` of a linear least-squares problem with `D` unknowns per
/// variable and `M` right-hand sides, assembled block by block. Only the lower triangle of
/// `H` is stored.
struct NormalEquations<const D: usize, const M: usize> {
    n_vars: usize,
    triplets: Vec<Triplet<usize, usize, f64>>,
    rhs: Vec<SMatrix<f64, D, M>>,
}

impl<const D: usize, const M: usize> NormalEquations<D, M> {
    fn new(n_vars: usize, n_edges: usize) -> Self {
        Self {
            n_vars,
            triplets: Vec::with_capacity(n_vars * D * (D + 1) / 2 + n_edges * D * D),
            rhs: vec![SMatrix::zeros(); n_vars],
        }
    }

    /// Adds `block` at block position `(p, q)`, keeping the entries on or below the diagonal.
    fn add_block(&mut self, p: usize, q: usize, block: &SMatrix<f64, D, D>) {
        for b in 0..D {
            let col = q * D + b;
            for a in 0..D {
                let row = p * D + a;
                if row >= col {
                    self.triplets.push(Triplet::new(row, col, block[(a, b)]));
                }
            }
        }
    }

    /// Adds the residual `r = J_i x_i + J_j x_j − r0` with weight `W` (`rᵀ W r`); a pose whose
    /// variable is `None` is the anchor, with the known value `known`.
    #[allow(clippy::too_many_arguments)]
    fn add_residual(
        &mut self,
        var_i: Option<usize>,
        var_j: Option<usize>,
        jac_i: &SMatrix<f64, D, D>,
        jac_j: &SMatrix<f64, D, D>,
        weight: &SMatrix<f64, D, D>,
        r0: &SMatrix<f64, D, M>,
        known: &SMatrix<f64, D, M>,
    ) {
        // The constant part of the residual, with the anchor's known value moved into it.
        let mut offset = *r0;
        if var_i.is_none() {
            offset -= jac_i * known;
        }
        if var_j.is_none() {
            offset -= jac_j * known;
        }
        let terms = [(var_i, jac_i), (var_j, jac_j)];
        for &(va, ja) in &terms {
            let Some(a) = va else { continue };
            let jaw = ja.transpose() * weight;
            self.rhs[a] += jaw * offset;
            for &(vb, jb) in &terms {
                if let Some(b) = vb {
                    self.add_block(a, b, &(jaw * jb));
                }
            }
        }
    }

    /// Factors `H` (sparse Cholesky, AMD ordering) and solves for every right-hand side.
    ///
    /// `symbolic`, when given, is the symbolic factorisation of a system assembled from the
    /// same edges (hence the same sparsity pattern) and is reused; the one used is returned.
    fn solve(
        self,
        stage: ChordalStage,
        symbolic: Option<SymbolicLlt<usize>>,
    ) -> Result<Solved<D, M>, ChordalError> {
        if self.n_vars == 0 {
            return Ok((Vec::new(), symbolic));
        }
        let dim = self.n_vars * D;
        let generic = |message: String| ChordalError::LinearAlgebra { stage, message };
        let h = SparseColMat::<usize, f64>::try_new_from_triplets(dim, dim, &self.triplets)
            .map_err(|e| generic(format!("{e:?}")))?;
        let symbolic = match symbolic {
            Some(s) => s,
            None => SymbolicLlt::try_new(h.symbolic(), Side::Lower)
                .map_err(|e| generic(format!("{e:?}")))?,
        };
        let llt =
            Llt::try_new_with_symbolic(symbolic.clone(), h.as_ref(), Side::Lower).map_err(|e| {
                match e {
                    LltError::Numeric(_) => ChordalError::Singular { stage },
                    LltError::Generic(g) => generic(format!("{g:?}")),
                }
            })?;
        let mut x = faer::Mat::<f64>::zeros(dim, M);
        for (p, block) in self.rhs.iter().enumerate() {
            for c in 0..M {
                for a in 0..D {
                    x[(p * D + a, c)] = block[(a, c)];
                }
            }
        }
        llt.solve_in_place(x.as_mut());
        let mut out = Vec::with_capacity(self.n_vars);
        for p in 0..self.n_vars {
            let mut block = SMatrix::<f64, D, M>::zeros();
            for c in 0..M {
                for a in 0..D {
                    block[(a, c)] = x[(p * D + a, c)];
                }
            }
            if block.iter().any(|v| !v.is_finite()) {
                return Err(ChordalError::Singular { stage });
            }
            out.push(block);
        }
        Ok((out, Some(symbolic)))
    }
}

/// Step 1: the relaxed rotations `M_i` (the anchor's is `I`).
///
/// Row `r` of `M_i`, as the column `x_i^{(r)}`, has the residual `x_j − Zᵀ x_i` on each edge;
/// column `r` of the `D × D` unknown block of pose `i` is `x_i^{(r)}`, so the block is `M_iᵀ`,
/// and the anchor's known block is `I`.
fn solve_rotations<const D: usize>(
    n_poses: usize,
    anchor: usize,
    edges: &[EdgeData<D>],
) -> Result<Solved<D, D>, ChordalError> {
    let mut system = NormalEquations::<D, D>::new(n_poses - 1, edges.len());
    let identity = SMatrix::<f64, D, D>::identity();
    let zero = SMatrix::<f64, D, D>::zeros();
    for e in edges {
        system.add_residual(
            variable(e.i, anchor),
            variable(e.j, anchor),
            &(-e.rot.transpose()),
            &identity,
            &(identity * e.kappa),
            &zero,
            &identity,
        );
    }
    let (solved, symbolic) = system.solve(ChordalStage::Rotations, None)?;
    let relaxed = (0..n_poses)
        .map(|p| match variable(p, anchor) {
            Some(v) => solved[v].transpose(),
            None => identity,
        })
        .collect();
    Ok((relaxed, symbolic))
}

/// Step 3: translations for fixed rotations (the anchor's is zero).
///
/// Residual in the world frame: `(t_j − t_i) − R_i t^Z`, weight `B Ω^t Bᵀ` with `B = R_i R^Z`.
/// The normal matrix has the sparsity pattern of step 1's (same edges, same `D × D` blocks,
/// zeros included), so step 1's symbolic factorisation is reused.
fn solve_translations<const D: usize>(
    n_poses: usize,
    anchor: usize,
    edges: &[EdgeData<D>],
    rotations: &[SMatrix<f64, D, D>],
    symbolic: Option<SymbolicLlt<usize>>,
) -> Result<Vec<SVector<f64, D>>, ChordalError> {
    let mut system = NormalEquations::<D, 1>::new(n_poses - 1, edges.len());
    let identity = SMatrix::<f64, D, D>::identity();
    let zero = SVector::<f64, D>::zeros();
    for e in edges {
        let r_i = &rotations[e.i];
        let b = r_i * e.rot;
        let weight = b * e.omega_t * b.transpose();
        let weight = (weight + weight.transpose()) * 0.5;
        system.add_residual(
            variable(e.i, anchor),
            variable(e.j, anchor),
            &(-identity),
            &identity,
            &weight,
            &(r_i * e.trans),
            &zero,
        );
    }
    let (solved, _) = system.solve(ChordalStage::Translations, symbolic)?;
    Ok((0..n_poses)
        .map(|p| match variable(p, anchor) {
            Some(v) => solved[v],
            None => zero,
        })
        .collect())
}
