//! The [`Variable`] trait (a manifold with a retraction) and its object-safe twin
//! [`DynVariable`], with implementations for the poses of [`crate::lie`], points and IMU biases.

use core::any::Any;
use core::fmt::Debug;

use nalgebra::{SVector, Vector2, Vector3};

use crate::lie::{LieGroup, NavState, Se2, Se3, So2, So3};
use crate::sensor::ImuBias;

/// A variable of a factor graph: a manifold of dimension `DIM` with a retraction and its
/// inverse, the local coordinates.
///
/// **Invariant** (checked for every implementation by property tests):
/// `x.retract_slice(&x.local(y)) == y`, and `retract_slice` of zero is the identity.
///
/// The slice methods read and write exactly `DIM` values; [`crate::graph::Values`] checks the
/// lengths before calling them, so implementations may index without further checks.
pub trait Variable: Clone + Debug + Send + Sync + 'static {
    /// Tangent-space dimension.
    const DIM: usize;
    /// Short type name for error messages (`"Se3"`).
    const TYPE_NAME: &'static str;
    /// `self ⊕ delta`.
    fn retract_slice(&self, delta: &[f64]) -> Self;
    /// Writes `other ⊖ self` (the `delta` with `self ⊕ delta = other`) into `out`.
    fn local_slice(&self, other: &Self, out: &mut [f64]);
}

/// Object-safe view of a [`Variable`], for heterogeneous storage in
/// [`crate::graph::Values`]. Implemented for every `Variable`; not meant to be implemented by
/// hand.
pub trait DynVariable: Debug + Send + Sync {
    /// Tangent-space dimension.
    fn dim(&self) -> usize;
    /// Short type name.
    fn type_name(&self) -> &'static str;
    /// Retracts in place; `delta.len()` must equal [`DynVariable::dim`] (checked by the caller).
    fn retract_in_place(&mut self, delta: &[f64]);
    /// Writes `other ⊖ self` into `out`; `false` when `other` has another type.
    fn local_dyn(&self, other: &dyn DynVariable, out: &mut [f64]) -> bool;
    /// A boxed copy.
    fn clone_boxed(&self) -> Box<dyn DynVariable>;
    /// Overwrites `self` with `other` without allocating; `false` (and `self` unchanged) when
    /// `other` has another type.
    fn assign_from(&mut self, other: &dyn DynVariable) -> bool;
    /// For downcasting to the concrete type.
    fn as_any(&self) -> &dyn Any;
    /// For downcasting to the concrete type.
    fn as_any_mut(&mut self) -> &mut dyn Any;
}

impl<V: Variable> DynVariable for V {
    fn dim(&self) -> usize {
        V::DIM
    }
    fn type_name(&self) -> &'static str {
        V::TYPE_NAME
    }
    fn retract_in_place(&mut self, delta: &[f64]) {
        *self = self.retract_slice(delta);
    }
    fn local_dyn(&self, other: &dyn DynVariable, out: &mut [f64]) -> bool {
        match other.as_any().downcast_ref::<V>() {
            Some(o) => {
                self.local_slice(o, out);
                true
            }
            None => false,
        }
    }
    fn clone_boxed(&self) -> Box<dyn DynVariable> {
        Box::new(self.clone())
    }
    fn assign_from(&mut self, other: &dyn DynVariable) -> bool {
        match other.as_any().downcast_ref::<V>() {
            Some(o) => {
                self.clone_from(o);
                true
            }
            None => false,
        }
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}

/// Implements [`Variable`] for a [`LieGroup`] with its own chart (`retract`/`local`).
macro_rules! lie_variable {
    ($t:ty, $n:literal, $name:literal) => {
        impl Variable for $t {
            const DIM: usize = $n;
            const TYPE_NAME: &'static str = $name;
            fn retract_slice(&self, delta: &[f64]) -> Self {
                LieGroup::<$n>::retract(self, &SVector::<f64, $n>::from_column_slice(&delta[..$n]))
            }
            fn local_slice(&self, other: &Self, out: &mut [f64]) {
                out[..$n].copy_from_slice(LieGroup::<$n>::local(self, other).as_slice());
            }
        }
    };
}

lie_variable!(So2, 1, "So2");
lie_variable!(Se2, 3, "Se2");
lie_variable!(So3, 3, "So3");
lie_variable!(Se3, 6, "Se3");
lie_variable!(NavState, 9, "NavState");

/// Implements [`Variable`] for a Euclidean vector (additive retraction).
macro_rules! vector_variable {
    ($t:ty, $n:literal, $name:literal) => {
        impl Variable for $t {
            const DIM: usize = $n;
            const TYPE_NAME: &'static str = $name;
            fn retract_slice(&self, delta: &[f64]) -> Self {
                self + <$t>::from_column_slice(&delta[..$n])
            }
            fn local_slice(&self, other: &Self, out: &mut [f64]) {
                out[..$n].copy_from_slice((other - self).as_slice());
            }
        }
    };
}

vector_variable!(Vector2<f64>, 2, "Point2");
vector_variable!(Vector3<f64>, 3, "Point3");
vector_variable!(SVector<f64, 1>, 1, "Scalar");

/// Additive, in the order `[acc; gyro]`.
impl Variable for ImuBias {
    const DIM: usize = 6;
    const TYPE_NAME: &'static str = "ImuBias";
    fn retract_slice(&self, delta: &[f64]) -> Self {
        ImuBias::from_vector(
            &(self.to_vector() + SVector::<f64, 6>::from_column_slice(&delta[..6])),
        )
    }
    fn local_slice(&self, other: &Self, out: &mut [f64]) {
        out[..6].copy_from_slice((other.to_vector() - self.to_vector()).as_slice());
    }
}
