//! Variable keys: a symbol byte and an index packed into a [`KeyId`], and [`Key<V>`], the same
//! id tagged with the variable's type so that a pose key cannot be used to fetch a landmark.

use core::fmt;
use core::marker::PhantomData;

/// An untyped variable id: a symbol byte (`b'x'` for poses, `b'l'` for landmarks, ...) and a
/// 32-bit index, packed as `symbol << 56 | index` like GTSAM's `Symbol`. Ordered by symbol,
/// then index.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct KeyId(u64);

impl KeyId {
    /// From a symbol byte and an index.
    pub const fn new(symbol: u8, index: u32) -> Self {
        Self(((symbol as u64) << 56) | index as u64)
    }
    /// The symbol byte.
    pub const fn symbol(self) -> u8 {
        (self.0 >> 56) as u8
    }
    /// The index.
    pub const fn index(self) -> u32 {
        (self.0 & 0xffff_ffff) as u32
    }
    /// The packed 64-bit value.
    pub const fn as_raw(self) -> u64 {
        self.0
    }
}

/// `x12` for printable symbols, `#<raw>` otherwise.
impl fmt::Display for KeyId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.symbol();
        if s.is_ascii_graphic() && (self.0 >> 32) & 0x00ff_ffff == 0 {
            write!(f, "{}{}", s as char, self.index())
        } else {
            write!(f, "#{}", self.0)
        }
    }
}

impl fmt::Debug for KeyId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

/// A [`KeyId`] tagged with the type `V` of the variable it names.
pub struct Key<V> {
    id: KeyId,
    _type: PhantomData<fn() -> V>,
}

impl<V> Key<V> {
    /// From a symbol byte and an index.
    pub const fn new(symbol: u8, index: u32) -> Self {
        Self { id: KeyId::new(symbol, index), _type: PhantomData }
    }
    /// Tags an untyped id.
    pub const fn from_id(id: KeyId) -> Self {
        Self { id, _type: PhantomData }
    }
    /// The untyped id.
    pub const fn id(self) -> KeyId {
        self.id
    }
}

impl<V> Clone for Key<V> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<V> Copy for Key<V> {}
impl<V> PartialEq for Key<V> {
    fn eq(&self, other: &Self) -> bool {
        self.id == other.id
    }
}
impl<V> Eq for Key<V> {}
impl<V> core::hash::Hash for Key<V> {
    fn hash<H: core::hash::Hasher>(&self, state: &mut H) {
        self.id.hash(state);
    }
}
impl<V> fmt::Debug for Key<V> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Key<{}>({})", core::any::type_name::<V>(), self.id)
    }
}
impl<V> fmt::Display for Key<V> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(&self.id, f)
    }
}
impl<V> From<Key<V>> for KeyId {
    fn from(k: Key<V>) -> KeyId {
        k.id
    }
}
