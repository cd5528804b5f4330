//! An ensemble whose parameters are runtime-shaped dfdx tensors, run as one custom
//! operation on dfdx's gradient tape.

use super::{all_finite, Mat, MlpShape, MlpWeights, NnError};
use dfdx::prelude::*;
use std::ops::Range;
use std::sync::Arc;

/// Which gradients a traced forward pass records.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GradMode {
    /// Gradients for the parameters (and none for the input): a critic or actor step.
    Params,
    /// Gradients for input columns `cols` only, parameters frozen: the actor step
    /// differentiating `Q(s, a_b, u)` with respect to `u`.
    Input(Range<usize>),
}

/// An MLP ensemble trained with dfdx autodiff.
///
/// The dfdx tensors `params` (`[W_0, b_0, W_1, b_1, …]`, flat) are the parameters the
/// gradients and the Adam moments are keyed by; `weights` mirrors them as plain data for
/// the faer kernels and for tape-free inference and is refreshed by [`Self::sync`].
#[derive(Debug, Clone)]
pub struct TrainableMlp {
    weights: Arc<MlpWeights>,
    params: Vec<Tensor<(usize,), f32, Cpu>>,
    dev: Cpu,
}

impl TrainableMlp {
    /// Wraps initial weights.
    pub fn new(weights: MlpWeights, dev: &Cpu) -> Result<Self, NnError> {
        let mut params = Vec::new();
        for (w, b) in weights.w.iter().zip(&weights.b) {
            params.push(dev.try_tensor_from_vec(w.clone(), (w.len(),))?);
            params.push(dev.try_tensor_from_vec(b.clone(), (b.len(),))?);
        }
        Ok(Self {
            weights: Arc::new(weights),
            params,
            dev: dev.clone(),
        })
    }

    /// The current weights as plain data.
    pub fn weights(&self) -> &MlpWeights {
        &self.weights
    }

    /// A shared handle to the current weights (cheap; copy-on-write at the next sync).
    pub fn weights_arc(&self) -> Arc<MlpWeights> {
        Arc::clone(&self.weights)
    }

    /// The shape.
    pub fn shape(&self) -> &MlpShape {
        self.weights.shape()
    }

    /// The parameter tensors, for the optimiser.
    pub fn params_mut(&mut self) -> &mut [Tensor<(usize,), f32, Cpu>] {
        &mut self.params
    }

    /// The parameter tensors.
    pub fn params(&self) -> &[Tensor<(usize,), f32, Cpu>] {
        &self.params
    }

    /// Copies the parameter tensors into the plain-data mirror (after an optimiser step).
    pub fn sync(&mut self) {
        let w = Arc::make_mut(&mut self.weights);
        for (k, p) in self.params.iter().enumerate() {
            let dst = if k % 2 == 0 {
                &mut w.w[k / 2]
            } else {
                &mut w.b[k / 2]
            };
            p.copy_into(dst);
        }
    }

    /// Replaces all parameters (e.g. loaded from a checkpoint); shapes must match.
    pub fn set_weights(&mut self, weights: MlpWeights) -> Result<(), NnError> {
        if weights.shape() != self.shape() {
            return Err(NnError::Shape("set_weights: shapes differ".into()));
        }
        for (k, p) in self.params.iter_mut().enumerate() {
            let src = if k % 2 == 0 {
                &weights.w[k / 2]
            } else {
                &weights.b[k / 2]
            };
            p.copy_from(src);
        }
        self.weights = Arc::new(weights);
        Ok(())
    }

    /// `y = f(x)` on dfdx's tape: `x` is `(batch, d)`, `y` is `(batch, N·o)`. With an
    /// owned tape the backward pass accumulates what `mode` asks for into the gradients.
    pub fn forward<T: Tape<f32, Cpu>>(&self, x: Mat<T>, mode: GradMode) -> Result<Mat<T>, NnError> {
        let (batch, d) = *x.shape();
        let shape = self.shape();
        if d != shape.input || batch == 0 {
            return Err(NnError::Dimension {
                what: "network input columns",
                expected: shape.input,
                got: d,
            });
        }
        if let GradMode::Input(c) = &mode {
            if c.start > c.end || c.end > d {
                return Err(NnError::Shape(format!(
                    "input gradient columns {c:?} outside 0..{d}"
                )));
            }
        }
        let (x, mut tape) = x.split_tape();
        let xin = x.as_vec();
        if !all_finite(&xin) {
            return Err(NnError::NonFinite("network input"));
        }
        let mut acts = self.weights.forward_acts(xin, batch);
        let out = acts.pop().unwrap_or_default();
        let y: Mat = self
            .dev
            .try_tensor_from_vec(out, (batch, shape.total_output()))?;
        if T::OWNS_TAPE {
            let weights = Arc::clone(&self.weights);
            let params = matches!(mode, GradMode::Params).then(|| self.params.clone());
            let y_id = y.clone();
            tape.add_backward_op(move |grads| {
                let dy = grads.get_or_alloc_mut(&y_id)?.to_vec();
                match (params, mode) {
                    (Some(params), _) => {
                        let mut on = |l: usize, a: &[f32], dz: &[f32]| -> Result<(), CpuError> {
                            let mut dw =
                                std::mem::take(&mut **grads.get_or_alloc_mut(&params[2 * l])?);
                            let mut db =
                                std::mem::take(&mut **grads.get_or_alloc_mut(&params[2 * l + 1])?);
                            weights.param_grads(l, a, dz, batch, &mut dw, &mut db);
                            **grads.get_or_alloc_mut(&params[2 * l])? = dw;
                            **grads.get_or_alloc_mut(&params[2 * l + 1])? = db;
                            Ok(())
                        };
                        weights.backward(&acts, batch, dy, Some(&mut on), false)?;
                    }
                    (None, GradMode::Input(cols)) => {
                        if let Some(dz0) =
                            weights.backward::<CpuError>(&acts, batch, dy, None, true)?
                        {
                            let dx = grads.get_or_alloc_mut(&x)?;
                            weights.input_grad(&dz0, batch, cols, dx);
                        }
                    }
                    (None, GradMode::Params) => {}
                }
                Ok(())
            });
        }
        Ok(y.put_tape(tape))
    }
}
