//! Plain-data ensemble weights and their tape-free forward and backward passes.

use super::kernels::{
    add_col_sums, bias_act, col_sums, gemm, relu_backward, view, view_mut, Threads,
};
use super::NnError;
use crate::checkpoint::{Checkpoint, CheckpointError};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::ops::Range;

mod layer_norm;

use layer_norm::{layer_norm_backward, layer_norm_relu, LnTrace};

/// Callback `(layer, layer input, pre-activation gradient)` of the backward pass.
pub(crate) type LayerGradFn<'a, E> = dyn FnMut(usize, &[f32], &[f32]) -> Result<(), E> + 'a;

/// `ε` of [`MlpShape::layer_norm`] (PyTorch's default).
pub const LAYER_NORM_EPS: f32 = 1e-5;

/// Shape of an ensemble of `nets` MLPs `input → hidden[0] → … → output`, ReLU between
/// layers, linear output; with `layer_norm` every hidden layer is
/// `Linear → LayerNorm → ReLU`, LayerNorm without gain or bias:
/// `ŷ = (z − mean(z)) / √(var(z) + ε)` over each net's `h_l` units of a row.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MlpShape {
    /// Input width `d`.
    pub input: usize,
    /// Hidden widths.
    pub hidden: Vec<usize>,
    /// Output width per net.
    pub output: usize,
    /// Number of nets `N` sharing the input.
    pub nets: usize,
    /// LayerNorm after every hidden layer (see above). Absent in files written before it
    /// existed, where it means `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub layer_norm: bool,
}

impl MlpShape {
    /// Checks that every width and `nets` are positive.
    pub fn validate(&self) -> Result<(), NnError> {
        if self.input == 0 || self.output == 0 || self.nets == 0 || self.hidden.contains(&0) {
            return Err(NnError::Shape(format!("{self:?}")));
        }
        Ok(())
    }

    /// Layer widths `[d, h_1, …, h_L, o]`.
    pub fn dims(&self) -> Vec<usize> {
        let mut d = Vec::with_capacity(self.hidden.len() + 2);
        d.push(self.input);
        d.extend_from_slice(&self.hidden);
        d.push(self.output);
        d
    }

    /// Number of affine layers.
    pub fn layers(&self) -> usize {
        self.hidden.len() + 1
    }

    /// Total output width `N · o`.
    pub fn total_output(&self) -> usize {
        self.nets * self.output
    }

    /// Multiply-accumulates of one forward pass for one input row.
    pub fn macs_per_row(&self) -> usize {
        let d = self.dims();
        self.nets * d.windows(2).map(|w| w[0] * w[1]).sum::<usize>()
    }

    /// Offsets of `[W_0, b_0, W_1, b_1, …]` in the parameter slab, plus its total length.
    fn offsets(&self) -> Vec<usize> {
        let dims = self.dims();
        let n = self.nets;
        let mut offs = Vec::with_capacity(2 * self.layers() + 1);
        let mut at = 0;
        for l in 0..self.layers() {
            offs.push(at);
            at += n * dims[l] * dims[l + 1];
            offs.push(at);
            at += n * dims[l + 1];
        }
        offs.push(at);
        offs
    }
}

/// Weights of an ensemble, one contiguous slab `[W_0, b_0, W_1, b_1, …]` (so an optimiser,
/// a Polyak average or a finiteness check is one pass). Layer 0 is one `[d, N·h_1]`
/// row-major matrix (one matmul for all nets); layer `l ≥ 1` is `N` row-major blocks
/// `[h_l, h_{l+1}]`. Biases are `[N · width]`. Row-major `[in, out]` means `y = x W + b`.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpWeights {
    shape: MlpShape,
    offs: Vec<usize>,
    pub(crate) data: Vec<f32>,
}

impl MlpWeights {
    /// PyTorch's default initialisation, `W, b ~ U(−1/√fan_in, 1/√fan_in)`; when
    /// `last_layer_bound = Some(ε)` the output layer is drawn from `U(−ε, ε)` instead
    /// (the residual actor's `ε = 1e-3`, so a new stage starts at its base).
    pub fn init(
        shape: MlpShape,
        last_layer_bound: Option<f32>,
        rng: &mut (impl Rng + ?Sized),
    ) -> Result<Self, NnError> {
        shape.validate()?;
        let dims = shape.dims();
        let layers = shape.layers();
        let offs = shape.offsets();
        let mut data = Vec::with_capacity(offs[2 * layers]);
        for l in 0..layers {
            let bound = match last_layer_bound {
                Some(e) if l + 1 == layers => e,
                _ => 1.0 / (dims[l] as f32).sqrt(),
            };
            let len = offs[2 * l + 2] - offs[2 * l];
            data.extend((0..len).map(|_| rng.gen_range(-bound..=bound)));
        }
        Ok(Self { shape, offs, data })
    }

