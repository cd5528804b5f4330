//! Dense row-major kernels on faer (deterministic; one or two threads give the same bits).

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use std::sync::Arc;

/// A row-major `rows × cols` matrix with row stride `rs`, held as its column-major
/// transpose (`cols × rows`, column stride `rs`): faer's native layout.
#[derive(Clone, Copy)]
pub(crate) struct RowMajor<'a> {
    t: MatRef<'a, f32>,
}

impl<'a> RowMajor<'a> {
    /// The transposed matrix (a free relabelling).
    #[inline]
    pub(crate) fn transpose(self) -> RowMajorT<'a> {
        RowMajorT { t: self.t }
    }
}

/// The transpose of a [`RowMajor`] view.
#[derive(Clone, Copy)]
pub(crate) struct RowMajorT<'a> {
    t: MatRef<'a, f32>,
}

/// Either a row-major view or its transpose, as the column-major transpose faer sees.
pub(crate) trait AsT<'a> {
    /// `Xᵀ` as a faer view.
    fn t(self) -> MatRef<'a, f32>;
}

impl<'a> AsT<'a> for RowMajor<'a> {
    #[inline]
    fn t(self) -> MatRef<'a, f32> {
        self.t
    }
}

impl<'a> AsT<'a> for RowMajorT<'a> {
    #[inline]
    fn t(self) -> MatRef<'a, f32> {
        self.t.transpose()
    }
}

/// Row-major `rows × cols` view with row stride `rs` starting at `s[0]`.
#[inline]
pub(crate) fn view(s: &[f32], rows: usize, cols: usize, rs: usize) -> RowMajor<'_> {
    RowMajor {
        t: MatRef::from_column_major_slice_with_stride(s, cols, rows, rs),
    }
}

/// Mutable row-major view, as its column-major transpose.
#[inline]
pub(crate) fn view_mut(s: &mut [f32], rows: usize, cols: usize, rs: usize) -> MatMut<'_, f32> {
    MatMut::from_column_major_slice_with_stride_mut(s, cols, rows, rs)
}

/// How many threads the matmuls use: one (the default, on the calling thread), or two
/// on a private pool, each computing half of the output columns (every output element is
/// the same dot product either way, so both give the same bits; tested).
#[derive(Clone, Debug, Default)]
pub(crate) struct Threads(Option<Arc<rayon::ThreadPool>>);

/// Output columns below which a matmul is not split.
const SPLIT_MIN_COLS: usize = 64;

impl Threads {
    /// One thread.
    pub(crate) const ONE: Threads = Threads(None);

    /// `threads` threads (`≤ 1` means one; more than two are capped at two). Falls back
    /// to one thread when the pool cannot be started.
    pub(crate) fn new(threads: usize) -> Self {
        if threads <= 1 {
            return Self::ONE;
        }
        Threads(
            rayon::ThreadPoolBuilder::new()
                .num_threads(2)
                .build()
                .ok()
                .map(Arc::new),
        )
    }

    /// Runs `a` and `b`: side by side on the pool's two threads when there is one, else
    /// `a` then `b` on the calling thread.
    pub(crate) fn join<RA: Send, RB: Send>(
        &self,
        a: impl FnOnce() -> RA + Send,
        b: impl FnOnce() -> RB + Send,
    ) -> (RA, RB) {
        match &self.0 {
            Some(pool) => pool.join(a, b),
            None => (a(), b()),
        }
    }

    /// Whether there are two threads.
    pub(crate) fn two(&self) -> bool {
        self.0.is_some()
    }
}

/// `C ← A B` (`add = false`) or `C ← C + A B` (`add = true`) for row-major `C`, computed
/// as `Cᵀ = Bᵀ Aᵀ` on column-major data.
#[inline]
pub(crate) fn gemm<'a, 'b>(
    dst_t: MatMut<'_, f32>,
    add: bool,
    a: impl AsT<'a>,
    b: impl AsT<'b>,
    par: &Threads,
) {
    let acc = if add { Accum::Add } else { Accum::Replace };
    let (bt, at) = (b.t(), a.t());
    if par.two() && dst_t.nrows() >= SPLIT_MIN_COLS {
        let h = dst_t.nrows() / 2;
        let (d0, d1) = dst_t.split_at_row_mut(h);
        let (b0, b1) = bt.split_at_row(h);
        par.join(
            || matmul(d0, acc, b0, at, 1.0f32, Par::Seq),
            || matmul(d1, acc, b1, at, 1.0f32, Par::Seq),
        );
    } else {
        matmul(dst_t, acc, bt, at, 1.0f32, Par::Seq);
    }
}

