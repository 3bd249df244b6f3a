//! The θ rows of the covariance and of the gyroscope-bias Jacobian as one row-major 3×12 panel,
//! and the two products of the per-sample update (module `step`).
//!
//! Both factors of `A = P L` reach the θ rows through one 3×3 matrix each: `L` adds `cV` and `V`
//! times them to the y and v rows, `P` multiplies them by `Aθθ`. Laid out row by row,
//! `[Σθθ | Σθy | Σθv | ∂θ/∂b_g]`, the eight products `V·` and `Aθθ·` of those four blocks are one
//! 6×3 by 3×12 product whose rows are twelve contiguous values: six SSE2 registers, each entry of
//! `V` and `Aθθ` broadcast once, no other shuffle. As nalgebra's column-major 3×3 blocks, every
//! column is a register and a half, and the same products spend nearly as many shuffles and
//! scalar operations as vector multiplications.
//!
//! The kernels are kept out of line (`#[inline(never)]`): inlined into the long per-sample update,
//! LLVM's SLP vectorizer regroups their scalar operations by its own cost model and the row
//! structure is lost (measured with callgrind on the update alone: a fifth more instructions).

use nalgebra::Matrix3;

/// The columns of a panel row.
pub(crate) const WIDTH: usize = 12;
/// Where `Σθθ` starts in a row.
pub(crate) const TT: usize = 0;
/// Where `Σθy` starts in a row.
pub(crate) const TY: usize = 3;
/// Where `Σθv` starts in a row.
pub(crate) const TV: usize = 6;
/// Where `∂θ/∂b_g` starts in a row.
pub(crate) const TH: usize = 9;

/// Three rows: the θ rows of `[Σθθ | Σθy | Σθv | ∂θ/∂b_g]`.
pub(crate) type Panel = [[f64; WIDTH]; 3];

/// A 3×3 matrix row by row.
pub(crate) type Rows3 = [[f64; 3]; 3];

/// The zero panel.
pub(crate) const ZERO_PANEL: Panel = [[0.0; WIDTH]; 3];

/// The zero 3×3 matrix.
pub(crate) const ZERO_ROWS3: Rows3 = [[0.0; 3]; 3];

/// `out = m · panel`.
#[inline(always)]
fn times(m: &Matrix3<f64>, panel: &Panel, out: &mut Panel) {
    for r in 0..3 {
        for j in 0..WIDTH {
            out[r][j] = m[(r, 0)] * panel[0][j] + m[(r, 1)] * panel[1][j] + m[(r, 2)] * panel[2][j];
        }
    }
}

/// `u^ · panel`, the cross product of `u` with every column.
#[inline(never)]
pub(crate) fn cross_panel(u: &nalgebra::Vector3<f64>, panel: &Panel) -> Panel {
    let mut out = ZERO_PANEL;
    let p = panel;
    for j in 0..WIDTH {
        out[0][j] = u.y * p[2][j] - u.z * p[1][j];
        out[1][j] = u.z * p[0][j] - u.x * p[2][j];
        out[2][j] = u.x * p[1][j] - u.y * p[0][j];
    }
    out
}

/// `(v · panel, a · panel)`.
#[inline(never)]
pub(crate) fn times_panel_twice(v: &Matrix3<f64>, a: &Matrix3<f64>, panel: &Panel) -> [Panel; 2] {
    let mut out = [ZERO_PANEL; 2];
    times(v, panel, &mut out[0]);
    times(a, panel, &mut out[1]);
    out
}

/// `out = (first 3×3 block of p) · bᵀ`.
#[inline(always)]
fn block_times_transpose(p: &Panel, b: &Matrix3<f64>, out: &mut Rows3) {
    for r in 0..3 {
        for k in 0..3 {
            out[r][k] = p[r][0] * b[(k, 0)] + p[r][1] * b[(k, 1)] + p[r][2] * b[(k, 2)];
        }
    }
}

