//! Adam on a contiguous parameter slab, with dfdx's Adam kernel's element formula.

use super::kernels::multiversion;
use super::NnError;

/// Adam (`β = (0.9, 0.999)`, `ε = 1e-8`, no weight decay) with learning rate `lr`:
/// `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`, `θ ← θ − lr · m̂ / (√v̂ + ε)`.
///
/// The moments are two slabs laid out like the parameters, so one step is one pass over
/// parameters, gradients and moments. Every element is computed with exactly the
/// expression of dfdx 0.13's CPU kernel ([`dfdx::tensor_ops::AdamConfig::try_update`]), so
/// the results are bit-identical to it (checked in this module's tests).
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    lr: f64,
    t: i32,
    m1: Vec<f32>,
    m2: Vec<f32>,
}

/// `(β₁, β₂, ε)` as dfdx's `AdamConfig::default()`.
const BETAS: [f64; 2] = [0.9, 0.999];
const EPS: f64 = 1e-8;

impl Adam {
    /// A fresh optimiser with learning rate `lr` for `len` parameters.
    pub fn new(lr: f64, len: usize) -> Self {
        Self {
            lr,
            t: 0,
            m1: vec![0.0; len],
            m2: vec![0.0; len],
        }
    }

    /// Number of steps taken.
    pub fn steps(&self) -> i32 {
        self.t
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.m1.len()
    }

    /// Whether it has no parameters.
    pub fn is_empty(&self) -> bool {
        self.m1.is_empty()
    }

    /// First and second moments.
    pub fn moments(&self) -> (&[f32], &[f32]) {
        (&self.m1, &self.m2)
    }

    /// Restores a state (step count and moments, each of [`Self::len`] values).
    pub fn set_state(&mut self, t: i32, m1: Vec<f32>, m2: Vec<f32>) -> Result<(), NnError> {
        if m1.len() != self.len() || m2.len() != self.len() || t < 0 {
            return Err(NnError::Shape("adam state does not match".into()));
        }
        self.t = t;
        self.m1 = m1;
        self.m2 = m2;
        Ok(())
    }

    /// One step `params ← params − lr · m̂ / (√v̂ + ε)`; the caller has checked that
    /// `grads` is finite.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) -> Result<(), NnError> {
        if params.len() != self.len() || grads.len() != self.len() {
            return Err(NnError::Dimension {
                what: "adam parameters",
                expected: self.len(),
                got: params.len().min(grads.len()),
            });
        }
        self.t += 1;
        let b1 = BETAS[0] as f32;
        let b2 = BETAS[1] as f32;
        let eps = EPS as f32;
        let lr = self.lr as f32;
        let c1 = (1.0 - b1.powi(self.t)).recip();
        let c2 = (1.0 - b2.powi(self.t)).recip();
        adam_kernel(
            params,
            grads,
            &mut self.m1,
            &mut self.m2,
            [b1, b2, c1, c2, lr, eps],
        );
        Ok(())
    }
}

multiversion! {
    /// The element update, in the order of dfdx's kernel.
    fn adam_kernel(
        params: &mut [f32],
        grads: &[f32],
        m1: &mut [f32],
        m2: &mut [f32],
        k: [f32; 6],
    ) {
        let [b1, b2, c1, c2, lr, eps] = k;
        for ((p, g), (m, v)) in params
            .iter_mut()
            .zip(grads)
            .zip(m1.iter_mut().zip(m2.iter_mut()))
        {
            let g = *g;
            *m = *m * b1 + g * (1.0 - b1);
            *v = *v * b2 + g.powi(2) * (1.0 - b2);
            let m_hat = *m * c1;
            let v_hat = *v * c2;
            *p -= lr * m_hat / (v_hat.sqrt() + eps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dfdx::prelude::*;
    use dfdx::tensor_ops::AdamConfig;

    #[test]
    fn slab_adam_is_bit_identical_to_dfdx_kernel() {
        let dev = Cpu::default();
        let n = 257;
        let mut p: Vec<f32> = (0..n)
            .map(|i| ((i * 37) % 101) as f32 * 0.01 - 0.5)
            .collect();
        let mut pt: Tensor<(usize,), f32, Cpu> = dev.tensor_from_vec(p.clone(), (n,));
        let cfg = AdamConfig {
            lr: 3e-4,
            ..Default::default()
        };
        let mut opt = Adam::new(3e-4, n);
        let mut m1 = Gradients::<f32, Cpu>::leaky();
        let mut m2 = Gradients::<f32, Cpu>::leaky();
        for t in 1..=5 {
            let g: Vec<f32> = (0..n)
                .map(|i| (((i * 13 + t * 7) % 29) as f32 - 14.0) * 1e-2)
                .collect();
            let mut gg = Gradients::<f32, Cpu>::leaky();
            gg.get_or_alloc_mut(&pt).unwrap().copy_from_slice(&g);
            let gv = gg.get_or_alloc_mut(&pt).unwrap();
            let a = m1.get_or_alloc_mut(&pt).unwrap();
            let b = m2.get_or_alloc_mut(&pt).unwrap();
            cfg.try_update(t as i32, &mut pt, a, b, gv).unwrap();
            opt.step(&mut p, &g).unwrap();
        }
        let want = pt.as_vec();
        assert_eq!(p.len(), want.len());
        for (a, b) in p.iter().zip(&want) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }
}