/// Defines `pub(crate) fn $name` twice from one body: compiled for AVX-512F (chosen at run
/// time when the CPU has it) and for the crate's baseline target. Only element-wise
/// loops use it: IEEE `+ − × ÷ √` round the same in every vector width (and nothing is
/// contracted into FMAs), so both versions give bit-identical results.
macro_rules! multiversion {
    ($(#[$m:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$m])*
        #[inline]
        pub(crate) fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                unsafe fn wide($($arg: $ty),*) $(-> $ret)? $body
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports AVX-512F, checked just above.
                    return unsafe { wide($($arg),*) };
                }
            }
            $body
        }
    };
}
pub(crate) use multiversion;

multiversion! {
    /// `y ← σ(y + b)` for every row of `y` (`rows × b.len()`, contiguous), `σ` = ReLU when
    /// `relu`, identity otherwise: bias and activation in one pass.
    fn bias_act(y: &mut [f32], b: &[f32], relu: bool) {
        if relu {
            for row in y.chunks_exact_mut(b.len()) {
                for (x, bi) in row.iter_mut().zip(b) {
                    *x = (*x + bi).max(0.0);
                }
            }
        } else {
            for row in y.chunks_exact_mut(b.len()) {
                for (x, bi) in row.iter_mut().zip(b) {
                    *x += bi;
                }
            }
        }
    }
}

multiversion! {
    /// `db ← db + Σ_rows dz`.
    fn add_col_sums(db: &mut [f32], dz: &[f32]) {
        for row in dz.chunks_exact(db.len()) {
            for (d, g) in db.iter_mut().zip(row) {
                *d += g;
            }
        }
    }
}

/// `db ← Σ_rows dz`.
#[inline]
pub(crate) fn col_sums(db: &mut [f32], dz: &[f32]) {
    db.fill(0.0);
    add_col_sums(db, dz);
}

multiversion! {
    /// ReLU backward on the post-activation `a`: `g ← g · 1[a > 0]`.
    fn relu_backward(g: &mut [f32], a: &[f32]) {
        // Branchless select: activation signs are random, so a branch mispredicts half
        // the time.
        for (gi, ai) in g.iter_mut().zip(a) {
            *gi = if *ai > 0.0 { *gi } else { 0.0 };
        }
    }
}

multiversion! {
    /// Whether every value is finite (one vectorised pass, no early exit inside a block).
    fn all_finite(v: &[f32]) -> bool {
        v.chunks(1024)
            .all(|c| c.iter().fold(true, |ok, x| ok & x.is_finite()))
    }
}

multiversion! {
    /// `x ← x + τ (y − x)`.
    fn polyak(x: &mut [f32], y: &[f32], tau: f32) {
        for (x, y) in x.iter_mut().zip(y) {
            *x += tau * (y - *x);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gemm_row_major_small() {
        let (m, k, n) = (4usize, 5usize, 130usize);
        let a: Vec<f32> = (0..m * k).map(|x| x as f32 * 0.1).collect();
        let b: Vec<f32> = (0..k * n).map(|x| (x % 7) as f32 * 0.2).collect();
        for threads in [1, 2] {
            let par = Threads::new(threads);
            let mut c = vec![0.0f32; m * n];
            gemm(
                view_mut(&mut c, m, n, n),
                false,
                view(&a, m, k, k),
                view(&b, k, n, n),
                &par,
            );
            for i in 0..m {
                for j in 0..n {
                    let r: f32 = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
                    assert!((c[i * n + j] - r).abs() < 1e-4);
                }
            }
        }
    }
}
