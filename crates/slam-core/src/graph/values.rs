//! [`Values`]: the current estimate of every variable, keyed by [`KeyId`].

use std::collections::BTreeMap;

use super::keys::{Key, KeyId};
use super::variable::{DynVariable, Variable};
use crate::error::ValuesError;

/// A set of variables of any [`Variable`] types, each under a unique key, iterated in key
/// order (so every traversal is deterministic).
#[derive(Debug, Default)]
pub struct Values {
    map: BTreeMap<KeyId, Box<dyn DynVariable>>,
}

impl Clone for Values {
    fn clone(&self) -> Self {
        Self { map: self.map.iter().map(|(k, v)| (*k, v.clone_boxed())).collect() }
    }
}

impl Values {
    /// No variables.
    pub fn new() -> Self {
        Self::default()
    }
    /// Number of variables.
    pub fn len(&self) -> usize {
        self.map.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.map.is_empty()
    }
    /// Adds a variable; an error if the key is taken.
    pub fn insert<V: Variable>(&mut self, key: Key<V>, value: V) -> Result<(), ValuesError> {
        let id = key.id();
        if self.map.contains_key(&id) {
            return Err(ValuesError::Duplicate { key: id });
        }
        self.map.insert(id, Box::new(value));
        Ok(())
    }
    /// Replaces the value of an existing variable of the same type.
    pub fn update<V: Variable>(&mut self, key: Key<V>, value: V) -> Result<(), ValuesError> {
        *self.get_mut(key)? = value;
        Ok(())
    }
    /// Adds or replaces (also changing the type).
    pub fn insert_or_replace<V: Variable>(&mut self, key: Key<V>, value: V) {
        self.map.insert(key.id(), Box::new(value));
    }
    /// Adds or replaces a boxed variable of any type (for generic code that holds
    /// [`DynVariable`]s, such as an optimiser's own copy of the estimate).
    pub fn insert_boxed(&mut self, key: KeyId, value: Box<dyn DynVariable>) {
        self.map.insert(key, value);
    }
    /// Removes a variable, returning whether it was there.
    pub fn remove(&mut self, key: KeyId) -> bool {
        self.map.remove(&key).is_some()
    }
    /// The variable under `key`, which must have type `V`.
    pub fn get<V: Variable>(&self, key: Key<V>) -> Result<&V, ValuesError> {
        let id = key.id();
        let v = self.map.get(&id).ok_or(ValuesError::Missing { key: id })?;
        v.as_any().downcast_ref::<V>().ok_or(ValuesError::WrongType {
            key: id,
            stored: v.type_name(),
            requested: V::TYPE_NAME,
        })
    }
    /// Mutable access to the variable under `key`, which must have type `V`.
    pub fn get_mut<V: Variable>(&mut self, key: Key<V>) -> Result<&mut V, ValuesError> {
        let id = key.id();
        let v = self.map.get_mut(&id).ok_or(ValuesError::Missing { key: id })?;
        let stored = v.type_name();
        v.as_any_mut().downcast_mut::<V>().ok_or(ValuesError::WrongType {
            key: id,
            stored,
            requested: V::TYPE_NAME,
        })
    }
    /// The untyped variable under `key`.
    pub fn get_dyn(&self, key: KeyId) -> Result<&dyn DynVariable, ValuesError> {
        self.map.get(&key).map(|b| b.as_ref()).ok_or(ValuesError::Missing { key })
    }
    /// The untyped variable under `key`, mutably (for generic code that writes estimates in
    /// place, [`DynVariable::assign_from`] then [`DynVariable::retract_in_place`]).
    pub fn get_dyn_mut(&mut self, key: KeyId) -> Option<&mut dyn DynVariable> {
        self.map.get_mut(&key).map(|b| b.as_mut() as &mut dyn DynVariable)
    }
    /// Whether `key` is present.
    pub fn contains(&self, key: KeyId) -> bool {
        self.map.contains_key(&key)
    }
    /// Tangent dimension of the variable under `key`.
    pub fn dim(&self, key: KeyId) -> Result<usize, ValuesError> {
        self.get_dyn(key).map(|v| v.dim())
    }
    /// Sum of all tangent dimensions.
    pub fn total_dim(&self) -> usize {
        self.map.values().map(|v| v.dim()).sum()
    }
    /// The keys in order.
    pub fn keys(&self) -> impl Iterator<Item = KeyId> + '_ {
        self.map.keys().copied()
    }
    /// `(key, variable)` pairs in key order.
    pub fn iter(&self) -> impl Iterator<Item = (KeyId, &dyn DynVariable)> + '_ {
        self.map.iter().map(|(k, v)| (*k, v.as_ref()))
    }
    /// Makes `self` equal to `other`. When both hold the same keys with the same types (the
    /// case of an optimiser's trial estimate), the variables are copied in place without
    /// allocating; otherwise `self` becomes a clone of `other`.
    pub fn assign(&mut self, other: &Values) {
        let same_shape = self.map.len() == other.map.len()
            && self.map.keys().zip(other.map.keys()).all(|(a, b)| a == b);
        if same_shape {
            for (dst, src) in self.map.values_mut().zip(other.map.values()) {
                if !dst.assign_from(src.as_ref()) {
                    *dst = src.clone_boxed();
                }
            }
        } else {
            *self = other.clone();
        }
    }
    /// Retracts one variable in place by `delta` (of the variable's dimension).
    pub fn retract(&mut self, key: KeyId, delta: &[f64]) -> Result<(), ValuesError> {
        let v = self.map.get_mut(&key).ok_or(ValuesError::Missing { key })?;
        if delta.len() != v.dim() {
            return Err(ValuesError::DimensionMismatch {
                key,
                expected: v.dim(),
                got: delta.len(),
            });
        }
        v.retract_in_place(delta);
        Ok(())
    }
    /// Local coordinates `other[key] ⊖ self[key]` of one variable present in both.
    pub fn local(&self, other: &Values, key: KeyId) -> Result<Vec<f64>, ValuesError> {
        let a = self.get_dyn(key)?;
        let b = other.get_dyn(key)?;
        let mut out = vec![0.0; a.dim()];
        if a.local_dyn(b, &mut out) {
            Ok(out)
        } else {
            Err(ValuesError::WrongType { key, stored: b.type_name(), requested: a.type_name() })
        }
    }
}