    /// The shape.
    pub fn shape(&self) -> &MlpShape {
        &self.shape
    }

    /// Number of scalar parameters.
    pub fn num_params(&self) -> usize {
        self.data.len()
    }

    /// All parameters, `[W_0, b_0, W_1, b_1, …]`.
    pub fn params(&self) -> &[f32] {
        &self.data
    }

    /// Layer `l`'s weight matrix.
    #[inline]
    pub(crate) fn w(&self, l: usize) -> &[f32] {
        &self.data[self.offs[2 * l]..self.offs[2 * l + 1]]
    }

    /// Layer `l`'s bias.
    #[inline]
    pub(crate) fn b(&self, l: usize) -> &[f32] {
        &self.data[self.offs[2 * l + 1]..self.offs[2 * l + 2]]
    }

    /// The slab range of layer `l`'s weight matrix and of its bias.
    #[inline]
    pub(crate) fn ranges(&self, l: usize) -> (Range<usize>, Range<usize>) {
        (
            self.offs[2 * l]..self.offs[2 * l + 1],
            self.offs[2 * l + 1]..self.offs[2 * l + 2],
        )
    }

    /// Whether every parameter is finite.
    pub fn is_finite(&self) -> bool {
        super::all_finite(&self.data)
    }

    /// Polyak averaging `θ ← (1 − τ) θ + τ θ_src` (`τ = 1` copies).
    pub fn polyak_from(&mut self, src: &MlpWeights, tau: f32) -> Result<(), NnError> {
        if src.shape != self.shape {
            return Err(NnError::Shape("polyak: shapes differ".into()));
        }
        super::kernels::polyak(&mut self.data, &src.data, tau);
        Ok(())
    }

    /// Computes layer `l` for `batch` rows: `out ← σ(inp W_l + b_l)` (bias and ReLU in
    /// one pass after the matmul); with LayerNorm on a hidden layer,
    /// `out ← σ(LN(inp W_l + b_l))`, keeping `ŷ` and `1/√(var + ε)` per row and net in
    /// `trace` when given (for the backward pass).
    fn layer_forward(
        &self,
        l: usize,
        inp: &[f32],
        batch: usize,
        out: &mut Vec<f32>,
        par: &Threads,
        trace: Option<&mut LnTrace>,
    ) {
        let dims = self.shape.dims();
        let n = self.shape.nets;
        let (i, o) = (dims[l], dims[l + 1]);
        // Every element is overwritten (`Replace`), so a reused buffer is not cleared.
        out.resize(batch * n * o, 0.0);
        let w = self.w(l);
        if l == 0 || n == 1 {
            gemm(
                view_mut(out, batch, n * o, n * o),
                false,
                view(inp, batch, i, i * if l == 0 { 1 } else { n }),
                view(w, i, n * o, n * o),
                par,
            );
        } else {
            for k in 0..n {
                gemm(
                    view_mut(&mut out[k * o..], batch, o, n * o),
                    false,
                    view(&inp[k * i..], batch, i, n * i),
                    view(&w[k * i * o..], i, o, o),
                    par,
                );
            }
        }
        let hidden = l + 1 < self.shape.layers();
        if hidden && self.shape.layer_norm {
            bias_act(out, self.b(l), false);
            layer_norm_relu(out, o, trace);
        } else {
            bias_act(out, self.b(l), hidden);
        }
    }

    /// Forward pass keeping every activation: `acts[0] = x`, `acts[l+1]` the output of
    /// layer `l`; the last entry is `y` (`batch × N·o`).
    pub(crate) fn forward_acts(&self, x: Vec<f32>, batch: usize) -> Vec<Vec<f32>> {
        let layers = self.shape.layers();
        let mut acts = Vec::with_capacity(layers + 1);
        acts.push(x);
        for l in 0..layers {
            let mut out = Vec::new();
            self.layer_forward(l, &acts[l], batch, &mut out, &Threads::ONE, None);
            acts.push(out);
        }
        acts
    }

