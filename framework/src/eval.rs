//! Evaluation of a policy over whole episodes, on an environment of its own.

use crate::env::Environment;
use crate::policy::{BaseInput, BasePolicy};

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
    /// The policy's action dimension is not the environment's.
    #[error("the policy acts in {got} dimensions, the environment in {expected}")]
    Dimension {
        /// The environment's `m`.
        expected: usize,
        /// The policy's.
        got: usize,
    },
}

/// How to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvalConfig {
    /// Episodes to run (≥ 1).
    pub episodes: usize,
    /// Steps after which an episode is cut if the environment has not ended it.
    pub max_steps: usize,
    /// `Some(seed)`: the first episode starts from `reset(Some(seed))`, so every
    /// evaluation with that seed sees the same episodes; `None`: continue the
    /// environment's own stream.
    pub seed: Option<u64>,
}

impl EvalConfig {
    /// `episodes` episodes of at most `max_steps` steps from `reset(Some(seed))`.
    pub fn new(episodes: usize, max_steps: usize, seed: u64) -> Self {
        Self {
            episodes,
            max_steps,
            seed: Some(seed),
        }
    }
}

/// Per-episode returns of an evaluation and their statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalReport {
    /// Weighted return `Σ_t Σ_k w_k r_{k,t}` of each episode.
    pub returns: Vec<f64>,
    /// Return `Σ_t r_{k,t}` per component of each episode (`[episode][k]`).
    pub component_returns: Vec<Vec<f64>>,
    /// Steps of each episode.
    pub lengths: Vec<usize>,
    /// Mean undiscounted return per component.
    pub mean_return: Vec<f64>,
    /// Mean weighted return.
    pub mean_total: f64,
    /// Standard deviation of the weighted returns over episodes (population, `1/N`, as
    /// stable-baselines3's `evaluate_policy` and rl-baselines3-zoo report it).
    pub std_total: f64,
}

impl EvalReport {
    /// Episodes run.
    pub fn episodes(&self) -> usize {
        self.returns.len()
    }
}

/// Runs `cfg.episodes` episodes of `policy` on `env` (a separate environment from the one
/// being trained on, so training is not disturbed), each until the environment ends it or
/// `cfg.max_steps` steps, with the policy's actions clipped to each step's bounds; then
/// `reset(None)` for the next episode.
///
/// ```
/// use rdrl::toy::QuadraticBandit;
/// use rdrl::{evaluate_policy, ConstantBase, Environment, EvalConfig};
/// let mut env = QuadraticBandit::standard(); // one-step episodes
/// let mut zero = ConstantBase::center(env.action_space());
/// let cfg = EvalConfig::new(8, 1, 42);
/// let report = evaluate_policy(&mut env, &mut zero, &cfg)?;
/// assert_eq!((report.episodes(), report.lengths[0]), (8, 1));
/// assert!(report.returns.iter().all(|&r| r < 0.0) && report.std_total > 0.0);
/// // The same seed gives the same episodes.
/// assert_eq!(evaluate_policy(&mut env, &mut zero, &cfg)?, report);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn evaluate_policy<E: Environment, P: BasePolicy>(
    env: &mut E,
    policy: &mut P,
    cfg: &EvalConfig,
) -> Result<EvalReport, EvalError> {
    if cfg.episodes == 0 || cfg.max_steps == 0 {
        return Err(EvalError::Empty);
    }
    let m = env.action_space().dim();
    if policy.action_dim() != m {
        return Err(EvalError::Dimension {
            expected: m,
            got: policy.action_dim(),
        });
    }
    let env_err = |e: E::Error| EvalError::Env(Box::new(e));
    let spec = env.reward_spec().clone();
    let mut action = vec![0.0f32; m];
    let mut returns = Vec::with_capacity(cfg.episodes);
    let mut component_returns = Vec::with_capacity(cfg.episodes);
    let mut lengths = Vec::with_capacity(cfg.episodes);
    for ep in 0..cfg.episodes {
        let mut obs = env
            .reset(if ep == 0 { cfg.seed } else { None })
            .map_err(env_err)?;
        let mut sums = vec![0.0; spec.len()];
        let mut len = 0;
        while len < cfg.max_steps {
            policy
                .base_action(&BaseInput::from_env(&*env, &obs), &mut action)
                .map_err(|e| EvalError::Policy(Box::new(e)))?;
            env.action_bounds()
                .clip(&mut action)
                .map_err(|e| EvalError::Policy(Box::new(e)))?;
            let st = env.step(&action).map_err(env_err)?;
            for (s, r) in sums.iter_mut().zip(&st.reward) {
                *s += r;
            }
            len += 1;
            obs = st.obs;
            if st.status.is_done() {
                break;
            }
        }
        returns.push(
            spec.weighted(&sums)
                .map_err(|e| EvalError::Env(Box::new(e)))?,
        );
        component_returns.push(sums);
        lengths.push(len);
    }
    let n = cfg.episodes as f64;
    let mean_return = (0..spec.len())
        .map(|k| component_returns.iter().map(|r| r[k]).sum::<f64>() / n)
        .collect();
    let mean_total = returns.iter().sum::<f64>() / n;
    let std_total = (returns
        .iter()
        .map(|r| (r - mean_total).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    Ok(EvalReport {
        returns,
        component_returns,
        lengths,
        mean_return,
        mean_total,
        std_total,
    })
}
