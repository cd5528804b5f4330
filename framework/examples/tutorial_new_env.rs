//! Tutorial: plug a new environment and base policy into `rdrl` and train a residual
//! stage on top of the base (the book's "Tutorial: a new environment" chapter).

// ANCHOR: env
use rand::{rngs::StdRng, Rng, SeedableRng};
use rdrl::{BaseInput, BasePolicy, BoxSpace, Environment, EpisodeStatus, RewardSpec, Step};

/// One-step heating task: choose heater power `p ∈ [0, 2]` for outside temperature
/// `t_out`; room temperature `t = t_out + 8 p`; rewards `comfort = −(t − 21)²/10` and
/// `energy = −p`, weighted 1 and 0.5.
struct Heating {
    space: BoxSpace,
    spec: RewardSpec,
    rng: StdRng,
    t_out: f32,
}

impl Heating {
    fn new() -> Result<Self, rdrl::SpaceError> {
        let spec = RewardSpec::new([("comfort", 1.0), ("energy", 0.5)]).expect("valid weights");
        Ok(Self {
            space: BoxSpace::new(vec![0.0], vec![2.0])?,
            spec,
            rng: StdRng::seed_from_u64(0),
            t_out: 0.0,
        })
    }
    fn rewards(&self, a: &[f32]) -> Vec<f64> {
        let t = self.t_out + 8.0 * a[0];
        vec![-f64::from((t - 21.0).powi(2)) / 10.0, -f64::from(a[0])]
    }
}

impl Environment for Heating {
    type Error = std::convert::Infallible;
    fn observation_dim(&self) -> usize {
        1
    }
    fn action_space(&self) -> &BoxSpace {
        &self.space
    }
    fn reward_spec(&self) -> &RewardSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, Self::Error> {
        if let Some(s) = seed {
            self.rng = StdRng::seed_from_u64(s);
        }
        self.t_out = self.rng.gen_range(5.0..15.0);
        Ok(vec![self.t_out / 10.0])
    }
    fn step(&mut self, a: &[f32]) -> Result<Step, Self::Error> {
        Ok(Step {
            obs: vec![self.t_out / 10.0],
            reward: self.rewards(a),
            status: EpisodeStatus::Terminated,
        })
    }
    fn evaluate(&mut self, a: &[f32]) -> Result<Option<Vec<f64>>, Self::Error> {
        Ok(Some(self.rewards(a)))
    }
}

/// Base policy from a slightly wrong model (heater gain 10 instead of 8).
struct RuleOfThumb;

impl BasePolicy for RuleOfThumb {
    type Error = std::convert::Infallible;
    fn action_dim(&self) -> usize {
        1
    }
    fn base_action(&mut self, input: &BaseInput<'_>, out: &mut [f32]) -> Result<(), Self::Error> {
        out[0] = ((21.0 - 10.0 * input.obs[0]) / 10.0).clamp(0.0, 2.0);
        Ok(())
    }
}
// ANCHOR_END: env

// ANCHOR: train
fn main() -> anyhow::Result<()> {
    let mut env = Heating::new()?;
    let map = rdrl::ResidualMap::new(env.action_space().clone(), 0.3)?; // δ = 0.3 · (2 − 0)/2
                                                                        // A one-step task (every step is Terminated): no future to discount, γ = 0.
    let cfg = rdrl::SacConfig {
        actor_hidden: vec![64, 64],
        critic_hidden: vec![64, 64],
        lr_actor: 1e-3,
        lr_critic: 1e-3,
        lr_alpha: 1e-3,
        init_alpha: 0.05,
        gamma: 0.0,
        ..Default::default()
    };
    let mut sac = rdrl::Sac::for_env(&env, cfg)?;
    let train = rdrl::TrainConfig {
        total_steps: 2000,
        learning_starts: 256,
        batch_size: 64,
        test_every: 1, // the deterministic action's reward on every state, via `evaluate`
        ..Default::default()
    };
    let mut metrics = rdrl::MemoryMetrics::default();
    rdrl::train(
        &mut env,
        &mut RuleOfThumb,
        &mut sac,
        &map,
        &train,
        &mut metrics,
    )?;
    let first = metrics.mean_test_total(0, 200).unwrap_or(f64::NAN);
    let last = metrics.mean_test_total(1800, 2000).unwrap_or(f64::NAN);
    println!("test reward: base policy {first:.4}, residual stage {last:.4}");
    let stage = rdrl::Learner::policy(&sac, RuleOfThumb, map)?;
    stage.save(std::env::temp_dir().join("heating_stage.safetensors"))?;
    Ok(())
}
// ANCHOR_END: train
