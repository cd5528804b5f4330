//! Gymnasium's Pendulum-v1 (`rdrl::toy::Pendulum`, from its documented dynamics) with
//! standard SAC: `SacConfig::default()` and `TrainConfig::default()` (γ 0.99, twin
//! critics, 256×256, Adam 3e-4, batch 256, one update per step after 1000 steps).
//!
//! `cargo run --release -p rdrl --example pendulum [steps]` (default 20 000) evaluates the
//! deterministic policy on 10 episodes of a separate environment every 5000 steps, from a
//! callback, and prints the final mean ± std (rl-baselines3-zoo's SAC: −202.0 ± 60.5).

// ANCHOR: main
use std::ops::ControlFlow;
use std::time::Instant;

use rdrl::toy::Pendulum;
use rdrl::{
    evaluate_policy, ConstantBase, Environment, EvalConfig, Learner, MemoryMetrics, ResidualMap,
    Sac, SacConfig, TrainConfig, Trainer,
};

fn main() -> anyhow::Result<()> {
    let steps: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(20_000);
    let mut env = Pendulum::new();
    let mut eval_env = Pendulum::new(); // evaluation never disturbs the training episode
    let space = env.action_space().clone();

    // Plain SAC is a residual stage on the box centre with λ = 1.
    let mut sac = Sac::for_env(&env, SacConfig::default())?;
    let mut base = ConstantBase::center(&space);
    let map = ResidualMap::full(space.clone());
    let cfg = TrainConfig {
        total_steps: steps,
        ..TrainConfig::default()
    };
    let eval = EvalConfig::new(10, Pendulum::HORIZON, 1_000);

    let started = Instant::now();
    let mut metrics = MemoryMetrics::default();
    let mut trainer = Trainer::new(&mut env, &mut base, &mut sac, &map, &cfg)?;
    trainer.run_with(&mut metrics, |t, rec| {
        if rec.step % 5_000 == 0 {
            let mut policy = t.learner().plain_policy(&space)?;
            let r = evaluate_policy(&mut eval_env, &mut policy, &eval)?;
            let rate = rec.step as f64 / started.elapsed().as_secs_f64();
            println!(
                "step {:>6}: evaluation {:>7.1} ± {:>5.1}   ({rate:.0} steps/s)",
                rec.step, r.mean_total, r.std_total
            );
        }
        Ok(ControlFlow::Continue(()))
    })?;

    let last: Vec<f64> = metrics
        .episodes
        .iter()
        .rev()
        .take(10)
        .map(|e| e.total)
        .collect();
    let train_mean = last.iter().sum::<f64>() / last.len().max(1) as f64;
    let mut policy = sac.plain_policy(&space)?;
    let r = evaluate_policy(&mut eval_env, &mut policy, &eval)?;
    println!(
        "after {steps} steps ({:.0} s): last 10 training episodes {train_mean:.1}; \
         10 deterministic evaluation episodes {:.1} ± {:.1}",
        started.elapsed().as_secs_f64(),
        r.mean_total,
        r.std_total
    );
    Ok(())
}
// ANCHOR_END: main
