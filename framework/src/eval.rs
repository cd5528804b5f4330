//! Deterministic evaluation of a policy over whole episodes.

use crate::env::Environment;
use crate::policy::BasePolicy;

/// Errors of [`evaluate_policy`].
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The environment failed.
    #[error("environment: {0}")]
    Env(Box<dyn std::error::Error + Send + Sync>),
    /// The policy failed.
    #[error("policy: {0}")]
    Policy(Box<dyn std::error::Error + Send + Sync>),
    /// Zero episodes or steps requested.
    #[error("evaluation needs at least one episode and one step")]
    Empty,
}

/// Mean episode returns `Σ_t r_{k,t}` per component and weighted.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalReport {
    /// Episodes run.
    pub episodes: usize,
    /// Mean undiscounted return per component.
    pub mean_return: Vec<f64>,
    /// Mean of `Σ_t Σ_k w_k r_{k,t}`.
    pub mean_total: f64,
}

/// Runs `episodes` episodes (at most `max_steps` steps each) of `policy` from
/// `env.reset(Some(seed))`, then `reset(None)`, and averages the returns.
pub fn evaluate_policy<E: Environment, P: BasePolicy>(
    env: &mut E,
    policy: &mut P,
    episodes: usize,
    max_steps: usize,
    seed: u64,
) -> Result<EvalReport, EvalError> {
    if episodes == 0 || max_steps == 0 {
        return Err(EvalError::Empty);
    }
    let spec = env.reward_spec().clone();
    let mut sums = vec![0.0; spec.len()];
    let mut action = vec![0.0f32; env.action_space().dim()];
    let space = env.action_space().clone();
    for ep in 0..episodes {
        let mut obs = env
            .reset(if ep == 0 { Some(seed) } else { None })
            .map_err(|e| EvalError::Env(Box::new(e)))?;
        for _ in 0..max_steps {
            policy
                .base_action(&obs, &mut action)
                .map_err(|e| EvalError::Policy(Box::new(e)))?;
            space
                .clip(&mut action)
                .map_err(|e| EvalError::Policy(Box::new(e)))?;
            let st = env.step(&action).map_err(|e| EvalError::Env(Box::new(e)))?;
            for (s, r) in sums.iter_mut().zip(&st.reward) {
                *s += r;
            }
            obs = st.obs;
            if st.status.is_done() {
                break;
            }
        }
    }
    let mean_return: Vec<f64> = sums.iter().map(|s| s / episodes as f64).collect();
    let mean_total = spec
        .weighted(&mean_return)
        .map_err(|e| EvalError::Env(Box::new(e)))?;
    Ok(EvalReport {
        episodes,
        mean_return,
        mean_total,
    })
}
