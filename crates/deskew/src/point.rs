//! What the deskewer moves: any `Copy` point type that exposes its coordinates.
//!
//! Implemented for `[f32; 3]`, `[f64; 3]`, `[f32; 2]`, `[f64; 2]` and nalgebra's `Point3` and
//! `Point2` over `f32` and `f64`. A driver's own layout (say `x, y, z, intensity, ring`)
//! implements [`DeskewPoint`] in a few lines and is then deskewed in place, its other fields
//! untouched.

use nalgebra::{Point2, Point3};

use crate::scalar::Scalar;

/// Whether a point type is planar or spatial.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dim {
    /// `(x, y)`: a point in the sensor's `z = 0` plane. Deskewing keeps the `x, y` of the
    /// spatial result (exact for planar motion; any roll, pitch or vertical motion of the
    /// model only moves the dropped `z`).
    Two,
    /// `(x, y, z)`.
    Three,
}

/// A point a sweep is made of, with coordinates in the sensor frame.
pub trait DeskewPoint: Copy + Send + Sync {
    /// The coordinate type (`f32` or `f64`); the per-point arithmetic runs in it.
    type Scalar: Scalar;
    /// Planar or spatial.
    const DIM: Dim;
    /// The coordinates `[x, y, z]`; planar points give `z = 0`.
    fn xyz(&self) -> [Self::Scalar; 3];
    /// Sets the coordinates (planar points ignore `z`); other fields stay as they are.
    fn set_xyz(&mut self, xyz: [Self::Scalar; 3]);
}

macro_rules! impl_points {
    ($($s:ty),*) => {$(
        impl DeskewPoint for [$s; 3] {
            type Scalar = $s;
            const DIM: Dim = Dim::Three;
            #[inline(always)]
            fn xyz(&self) -> [$s; 3] {
                *self
            }
            #[inline(always)]
            fn set_xyz(&mut self, xyz: [$s; 3]) {
                *self = xyz;
            }
        }
        impl DeskewPoint for [$s; 2] {
            type Scalar = $s;
            const DIM: Dim = Dim::Two;
            #[inline(always)]
            fn xyz(&self) -> [$s; 3] {
                [self[0], self[1], 0.0]
            }
            #[inline(always)]
            fn set_xyz(&mut self, xyz: [$s; 3]) {
                *self = [xyz[0], xyz[1]];
            }
        }
        impl DeskewPoint for Point3<$s> {
            type Scalar = $s;
            const DIM: Dim = Dim::Three;
            #[inline(always)]
            fn xyz(&self) -> [$s; 3] {
                [self.x, self.y, self.z]
            }
            #[inline(always)]
            fn set_xyz(&mut self, xyz: [$s; 3]) {
                *self = Point3::new(xyz[0], xyz[1], xyz[2]);
            }
        }
        impl DeskewPoint for Point2<$s> {
            type Scalar = $s;
            const DIM: Dim = Dim::Two;
            #[inline(always)]
            fn xyz(&self) -> [$s; 3] {
                [self.x, self.y, 0.0]
            }
            #[inline(always)]
            fn set_xyz(&mut self, xyz: [$s; 3]) {
                *self = Point2::new(xyz[0], xyz[1]);
            }
        }
    )*};
}

impl_points!(f32, f64);