    /// Inference: `y = f(x)` for `batch` rows of `x`, reusing `ws` (no tape).
    pub fn forward<'a>(
        &self,
        x: &[f32],
        batch: usize,
        ws: &'a mut Workspace,
    ) -> Result<&'a [f32], NnError> {
        self.check_input(x, batch)?;
        let layers = self.shape.layers();
        ws.bufs.resize_with(2, Vec::new);
        let (a, b) = ws.bufs.split_at_mut(1);
        let (a, b) = (&mut a[0], &mut b[0]);
        self.layer_forward(0, x, batch, a, &ws.par, None);
        for l in 1..layers {
            if l % 2 == 1 {
                self.layer_forward(l, a, batch, b, &ws.par, None);
            } else {
                self.layer_forward(l, b, batch, a, &ws.par, None);
            }
        }
        Ok(if layers % 2 == 1 {
            &ws.bufs[0]
        } else {
            &ws.bufs[1]
        })
    }

    fn check_input(&self, x: &[f32], batch: usize) -> Result<(), NnError> {
        if batch == 0 || x.len() != batch * self.shape.input {
            return Err(NnError::Dimension {
                what: "network input",
                expected: batch.max(1) * self.shape.input,
                got: x.len(),
            });
        }
        Ok(())
    }

    /// Training forward pass: `y = f(x)`, keeping every layer's output in `tr` for
    /// [`Self::backward_traced`] (buffers reused, nothing allocated once warm).
    pub fn forward_traced<'a>(
        &self,
        x: &[f32],
        batch: usize,
        tr: &'a mut TrainWorkspace,
    ) -> Result<&'a [f32], NnError> {
        self.check_input(x, batch)?;
        let layers = self.shape.layers();
        tr.batch = batch;
        tr.acts.resize_with(layers, Vec::new);
        tr.ln.resize_with(layers, LnTrace::default);
        for l in 0..layers {
            let (done, rest) = tr.acts.split_at_mut(l);
            let inp: &[f32] = if l == 0 { x } else { &done[l - 1] };
            self.layer_forward(l, inp, batch, &mut rest[0], &tr.par, Some(&mut tr.ln[l]));
        }
        Ok(&tr.acts[layers - 1])
    }

    /// Backward pass of the last [`Self::forward_traced`] on the same `x`, for
    /// `dy = ∂L/∂y` (`batch × N·o`). Writes (does not accumulate) the parameter gradients
    /// into `grads` (a slab laid out like [`Self::params`]) when given, and
    /// `∂L/∂x[:, cols]` (`batch × |cols|`) into `dx` when given. Weight gradients are
    /// matmuls on views of the stored activations, no transposed copies.
    pub fn backward_traced(
        &self,
        x: &[f32],
        tr: &mut TrainWorkspace,
        dy: &[f32],
        mut grads: Option<&mut [f32]>,
        dx: Option<(Range<usize>, &mut [f32])>,
    ) -> Result<(), NnError> {
        let batch = tr.batch;
        let layers = self.shape.layers();
        let dims = self.shape.dims();
        let n = self.shape.nets;
        if tr.acts.len() != layers || x.len() != batch * self.shape.input {
            return Err(NnError::Shape("backward without a matching forward".into()));
        }
        if dy.len() != batch * n * self.shape.output {
            return Err(NnError::Dimension {
                what: "output gradient",
                expected: batch * n * self.shape.output,
                got: dy.len(),
            });
        }
        if let Some(g) = grads.as_deref() {
            if g.len() != self.data.len() {
                return Err(NnError::Dimension {
                    what: "gradient slab",
                    expected: self.data.len(),
                    got: g.len(),
                });
            }
        }
        if let Some((cols, d)) = &dx {
            if cols.start > cols.end
                || cols.end > self.shape.input
                || d.len() != batch * (cols.end - cols.start)
            {
                return Err(NnError::Shape(format!(
                    "input gradient columns {cols:?} of 0..{}",
                    self.shape.input
                )));
            }
        }
        let TrainWorkspace {
            acts,
            dz,
            da,
            par,
            ln,
            ..
        } = tr;
        let par = &*par;
        dz.clear();
        dz.extend_from_slice(dy);
        for l in (0..layers).rev() {
            let a: &[f32] = if l == 0 { x } else { &acts[l - 1] };
            if let Some(g) = grads.as_deref_mut() {
                let (rw, rb) = self.ranges(l);
                let (gw, gb) = g[rw.start..rb.end].split_at_mut(rw.len());
                self.param_grads(l, a, dz, batch, gw, false, par);
                col_sums(gb, dz);
            }
            if l == 0 {
                break;
            }
            let (i, o) = (dims[l], dims[l + 1]);
            da.resize(batch * n * i, 0.0);
            let w = self.w(l);
            if n == 1 {
                gemm(
                    view_mut(da, batch, i, i),
                    false,
                    view(dz, batch, o, o),
                    view(w, i, o, o).transpose(),
                    par,
                );
            } else {
                for k in 0..n {
                    gemm(
                        view_mut(&mut da[k * i..], batch, i, n * i),
                        false,
                        view(&dz[k * o..], batch, o, n * o),
                        view(&w[k * i * o..], i, o, o).transpose(),
                        par,
                    );
                }
            }
            relu_backward(da, a);
            if self.shape.layer_norm {
                layer_norm_backward(da, i, &ln[l - 1]);
            }
            std::mem::swap(dz, da);
        }
        if let Some((cols, d)) = dx {
            let c = cols.end - cols.start;
            if c > 0 {
                let h = n * dims[1];
                gemm(
                    view_mut(d, batch, c, c),
                    false,
                    view(dz, batch, h, h),
                    view(&self.w(0)[cols.start * h..], c, h, h).transpose(),
                    par,
                );
            }
        }
        Ok(())
    }

    /// Backward pass for `dy = ∂L/∂y` on `acts` of [`Self::forward_acts`]. For every
    /// layer `l` (last first) calls `on_params(l, a_l, dz_l)` when given, with the layer
    /// input `a_l` and the gradient `dz_l` of its pre-activation; then `dz_0` is returned
    /// when `need_input` (so `∂L/∂x = dz_0 W_0ᵀ` can be formed by [`Self::input_grad`]).
    pub(crate) fn backward<E>(
        &self,
        acts: &[Vec<f32>],
        batch: usize,
        dy: Vec<f32>,
        mut on_params: Option<&mut LayerGradFn<'_, E>>,
        need_input: bool,
    ) -> Result<Option<Vec<f32>>, E> {
        let dims = self.shape.dims();
        let n = self.shape.nets;
        let mut dz = dy;
        for l in (0..self.shape.layers()).rev() {
            if let Some(f) = on_params.as_mut() {
                f(l, &acts[l], &dz)?;
            }
            if l == 0 {
                return Ok(need_input.then_some(dz));
            }
            let (i, o) = (dims[l], dims[l + 1]);
            let mut da = vec![0.0f32; batch * n * i];
            let w = self.w(l);
            for k in 0..n {
                gemm(
                    view_mut(&mut da[k * i..], batch, i, n * i),
                    false,
                    view(&dz[k * o..], batch, o, n * o),
                    view(&w[k * i * o..], i, o, o).transpose(),
                    &Threads::ONE,
                );
            }
            relu_backward(&mut da, &acts[l]);
            dz = da;
        }
        Ok(None)
    }

    /// Layer `l`'s weight gradient `dW_l (+)= a_lᵀ dz_l` (accumulated when `add`).
    #[allow(clippy::too_many_arguments)]
    fn param_grads(
        &self,
        l: usize,
        a: &[f32],
        dz: &[f32],
        batch: usize,
        dw: &mut [f32],
        add: bool,
        par: &Threads,
    ) {
        let dims = self.shape.dims();
        let n = self.shape.nets;
        let (i, o) = (dims[l], dims[l + 1]);
        if l == 0 || n == 1 {
            gemm(
                view_mut(dw, i, n * o, n * o),
                add,
                view(a, batch, i, if l == 0 { i } else { n * i }).transpose(),
                view(dz, batch, n * o, n * o),
                par,
            );
        } else {
            for k in 0..n {
                gemm(
                    view_mut(&mut dw[k * i * o..], i, o, o),
                    add,
                    view(&a[k * i..], batch, i, n * i).transpose(),
                    view(&dz[k * o..], batch, o, n * o),
                    par,
                );
            }
        }
    }

    /// Accumulates layer `l`'s parameter gradients: `dW_l += a_lᵀ dz_l`, `db_l += Σ dz_l`.
    pub(crate) fn accumulate_param_grads(
        &self,
        l: usize,
        a: &[f32],
        dz: &[f32],
        batch: usize,
        dw: &mut [f32],
        db: &mut [f32],
    ) {
        self.param_grads(l, a, dz, batch, dw, true, &Threads::ONE);
        add_col_sums(db, dz);
    }

    /// Accumulates `∂L/∂x[:, cols] += dz_0 W_0[cols, :]ᵀ` into `dx` (`batch × d`).
    pub(crate) fn input_grad(&self, dz0: &[f32], batch: usize, cols: Range<usize>, dx: &mut [f32]) {
        let d = self.shape.input;
        let h = self.shape.nets * self.shape.dims()[1];
        let c = cols.end - cols.start;
        if c == 0 {
            return;
        }
        gemm(
            view_mut(&mut dx[cols.start..], batch, c, d),
            true,
            view(dz0, batch, h, h),
            view(&self.w(0)[cols.start * h..], c, h, h).transpose(),
            &Threads::ONE,
        );
    }

    /// Stores the weights under `prefix.layer{l}.weight` / `.bias` with shapes
    /// `[d, N·h]` (layer 0) and `[N, in, out]` (later layers), plus the shape as metadata.
    pub fn to_checkpoint(
        &self,
        prefix: &str,
        ckpt: &mut Checkpoint,
    ) -> Result<(), CheckpointError> {
        self.slab_to_checkpoint(prefix, "", &self.data, ckpt);
        ckpt.set_meta(&format!("{prefix}.shape"), &self.shape)
    }

    /// Stores a slab laid out like these weights (weights, or an optimiser moment) as
    /// `prefix.layer{l}.weight{suffix}` / `.bias{suffix}`.
    pub(crate) fn slab_to_checkpoint(
        &self,
        prefix: &str,
        suffix: &str,
        slab: &[f32],
        ckpt: &mut Checkpoint,
    ) {
        let dims = self.shape.dims();
        let n = self.shape.nets;
        for l in 0..self.shape.layers() {
            let (i, o) = (dims[l], dims[l + 1]);
            let ws = if l == 0 {
                vec![i, n * o]
            } else {
                vec![n, i, o]
            };
            let (rw, rb) = self.ranges(l);
            ckpt.push(
                format!("{prefix}.layer{l}.weight{suffix}"),
                ws,
                slab[rw].to_vec(),
            );
            ckpt.push(
                format!("{prefix}.layer{l}.bias{suffix}"),
                vec![n * o],
                slab[rb].to_vec(),
            );
        }
    }

    /// Reads a slab written by [`Self::slab_to_checkpoint`] for this shape, checking
    /// lengths and finiteness.
    pub(crate) fn slab_from_checkpoint(
        shape: &MlpShape,
        prefix: &str,
        suffix: &str,
        ckpt: &Checkpoint,
    ) -> Result<Vec<f32>, CheckpointError> {
        let offs = shape.offsets();
        let mut data = Vec::with_capacity(offs[offs.len() - 1]);
        for l in 0..shape.layers() {
            for (name, len) in [
                (
                    format!("{prefix}.layer{l}.weight{suffix}"),
                    offs[2 * l + 1] - offs[2 * l],
                ),
                (
                    format!("{prefix}.layer{l}.bias{suffix}"),
                    offs[2 * l + 2] - offs[2 * l + 1],
                ),
            ] {
                let t = ckpt.tensor(&name, len)?;
                if !super::all_finite(&t.data) {
                    return Err(CheckpointError::Invalid {
                        name,
                        reason: "non-finite value".into(),
                    });
                }
                data.extend_from_slice(&t.data);
            }
        }
        Ok(data)
    }

    /// Reads weights written by [`Self::to_checkpoint`], checking shapes and finiteness.
    pub fn from_checkpoint(prefix: &str, ckpt: &Checkpoint) -> Result<Self, CheckpointError> {
        let shape: MlpShape = ckpt.meta(&format!("{prefix}.shape"))?;
        shape.validate().map_err(|e| CheckpointError::Invalid {
            name: format!("{prefix}.shape"),
            reason: e.to_string(),
        })?;
        let data = Self::slab_from_checkpoint(&shape, prefix, "", ckpt)?;
        let offs = shape.offsets();
        Ok(Self { shape, offs, data })
    }
}

