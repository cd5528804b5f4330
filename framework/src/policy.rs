//! Base policies: deterministic maps `π_b : s ↦ a_b ∈ [lo, hi]`.

use crate::space::BoxSpace;
use std::convert::Infallible;

/// A deterministic policy `a_b = π_b(s)`, the base a residual stage learns on top of.
///
/// It may be expensive (an OPF solve): the training loop calls it once per environment
/// step and hands the result to the actor and the critics.
pub trait BasePolicy {
    /// The policy's own error type.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Action dimension `m`.
    fn action_dim(&self) -> usize;

    /// Writes `π_b(obs)` into `out` (length `m`).
    fn base_action(&mut self, obs: &[f32], out: &mut [f32]) -> Result<(), Self::Error>;
}

impl<P: BasePolicy + ?Sized> BasePolicy for &mut P {
    type Error = P::Error;
    fn action_dim(&self) -> usize {
        (**self).action_dim()
    }
    fn base_action(&mut self, obs: &[f32], out: &mut [f32]) -> Result<(), Self::Error> {
        (**self).base_action(obs, out)
    }
}

/// Length mismatch between a policy's action dimension and the output buffer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("base action buffer has length {got}, policy dimension is {expected}")]
pub struct BaseDimError {
    /// `m`.
    pub expected: usize,
    /// Buffer length.
    pub got: usize,
}

/// The constant policy `π_b(s) = c`. With `c` the centre of the box and `λ = 1` a
/// residual stage is plain DRL over the whole box.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstantBase {
    action: Vec<f32>,
}

impl ConstantBase {
    /// `π_b(s) = action`.
    pub fn new(action: Vec<f32>) -> Self {
        Self { action }
    }

    /// `π_b(s) = (lo + hi) / 2`: the base that turns a residual stage into plain DRL.
    pub fn center(space: &BoxSpace) -> Self {
        Self::new(space.center())
    }
}

impl BasePolicy for ConstantBase {
    type Error = BaseDimError;
    fn action_dim(&self) -> usize {
        self.action.len()
    }
    fn base_action(&mut self, _obs: &[f32], out: &mut [f32]) -> Result<(), Self::Error> {
        if out.len() != self.action.len() {
            return Err(BaseDimError {
                expected: self.action.len(),
                got: out.len(),
            });
        }
        out.copy_from_slice(&self.action);
        Ok(())
    }
}

/// A base policy from a closure `f(s, out)` that cannot fail.
pub struct FnBase<F> {
    dim: usize,
    f: F,
}

impl<F: FnMut(&[f32], &mut [f32])> FnBase<F> {
    /// Wraps `f`, which writes an action of length `dim`.
    pub fn new(dim: usize, f: F) -> Self {
        Self { dim, f }
    }
}

impl<F: FnMut(&[f32], &mut [f32])> BasePolicy for FnBase<F> {
    type Error = Infallible;
    fn action_dim(&self) -> usize {
        self.dim
    }
    fn base_action(&mut self, obs: &[f32], out: &mut [f32]) -> Result<(), Self::Error> {
        (self.f)(obs, out);
        Ok(())
    }
}
