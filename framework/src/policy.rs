//! Base policies: deterministic maps `π_b : (s, c, A_t) ↦ a_b`, from the observation `s`,
//! the environment's context `c` and the step's action bounds `A_t`.

use crate::env::Environment;
use crate::space::BoxSpace;
use std::any::{type_name, Any};
use std::convert::Infallible;

/// What a base policy sees at one step: the observation, the environment's
/// [context](crate::Environment::context) and the step's
/// [action bounds](crate::Environment::action_bounds).
///
/// A base that is a function of this input (and nothing else) gives the same action
/// online, offline and on a second environment.
///
/// ```
/// use rdrl::{BaseInput, BasePolicy, BoxSpace, ConstantBase};
/// let space = BoxSpace::symmetric(2, 1.0)?;
/// let mut base = ConstantBase::center(&space);
/// let mut a = [9.0f32; 2];
/// base.base_action(&BaseInput::new(&[0.3, 0.1], &space), &mut a)?;
/// assert_eq!(a, [0.0, 0.0]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Copy)]
pub struct BaseInput<'a> {
    /// The observation `s`.
    pub obs: &'a [f32],
    /// The environment's context `c` (`()` when it publishes none).
    pub context: &'a dyn Any,
    /// The bounds `A_t` of this step.
    pub bounds: &'a BoxSpace,
}

impl std::fmt::Debug for BaseInput<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BaseInput")
            .field("obs", &self.obs)
            .field("bounds", &self.bounds)
            .finish_non_exhaustive()
    }
}

impl<'a> BaseInput<'a> {
    /// An input without context (`()`), e.g. for a base that reads only the observation.
    pub fn new(obs: &'a [f32], bounds: &'a BoxSpace) -> Self {
        Self {
            obs,
            context: &(),
            bounds,
        }
    }

    /// The input an environment publishes for its current state, with observation `obs`.
    pub fn from_env<E: Environment + ?Sized>(env: &'a E, obs: &'a [f32]) -> Self {
        Self {
            obs,
            context: env.context(),
            bounds: env.action_bounds(),
        }
    }

    /// The same input with another observation.
    pub fn with_obs(self, obs: &'a [f32]) -> Self {
        Self { obs, ..self }
    }

    /// The context as a `T`, or an error naming the type expected.
    pub fn context<T: Any>(&self) -> Result<&'a T, ContextError> {
        self.context
            .downcast_ref::<T>()
            .ok_or(ContextError(type_name::<T>()))
    }
}

/// The environment's context is not of the type the base policy reads.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the base policy needs a context of type `{0}`, and the environment publishes another (is the base on the environment it was built for?)")]
pub struct ContextError(pub &'static str);

/// A deterministic policy `a_b = π_b(s, c, A_t)`, the base a residual stage learns on top of.
///
/// It may be expensive (an OPF solve): the training loop calls it once per environment
/// step and hands the result to the actor and the critics.
pub trait BasePolicy {
    /// The policy's own error type.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Action dimension `m`.
    fn action_dim(&self) -> usize;

    /// Writes `π_b(input)` into `out` (length `m`).
    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), Self::Error>;
}

impl<P: BasePolicy + ?Sized> BasePolicy for &mut P {
    type Error = P::Error;
    fn action_dim(&self) -> usize {
        (**self).action_dim()
    }
    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), Self::Error> {
        (**self).base_action(input, out)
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
    fn base_action(&mut self, _: &BaseInput<'_>, out: &mut [f32]) -> Result<(), Self::Error> {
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

/// A base policy from a closure `f(s, out)` of the observation that cannot fail (a
/// hand-written controller: droop, PD, a rule).
///
/// ```
/// use rdrl::{BaseInput, BasePolicy, BoxSpace, FnBase};
/// // A PD law on (angle, velocity): u = −k_p θ − k_d ω.
/// let mut pd = FnBase::new(1, |s: &[f32], u: &mut [f32]| u[0] = -2.0 * s[0] - 0.5 * s[1]);
/// let space = BoxSpace::symmetric(1, 2.0)?;
/// let mut u = [0.0f32];
/// pd.base_action(&BaseInput::new(&[0.5, -1.0], &space), &mut u)?;
/// assert_eq!(u, [-0.5]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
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
    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), Self::Error> {
        (self.f)(input.obs, out);
        Ok(())
    }
}

/// A base that falls back to a second one when the first fails (an OPF that does not
/// converge, a forecast that is missing), counting the failures, instead of aborting a
/// run: `π_b = primary`, or `fallback` on the steps where `primary` returns an error or a
/// non-finite action.
///
/// ```
/// use rdrl::{BaseInput, BasePolicy, BoxSpace, ConstantBase, FnBase, WithFallback};
/// # #[derive(Debug, thiserror::Error)] #[error("no forecast")] struct NoForecast;
/// # struct Flaky;
/// # impl BasePolicy for Flaky {
/// #     type Error = NoForecast;
/// #     fn action_dim(&self) -> usize { 1 }
/// #     fn base_action(&mut self, i: &BaseInput<'_>, out: &mut [f32]) -> Result<(), NoForecast> {
/// #         if i.obs[0] < 0.0 { Err(NoForecast) } else { out[0] = 1.0; Ok(()) }
/// #     }
/// # }
/// let space = BoxSpace::symmetric(1, 1.0)?;
/// let mut base = WithFallback::new(Flaky, ConstantBase::center(&space))?;
/// let mut a = [0.0f32];
/// base.base_action(&BaseInput::new(&[-1.0], &space), &mut a)?;
/// assert_eq!((a[0], base.failures()), (0.0, 1));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct WithFallback<P, F> {
    primary: P,
    fallback: F,
    failures: u64,
    last_error: Option<String>,
}

impl<P: BasePolicy, F: BasePolicy> WithFallback<P, F> {
    /// `primary`, or `fallback` where `primary` fails; both must act in the same dimension.
    pub fn new(primary: P, fallback: F) -> Result<Self, BaseDimError> {
        if primary.action_dim() != fallback.action_dim() {
            return Err(BaseDimError {
                expected: primary.action_dim(),
                got: fallback.action_dim(),
            });
        }
        Ok(Self {
            primary,
            fallback,
            failures: 0,
            last_error: None,
        })
    }

    /// Steps on which the primary failed so far.
    pub fn failures(&self) -> u64 {
        self.failures
    }

    /// The primary's last error message, if it ever failed.
    pub fn last_error(&self) -> Option<&str> {
        self.last_error.as_deref()
    }

    /// The primary base.
    pub fn primary(&self) -> &P {
        &self.primary
    }
}

impl<P: BasePolicy, F: BasePolicy> BasePolicy for WithFallback<P, F> {
    type Error = F::Error;
    fn action_dim(&self) -> usize {
        self.primary.action_dim()
    }
    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), F::Error> {
        match self.primary.base_action(input, out) {
            Ok(()) if out.iter().all(|x| x.is_finite()) => Ok(()),
            outcome => {
                self.failures += 1;
                self.last_error = Some(match outcome {
                    Err(e) => e.to_string(),
                    Ok(()) => "non-finite base action".into(),
                });
                self.fallback.base_action(input, out)
            }
        }
    }
}
