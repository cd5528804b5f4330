//! LayerNorm without gain or bias (`MlpShape::layer_norm`): the forward pass fused with
//! the ReLU, and its backward pass.

use super::*;

/// What a LayerNorm layer keeps for its backward pass: `ŷ` (`batch × N·h`, before the
/// ReLU) and `1/√(var + ε)` per row and net (`batch × N`).
#[derive(Debug, Default, Clone)]
pub(super) struct LnTrace {
    pub(super) yhat: Vec<f32>,
    pub(super) inv_std: Vec<f32>,
}

/// `y ← ReLU(LN(y))` over every contiguous group of `h` values (one net's units of one
/// row), keeping `ŷ` and `1/√(var + ε)` in `trace` when given. Mean and variance are
/// summed in f64.
pub(super) fn layer_norm_relu(y: &mut [f32], h: usize, mut trace: Option<&mut LnTrace>) {
    if let Some(t) = trace.as_deref_mut() {
        t.yhat.resize(y.len(), 0.0);
        t.inv_std.resize(y.len() / h, 0.0);
    }
    for (g, z) in y.chunks_exact_mut(h).enumerate() {
        let mean = z.iter().map(|&v| f64::from(v)).sum::<f64>() / h as f64;
        let var = z
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / h as f64;
        let inv = (1.0 / (var + f64::from(LAYER_NORM_EPS)).sqrt()) as f32;
        let mean = mean as f32;
        for v in z.iter_mut() {
            *v = (*v - mean) * inv;
        }
        if let Some(t) = trace.as_deref_mut() {
            t.yhat[g * h..(g + 1) * h].copy_from_slice(z);
            t.inv_std[g] = inv;
        }
        for v in z.iter_mut() {
            *v = v.max(0.0);
        }
    }
}

/// LayerNorm backward in place: `g ← s (g − mean(g) − ŷ mean(g ⊙ ŷ))` per group of `h`
/// (`g = ∂L/∂ŷ` in, `∂L/∂z` out, `s = 1/√(var + ε)`).
pub(super) fn layer_norm_backward(g: &mut [f32], h: usize, t: &LnTrace) {
    for ((gr, yr), &s) in g
        .chunks_exact_mut(h)
        .zip(t.yhat.chunks_exact(h))
        .zip(&t.inv_std)
    {
        let n = h as f64;
        let mg = gr.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let mgy = gr
            .iter()
            .zip(yr)
            .map(|(&a, &b)| f64::from(a) * f64::from(b))
            .sum::<f64>()
            / n;
        let (mg, mgy) = (mg as f32, mgy as f32);
        for (v, y) in gr.iter_mut().zip(yr) {
            *v = s * (*v - mg - y * mgy);
        }
    }
}
