//! Shared helpers: small SAC configs and evaluation on the toy bandit.

use rdrl::toy::QuadraticBandit;
use rdrl::{BasePolicy, Environment, SacConfig, TrainConfig};

/// A small SAC for fast tests.
pub fn small_sac(seed: u64) -> SacConfig {
    SacConfig {
        actor_hidden: vec![64, 64],
        critic_hidden: vec![64, 64],
        lr_actor: 1e-3,
        lr_critic: 1e-3,
        lr_alpha: 1e-3,
        init_alpha: 0.05,
        seed,
        ..SacConfig::rdrl_paper()
    }
}

/// A short training run.
pub fn short_train(steps: u64, seed: u64) -> TrainConfig {
    TrainConfig {
        total_steps: steps,
        learning_starts: 256,
        updates_per_step: 1,
        batch_size: 64,
        buffer_capacity: 10_000,
        test_every: 1,
        seed,
    }
}

/// Mean regret `Σ_k w_k ‖a − a*‖²` and max deviation `max_i |a_i − a*_i|` of `policy`
/// over `n` fresh bandit states.
pub fn bandit_regret<P: BasePolicy>(policy: &mut P, n: usize, seed: u64) -> (f64, f64) {
    let mut env = QuadraticBandit::standard();
    let mut a = vec![0.0f32; 2];
    let (mut regret, mut maxdev) = (0.0f64, 0.0f64);
    let mut obs = env.reset(Some(seed)).expect("reset");
    for _ in 0..n {
        policy
            .base_action(&rdrl::BaseInput::from_env(&env, &obs), &mut a)
            .expect("policy");
        let opt = env.optimum(&obs);
        let d2: f32 = a.iter().zip(&opt).map(|(x, y)| (x - y) * (x - y)).sum();
        regret += f64::from(env.weight_sum() * d2);
        for (x, y) in a.iter().zip(&opt) {
            maxdev = maxdev.max(f64::from((x - y).abs()));
        }
        env.step(&a).expect("step");
        obs = env.reset(None).expect("reset");
    }
    (regret / n as f64, maxdev)
}
