//! Adam on runtime-shaped parameters with dfdx's own kernel.

use super::{all_finite, NnError, TrainableMlp};
use dfdx::prelude::*;
use dfdx::tensor_ops::AdamConfig;

/// Adam (`β = (0.9, 0.999)`, `ε = 1e-8`, no weight decay) with learning rate `lr`:
/// `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`, `θ ← θ − lr · m̂ / (√v̂ + ε)`.
/// The moments live in two dfdx [`Gradients`] maps keyed by the parameter tensors, as in
/// dfdx's own `Adam`; the update is [`AdamConfig::try_update`].
#[derive(Debug)]
pub struct Adam {
    cfg: AdamConfig,
    t: i32,
    m1: Gradients<f32, Cpu>,
    m2: Gradients<f32, Cpu>,
}

impl Adam {
    /// A fresh optimiser with learning rate `lr`.
    pub fn new(lr: f64) -> Self {
        Self {
            cfg: AdamConfig {
                lr,
                ..Default::default()
            },
            t: 0,
            m1: Gradients::leaky(),
            m2: Gradients::leaky(),
        }
    }

    /// Number of steps taken.
    pub fn steps(&self) -> i32 {
        self.t
    }

    /// Checks that every gradient of `params` in `grads` is finite; allocates zeros for
    /// parameters the backward pass did not reach.
    pub fn check_grads(
        params: &[Tensor<(usize,), f32, Cpu>],
        grads: &mut Gradients<f32, Cpu>,
    ) -> Result<(), NnError> {
        for p in params {
            if !all_finite(grads.get_or_alloc_mut(p)?) {
                return Err(NnError::NonFinite("gradient"));
            }
        }
        Ok(())
    }

    /// One Adam step on raw parameter tensors (gradients must have been checked).
    pub fn step_tensors(
        &mut self,
        params: &mut [Tensor<(usize,), f32, Cpu>],
        grads: &mut Gradients<f32, Cpu>,
    ) -> Result<(), NnError> {
        Self::check_grads(params, grads)?;
        self.t += 1;
        for p in params.iter_mut() {
            let g = grads.get_or_alloc_mut(p)?;
            let m1 = self.m1.get_or_alloc_mut(p)?;
            let m2 = self.m2.get_or_alloc_mut(p)?;
            self.cfg.try_update(self.t, p, m1, m2, g)?;
        }
        Ok(())
    }

    /// One Adam step on a network, refusing non-finite gradients, then refreshes its
    /// plain-data mirror.
    pub fn step(
        &mut self,
        net: &mut TrainableMlp,
        grads: &mut Gradients<f32, Cpu>,
    ) -> Result<(), NnError> {
        self.step_tensors(net.params_mut(), grads)?;
        net.sync();
        Ok(())
    }
}
