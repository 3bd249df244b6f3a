//! The loop search's uncertainty: the query keyframe's covariance relative to each
//! candidate, from the back end's joint marginals when it has them.

use nalgebra::{DMatrix, Matrix3};
use slam_core::{GraphOptimizer, LieGroup, RelativeUncertainty, Se2};

use crate::graph::{Keyframe, keyframe_key};

/// The odometry step that brought the query keyframe, not yet in the optimiser.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct PendingStep {
    /// The keyframe the step starts from (in the optimiser).
    pub from: u64,
    /// The measured step `X_from⁻¹ X_query`.
    pub measured: Se2,
    /// Its covariance (right perturbation at the query).
    pub covariance: Matrix3<f64>,
}

/// [`RelativeUncertainty`] from an optimiser's joint marginals.
///
/// For a query `q` reached from keyframe `a` by an odometry step `M` (covariance `Σ_M`) not
/// yet in the optimiser, and a candidate `c`: with `R = X_c⁻¹ X_a` and right perturbations
/// `X ⊕ δ = X Exp(δ)`, `R ⊕ δ_R` has `δ_R = δ_a − Ad(R⁻¹) δ_c`, so
///
/// ```text
/// Σ_R = Σ_aa + A Σ_cc Aᵀ − A Σ_ca − Σ_ac Aᵀ,   A = Ad(R⁻¹),
/// Σ_q|c = Ad(M⁻¹) Σ_R Ad(M⁻¹)ᵀ + Σ_M
/// ```
///
/// (the step is a leaf of the graph: its variable's marginal is the one of `a` carried
/// through the step, and the other marginals do not change). Where the optimiser has no
/// marginals (a batch optimiser) or the keys are not in it, the covariance is `fallback`: the
/// drift accumulated since the last closure, which is also the query's own covariance.
pub(crate) struct GraphUncertainty<'a, G> {
    pub optimizer: &'a G,
    pub keyframes: &'a [Keyframe],
    pub query: u64,
    pub step: Option<PendingStep>,
    pub fallback: &'a DMatrix<f64>,
}

impl<G: GraphOptimizer> GraphUncertainty<'_, G> {
    fn read_marginals(&self, candidate: u64) -> Option<Matrix3<f64>> {
        let anchor = self.step.map_or(self.query, |s| s.from);
        let keys = [keyframe_key(candidate).into(), keyframe_key(anchor).into()];
        let joint = self.optimizer.joint_marginal(&keys).ok()??;
        if joint.shape() != (6, 6) {
            return None;
        }
        let block = |r: usize, c: usize| -> Matrix3<f64> {
            Matrix3::from_fn(|i, j| joint[(3 * r + i, 3 * c + j)])
        };
        let (xc, xa) = (
            self.keyframes.get(candidate as usize)?.world_from_sensor,
            self.keyframes.get(anchor as usize)?.world_from_sensor,
        );
        let a = xc.between(&xa).inverse().adjoint();
        let (scc, sca, saa) = (block(0, 0), block(0, 1), block(1, 1));
        let mut rel = saa + a * scc * a.transpose() - a * sca - sca.transpose() * a.transpose();
        if let Some(step) = self.step {
            let ad = step.measured.inverse().adjoint();
            rel = ad * rel * ad.transpose() + step.covariance;
        }
        let rel = (rel + rel.transpose()) * 0.5;
        rel.iter().all(|v| v.is_finite()).then_some(rel)
    }
}

