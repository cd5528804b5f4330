//! Plain-data ensemble weights and their tape-free forward and backward passes.

use super::kernels::{add_bias, add_col_sums, gemm, relu, relu_backward, view, view_mut};
use super::NnError;
use crate::checkpoint::{Checkpoint, CheckpointError};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// Callback `(layer, layer input, pre-activation gradient)` of the backward pass.
pub(crate) type LayerGradFn<'a, E> = dyn FnMut(usize, &[f32], &[f32]) -> Result<(), E> + 'a;

/// Shape of an ensemble of `nets` MLPs `input → hidden[0] → … → output`, ReLU between
/// layers, linear output.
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
}

/// Weights of an ensemble. Layer 0 is stored as one `[d, N·h_1]` row-major matrix (one
/// matmul for all nets); layer `l ≥ 1` as `N` row-major blocks `[h_l, h_{l+1}]`. Biases
/// are `[N · width]`. Row-major `[in, out]` means `y = x W + b`.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpWeights {
    shape: MlpShape,
    pub(crate) w: Vec<Vec<f32>>,
    pub(crate) b: Vec<Vec<f32>>,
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
        let n = shape.nets;
        let layers = shape.layers();
        let mut w = Vec::with_capacity(layers);
        let mut b = Vec::with_capacity(layers);
        for l in 0..layers {
            let (i, o) = (dims[l], dims[l + 1]);
            let bound = match last_layer_bound {
                Some(e) if l + 1 == layers => e,
                _ => 1.0 / (i as f32).sqrt(),
            };
            let mut draw = |len: usize| -> Vec<f32> {
                (0..len).map(|_| rng.gen_range(-bound..=bound)).collect()
            };
            w.push(draw(n * i * o));
            b.push(draw(n * o));
        }
        Ok(Self { shape, w, b })
    }

    /// The shape.
    pub fn shape(&self) -> &MlpShape {
        &self.shape
    }

    /// Number of scalar parameters.
    pub fn num_params(&self) -> usize {
        self.w.iter().chain(&self.b).map(Vec::len).sum()
    }

    /// Whether every parameter is finite.
    pub fn is_finite(&self) -> bool {
        self.w.iter().chain(&self.b).all(|v| super::all_finite(v))
    }

    /// Polyak averaging `θ ← (1 − τ) θ + τ θ_src` (`τ = 1` copies).
    pub fn polyak_from(&mut self, src: &MlpWeights, tau: f32) -> Result<(), NnError> {
        if src.shape != self.shape {
            return Err(NnError::Shape("polyak: shapes differ".into()));
        }
        for (d, s) in self
            .w
            .iter_mut()
            .chain(self.b.iter_mut())
            .zip(src.w.iter().chain(&src.b))
        {
            for (x, y) in d.iter_mut().zip(s) {
                *x += tau * (y - *x);
            }
        }
        Ok(())
    }

    /// Computes layer `l` for `batch` rows: `out ← σ(inp W_l + b_l)`.
    fn layer_forward(&self, l: usize, inp: &[f32], batch: usize, out: &mut Vec<f32>) {
        let dims = self.shape.dims();
        let n = self.shape.nets;
        let (i, o) = (dims[l], dims[l + 1]);
        out.clear();
        out.resize(batch * n * o, 0.0);
        if l == 0 || n == 1 {
            gemm(
                view_mut(out, batch, n * o, n * o),
                false,
                view(inp, batch, i, i * if l == 0 { 1 } else { n }),
                view(&self.w[l], i, n * o, n * o),
            );
        } else {
            for k in 0..n {
                gemm(
                    view_mut(&mut out[k * o..], batch, o, n * o),
                    false,
                    view(&inp[k * i..], batch, i, n * i),
                    view(&self.w[l][k * i * o..], i, o, o),
                );
            }
        }
        add_bias(out, &self.b[l]);
        if l + 1 < self.shape.layers() {
            relu(out);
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
            self.layer_forward(l, &acts[l], batch, &mut out);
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
        if batch == 0 || x.len() != batch * self.shape.input {
            return Err(NnError::Dimension {
                what: "network input",
                expected: batch.max(1) * self.shape.input,
                got: x.len(),
            });
        }
        let layers = self.shape.layers();
        ws.bufs.resize_with(2, Vec::new);
        let (a, b) = ws.bufs.split_at_mut(1);
        let (a, b) = (&mut a[0], &mut b[0]);
        self.layer_forward(0, x, batch, a);
        for l in 1..layers {
            if l % 2 == 1 {
                self.layer_forward(l, a, batch, b);
            } else {
                self.layer_forward(l, b, batch, a);
            }
        }
        Ok(if layers % 2 == 1 {
            &ws.bufs[0]
        } else {
            &ws.bufs[1]
        })
    }

    /// Backward pass for `dy = ∂L/∂y`. For every layer `l` (last first) calls
    /// `on_params(l, a_l, dz_l)` when given, with the layer input `a_l` and the gradient
    /// `dz_l` of its pre-activation; then `dz_0` is returned when `need_input` (so
    /// `∂L/∂x = dz_0 W_0ᵀ` can be formed by [`Self::input_grad`]).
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
            if n == 1 {
                gemm(
                    view_mut(&mut da, batch, i, i),
                    false,
                    view(&dz, batch, o, o),
                    view(&self.w[l], i, o, o).transpose(),
                );
            } else {
                for k in 0..n {
                    gemm(
                        view_mut(&mut da[k * i..], batch, i, n * i),
                        false,
                        view(&dz[k * o..], batch, o, n * o),
                        view(&self.w[l][k * i * o..], i, o, o).transpose(),
                    );
                }
            }
            relu_backward(&mut da, &acts[l]);
            dz = da;
        }
        Ok(None)
    }

    /// Accumulates layer `l`'s parameter gradients: `dW_l += a_lᵀ dz_l`, `db_l += Σ dz_l`.
    pub(crate) fn param_grads(
        &self,
        l: usize,
        a: &[f32],
        dz: &[f32],
        batch: usize,
        dw: &mut [f32],
        db: &mut [f32],
    ) {
        let dims = self.shape.dims();
        let n = self.shape.nets;
        let (i, o) = (dims[l], dims[l + 1]);
        if l == 0 || n == 1 {
            gemm(
                view_mut(dw, i, n * o, n * o),
                true,
                view(a, batch, i, if l == 0 { i } else { n * i }).transpose(),
                view(dz, batch, n * o, n * o),
            );
        } else {
            for k in 0..n {
                gemm(
                    view_mut(&mut dw[k * i * o..], i, o, o),
                    true,
                    view(&a[k * i..], batch, i, n * i).transpose(),
                    view(&dz[k * o..], batch, o, n * o),
                );
            }
        }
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
            view(&self.w[0][cols.start * h..], c, h, h).transpose(),
        );
    }

    /// Stores the weights under `prefix.layer{l}.weight` / `.bias` with shapes
    /// `[d, N·h]` (layer 0) and `[N, in, out]` (later layers), plus the shape as metadata.
    pub fn to_checkpoint(
        &self,
        prefix: &str,
        ckpt: &mut Checkpoint,
    ) -> Result<(), CheckpointError> {
        let dims = self.shape.dims();
        let n = self.shape.nets;
        for l in 0..self.shape.layers() {
            let (i, o) = (dims[l], dims[l + 1]);
            let ws = if l == 0 {
                vec![i, n * o]
            } else {
                vec![n, i, o]
            };
            ckpt.push(format!("{prefix}.layer{l}.weight"), ws, self.w[l].clone());
            ckpt.push(
                format!("{prefix}.layer{l}.bias"),
                vec![n * o],
                self.b[l].clone(),
            );
        }
        ckpt.set_meta(&format!("{prefix}.shape"), &self.shape)
    }

    /// Reads weights written by [`Self::to_checkpoint`], checking shapes and finiteness.
    pub fn from_checkpoint(prefix: &str, ckpt: &Checkpoint) -> Result<Self, CheckpointError> {
        let shape: MlpShape = ckpt.meta(&format!("{prefix}.shape"))?;
        shape.validate().map_err(|e| CheckpointError::Invalid {
            name: format!("{prefix}.shape"),
            reason: e.to_string(),
        })?;
        let dims = shape.dims();
        let n = shape.nets;
        let mut w = Vec::new();
        let mut b = Vec::new();
        for l in 0..shape.layers() {
            let (i, o) = (dims[l], dims[l + 1]);
            for (name, len, dst) in [
                (format!("{prefix}.layer{l}.weight"), n * i * o, &mut w),
                (format!("{prefix}.layer{l}.bias"), n * o, &mut b),
            ] {
                let t = ckpt.tensor(&name, len)?;
                if !super::all_finite(&t.data) {
                    return Err(CheckpointError::Invalid {
                        name,
                        reason: "non-finite value".into(),
                    });
                }
                dst.push(t.data.clone());
            }
        }
        Ok(Self { shape, w, b })
    }
}

/// Reusable buffers for [`MlpWeights::forward`].
#[derive(Debug, Default, Clone)]
pub struct Workspace {
    bufs: Vec<Vec<f32>>,
}