/// The upper triangle of `Wθ Vᵀ` for `w = V · panel` (`= V Σθθ Vᵀ`, symmetric, when the first
/// block of the panel is `Σθθ`).
#[inline(never)]
pub(crate) fn sandwich(w: &Panel, v: &Matrix3<f64>) -> Rows3 {
    let mut out = ZERO_ROWS3;
    block_times_transpose_upper(w, v, &mut out);
    out
}

/// `out = (first 3×3 block of p) · bᵀ` for a product known to be symmetric: its upper
/// triangle only (the lower one is left as it is).
#[inline(always)]
fn block_times_transpose_upper(p: &Panel, b: &Matrix3<f64>, out: &mut Rows3) {
    for r in 0..3 {
        for k in r..3 {
            out[r][k] = p[r][0] * b[(k, 0)] + p[r][1] * b[(k, 1)] + p[r][2] * b[(k, 2)];
        }
    }
}

/// `(Wθ Vᵀ, Mθ Vᵀ, Mθ Aᵀ)` for `w = V · panel`, `m = A · panel`; of the symmetric first and last
/// (when the first block of the panel is the symmetric `Σθθ`) only the upper triangles.
#[inline(never)]
pub(crate) fn sandwiches(w: &Panel, m: &Panel, v: &Matrix3<f64>, a: &Matrix3<f64>) -> [Rows3; 3] {
    let mut out = [ZERO_ROWS3; 3];
    block_times_transpose_upper(w, v, &mut out[0]);
    block_times_transpose(m, v, &mut out[1]);
    block_times_transpose_upper(m, a, &mut out[2]);
    out
}

/// The 3×3 block of `panel` starting at column `c0`.
pub(crate) fn block(panel: &Panel, c0: usize) -> Matrix3<f64> {
    Matrix3::from_fn(|r, k| panel[r][c0 + k])
}

/// `m` as nalgebra's matrix.
pub(crate) fn matrix(m: &Rows3) -> Matrix3<f64> {
    Matrix3::from_fn(|r, k| m[r][k])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn some_matrix(seed: f64) -> Matrix3<f64> {
        Matrix3::from_fn(|r, c| ((r * 3 + c) as f64 * 0.37 + seed).sin())
    }

    #[test]
    fn panel_products_equal_nalgebra_ones() {
        let blocks = [some_matrix(1.0), some_matrix(2.0), some_matrix(3.0), some_matrix(4.0)];
        let mut panel = ZERO_PANEL;
        for (b, m) in blocks.iter().enumerate() {
            for r in 0..3 {
                for k in 0..3 {
                    panel[r][[TT, TY, TV, TH][b] + k] = m[(r, k)];
                }
            }
        }
        let (v, a) = (some_matrix(5.0), some_matrix(6.0));
        let out = times_panel_twice(&v, &a, &panel);
        let u = nalgebra::Vector3::new(0.3, -0.7, 1.1);
        let cross = cross_panel(&u, &panel);
        for (b, m) in blocks.iter().enumerate() {
            assert!((block(&out[0], [TT, TY, TV, TH][b]) - v * m).amax() < 1e-15);
            assert!((block(&out[1], [TT, TY, TV, TH][b]) - a * m).amax() < 1e-15);
            assert!((block(&cross, [TT, TY, TV, TH][b]) - u.cross_matrix() * m).amax() < 1e-15);
        }
        let [g, n, t] = sandwiches(&out[0], &out[1], &v, &a);
        assert_eq!(sandwich(&out[0], &v), g);
        let upper = |m: Matrix3<f64>| m.upper_triangle();
        assert!((upper(matrix(&g)) - upper(v * blocks[0] * v.transpose())).amax() < 1e-14);
        assert!((matrix(&n) - a * blocks[0] * v.transpose()).amax() < 1e-14);
        assert!((upper(matrix(&t)) - upper(a * blocks[0] * a.transpose())).amax() < 1e-14);
    }
}