/// Reusable buffers for [`MlpWeights::forward`].
#[derive(Debug, Default, Clone)]
pub struct Workspace {
    bufs: Vec<Vec<f32>>,
    par: Threads,
}

impl Workspace {
    /// A workspace whose matmuls use `threads` threads.
    pub fn with_threads(threads: usize) -> Self {
        Self {
            bufs: Vec::new(),
            par: Threads::new(threads),
        }
    }

    /// A workspace whose matmuls run on `par` (shared with its other users).
    pub(crate) fn sharing(par: &Threads) -> Self {
        Self {
            bufs: Vec::new(),
            par: par.clone(),
        }
    }
}

/// Activations of a training forward pass and the scratch of its backward pass, reused
/// from update to update (see [`MlpWeights::forward_traced`]).
#[derive(Debug, Default, Clone)]
pub struct TrainWorkspace {
    batch: usize,
    acts: Vec<Vec<f32>>,
    dz: Vec<f32>,
    da: Vec<f32>,
    ln: Vec<LnTrace>,
    par: Threads,
}

impl TrainWorkspace {
    /// A trace whose matmuls use `threads` threads.
    pub fn with_threads(threads: usize) -> Self {
        Self {
            par: Threads::new(threads),
            ..Default::default()
        }
    }
}

#[cfg(test)]
mod tests;
