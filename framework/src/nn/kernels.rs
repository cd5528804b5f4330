//! Dense row-major kernels on faer (`Par::Seq`, deterministic).

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Row-major `rows × cols` view with row stride `rs` starting at `s[0]`.
#[inline]
pub(crate) fn view(s: &[f32], rows: usize, cols: usize, rs: usize) -> MatRef<'_, f32> {
    MatRef::from_row_major_slice_with_stride(s, rows, cols, rs)
}

/// Mutable row-major view.
#[inline]
pub(crate) fn view_mut(s: &mut [f32], rows: usize, cols: usize, rs: usize) -> MatMut<'_, f32> {
    MatMut::from_row_major_slice_with_stride_mut(s, rows, cols, rs)
}

/// `dst ← a b` (`add = false`) or `dst ← dst + a b` (`add = true`).
#[inline]
pub(crate) fn gemm(dst: MatMut<'_, f32>, add: bool, a: MatRef<'_, f32>, b: MatRef<'_, f32>) {
    let acc = if add { Accum::Add } else { Accum::Replace };
    matmul(dst, acc, a, b, 1.0f32, Par::Seq);
}

/// Adds the bias row `b` to every row of `y` (`rows × b.len()`, contiguous).
#[inline]
pub(crate) fn add_bias(y: &mut [f32], b: &[f32]) {
    for row in y.chunks_exact_mut(b.len()) {
        for (x, bi) in row.iter_mut().zip(b) {
            *x += bi;
        }
    }
}

/// `y ← max(y, 0)`.
#[inline]
pub(crate) fn relu(y: &mut [f32]) {
    for x in y {
        *x = x.max(0.0);
    }
}

/// `db ← db + Σ_rows dz`.
#[inline]
pub(crate) fn add_col_sums(db: &mut [f32], dz: &[f32]) {
    for row in dz.chunks_exact(db.len()) {
        for (d, g) in db.iter_mut().zip(row) {
            *d += g;
        }
    }
}

/// ReLU backward on the post-activation `a`: `g ← g · 1[a > 0]`.
#[inline]
pub(crate) fn relu_backward(g: &mut [f32], a: &[f32]) {
    for (gi, ai) in g.iter_mut().zip(a) {
        if *ai <= 0.0 {
            *gi = 0.0;
        }
    }
}