impl<G: GraphOptimizer> RelativeUncertainty for GraphUncertainty<'_, G> {
    fn relative_covariance(&self, query: u64, candidate: u64) -> Option<DMatrix<f64>> {
        let rel = (query == self.query).then(|| self.read_marginals(candidate)).flatten();
        match rel {
            Some(m) => Some(DMatrix::from_iterator(3, 3, m.iter().copied())),
            None => Some(self.fallback.clone()),
        }
    }
    /// The drift accumulated along the odometry since the last closure.
    fn query_covariance(&self, _query: u64) -> Option<DMatrix<f64>> {
        Some(self.fallback.clone())
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector3};
    use slam_core::graph::{FactorGraph, KeyId, Values};
    use slam_core::stages::OptimizationSummary;
    use slam_core::{GraphOptimizer, LieGroup, RelativeUncertainty, Se2, Timestamp};

    use super::{GraphUncertainty, PendingStep};
    use crate::graph::{Keyframe, keyframe_key};

    /// Hands out one fixed joint marginal for keys `[c, a]`.
    struct Marginals {
        keys: [KeyId; 2],
        joint: DMatrix<f64>,
    }

    impl GraphOptimizer for Marginals {
        type Error = std::io::Error;
        fn optimize(
            &mut self,
            _: &FactorGraph,
            _: &mut Values,
        ) -> Result<OptimizationSummary, Self::Error> {
            unreachable!("not optimised")
        }
        fn joint_marginal(&self, keys: &[KeyId]) -> Result<Option<DMatrix<f64>>, Self::Error> {
            Ok((keys == self.keys).then(|| self.joint.clone()))
        }
    }

    fn keyframe(id: u64, pose: Se2) -> Keyframe {
        Keyframe {
            id,
            stamp: Timestamp::from_nanos(id as i64),
            world_from_sensor: pose,
            points: vec![],
        }
    }

    /// `X_c⁻¹ X_q` with the perturbations `δ = (δ_c, δ_a, δ_M)` applied, in the tangent of
    /// the unperturbed relative pose.
    fn perturbed(xc: &Se2, xa: &Se2, m: &Se2, d: &SVector<f64, 9>) -> Vector3<f64> {
        let e = |i: usize| Se2::exp(&Vector3::new(d[i], d[i + 1], d[i + 2]));
        let nominal = xc.inverse().compose(xa).compose(m);
        let moved =
            xc.compose(&e(0)).inverse().compose(&xa.compose(&e(3))).compose(m).compose(&e(6));
        nominal.inverse().compose(&moved).log()
    }

    /// The propagated covariance is `J Σ Jᵀ` for the Jacobian `J` of the relative pose's
    /// tangent in the perturbations of the candidate, the anchor and the step (central
    /// differences), with a correlated joint marginal: the signs and the adjoints are right.
    #[test]
    fn the_relative_covariance_is_the_first_order_propagation_of_the_joint_marginal() {
        let (xc, xa, m) =
            (Se2::new(1.0, -2.0, 0.7), Se2::new(4.0, 1.5, -2.1), Se2::new(0.4, 0.1, 0.3));
        let a = DMatrix::from_fn(6, 6, |i, j| ((i * 7 + j * 3) % 5) as f64 * 0.01 - 0.02);
        let joint = &a * a.transpose() + DMatrix::identity(6, 6) * 1e-3;
        let step_cov = Matrix3::new(4e-4, 1e-5, 0.0, 1e-5, 2e-4, 3e-6, 0.0, 3e-6, 1e-4);
        let keyframes: Vec<Keyframe> =
            (0..3).map(|i| keyframe(i, [xc, Se2::identity(), xa][i as usize])).collect();
        let optimizer = Marginals {
            keys: [keyframe_key(0).into(), keyframe_key(2).into()],
            joint: joint.clone(),
        };
        let fallback = DMatrix::identity(3, 3);
        let u = GraphUncertainty {
            optimizer: &optimizer,
            keyframes: &keyframes,
            query: 3,
            step: Some(PendingStep { from: 2, measured: m, covariance: step_cov }),
            fallback: &fallback,
        };
        let got = u.relative_covariance(3, 0).unwrap();
        let mut jac = SMatrix::<f64, 3, 9>::zeros();
        let h = 1e-6;
        for k in 0..9 {
            let mut d = SVector::<f64, 9>::zeros();
            d[k] = h;
            let plus = perturbed(&xc, &xa, &m, &d);
            d[k] = -h;
            let minus = perturbed(&xc, &xa, &m, &d);
            jac.set_column(k, &((plus - minus) / (2.0 * h)));
        }
        let mut sigma = SMatrix::<f64, 9, 9>::zeros();
        for i in 0..6 {
            for j in 0..6 {
                sigma[(i, j)] = joint[(i, j)];
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                sigma[(6 + i, 6 + j)] = step_cov[(i, j)];
            }
        }
        let want = jac * sigma * jac.transpose();
        for i in 0..3 {
            for j in 0..3 {
                assert!((got[(i, j)] - want[(i, j)]).abs() < 1e-8, "{got} against {want}");
            }
        }
        // another query, or no marginals for these keys: the fallback
        assert_eq!(u.relative_covariance(4, 0).unwrap(), fallback);
        assert_eq!(u.relative_covariance(3, 1).unwrap(), fallback);
    }
}
