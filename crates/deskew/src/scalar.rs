//! The storage scalar of a point buffer: `f32` or `f64`. The per-point arithmetic runs in the
//! storage type (a pose table is converted to it once per sweep).

use core::fmt::Debug;
use core::ops::{Add, Mul, Sub};

use wide::{f32x4, f64x4};

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// `f32` or `f64` (sealed): what a [`DeskewPoint`](crate::DeskewPoint) stores its coordinates
/// in and what the per-point kernel computes in.
pub trait Scalar:
    sealed::Sealed
    + Copy
    + Send
    + Sync
    + Debug
    + PartialOrd
    + Default
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + 'static
{
    /// Zero.
    const ZERO: Self;
    /// Four lanes of `Self` (SIMD registers: one SSE register for `f32`, two for `f64`).
    type Lanes: Lanes<Self>;
    /// Rounded from `f64`.
    fn from_f64(v: f64) -> Self;
    /// Exactly from `f32`.
    fn from_f32(v: f32) -> Self;
    /// Widened (exactly) to `f64`.
    fn to_f64(self) -> f64;
    /// Whether the value is neither NaN nor infinite.
    fn is_finite(self) -> bool;
    /// The table segment of the coordinate `self`: `⌊self⌋` for `0 ≤ self < 2²²`, except
    /// that a whole number `k` may give `k − 1` (either segment holds the node there); values
    /// below 0.5 give 0, large ones saturate at `2²²` and NaN gives an unspecified index
    /// (callers clamp it to their table). Computed by rounding
    /// with the `2²³` (`f64`: `2⁵²`) magic number, which is cheaper than a saturating
    /// float-to-integer conversion.
    fn segment_index(self) -> usize;
}

impl Scalar for f32 {
    const ZERO: Self = 0.0;
    type Lanes = f32x4;
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    #[inline(always)]
    fn from_f32(v: f32) -> Self {
        v
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
    #[inline(always)]
    fn segment_index(self) -> usize {
        // x + 2²³ for x in [0, 2²²] holds round(x) in its mantissa.
        const MAGIC: f32 = 8_388_608.0;
        let x = self.clamp(0.5, 4_194_304.5) - 0.5;
        ((x + MAGIC).to_bits() - MAGIC.to_bits()) as usize
    }
}

impl Scalar for f64 {
    const ZERO: Self = 0.0;
    type Lanes = f64x4;
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn from_f32(v: f32) -> Self {
        f64::from(v)
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    #[inline(always)]
    fn segment_index(self) -> usize {
        const MAGIC: f64 = 4_503_599_627_370_496.0;
        let x = self.clamp(0.5, 4_194_304.5) - 0.5;
        ((x + MAGIC).to_bits() - MAGIC.to_bits()) as usize
    }
}

/// Four lanes of a [`Scalar`], operated on lane by lane (an implementation detail of the
/// kernels, public only because [`Scalar`] names it).
pub trait Lanes<S>:
    Copy + Send + Sync + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self>
{
    /// From four values.
    fn from_array(values: [S; 4]) -> Self;
    /// The same value in every lane.
    fn splat(value: S) -> Self;
    /// The four values.
    fn to_array(self) -> [S; 4];
    /// Lane-wise minimum (either operand for NaN).
    fn min(self, other: Self) -> Self;
    /// Lane-wise maximum (either operand for NaN).
    fn max(self, other: Self) -> Self;
}

macro_rules! impl_lanes {
    ($s:ty, $l:ty) => {
        impl Lanes<$s> for $l {
            #[inline(always)]
            fn from_array(values: [$s; 4]) -> Self {
                <$l>::new(values)
            }
            #[inline(always)]
            fn splat(value: $s) -> Self {
                <$l>::splat(value)
            }
            #[inline(always)]
            fn to_array(self) -> [$s; 4] {
                <$l>::to_array(self)
            }
            #[inline(always)]
            fn min(self, other: Self) -> Self {
                <$l>::fast_min(self, other)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                <$l>::fast_max(self, other)
            }
        }
    };
}

impl_lanes!(f32, f32x4);
impl_lanes!(f64, f64x4);
