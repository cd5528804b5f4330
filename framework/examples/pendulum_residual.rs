//! A residual stage on a hand-written controller: a PD law `u = −k_p θ − k_d θ̇` that
//! balances the pendulum near the top but cannot swing it up (its torque saturates), and
//! SAC with standard settings learning `a = clip(u_PD + δ ⊙ u_θ)` on top of it.
//!
//! `cargo run --release -p rdrl --example pendulum_residual [steps]` (default 20 000).

// ANCHOR: main
use std::time::Instant;

use rdrl::toy::Pendulum;
use rdrl::{
    evaluate_policy, Environment, EvalConfig, FnBase, Learner, NullMetrics, ResidualMap, Sac,
    SacConfig, TrainConfig, Trainer,
};

/// The PD law on the observation `(cos θ, sin θ, θ̇)`, with `θ = atan2(sin θ, cos θ)`.
fn pd(obs: &[f32], u: &mut [f32]) {
    let theta = obs[1].atan2(obs[0]);
    u[0] = (-10.0 * theta - 2.0 * obs[2]).clamp(-Pendulum::MAX_TORQUE, Pendulum::MAX_TORQUE);
}

fn main() -> anyhow::Result<()> {
    let steps: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(20_000);
    let mut env = Pendulum::new();
    let mut eval_env = Pendulum::new();
    let space = env.action_space().clone();
    let eval = EvalConfig::new(10, Pendulum::HORIZON, 1_000);

    let alone = evaluate_policy(&mut eval_env, &mut FnBase::new(1, pd), &eval)?;
    println!("PD alone: {:.1} ± {:.1}", alone.mean_total, alone.std_total);

    // λ = 1: the residual may move the torque anywhere in [−2, 2], starting from the PD's.
    let map = ResidualMap::new(space, 1.0)?;
    let mut sac = Sac::for_env(&env, SacConfig::default())?;
    let cfg = TrainConfig {
        total_steps: steps,
        ..TrainConfig::default()
    };
    let started = Instant::now();
    let mut base = FnBase::new(1, pd);
    Trainer::new(&mut env, &mut base, &mut sac, &map, &cfg)?.run(&mut NullMetrics)?;

    let mut stage = sac.policy(FnBase::new(1, pd), map)?;
    let r = evaluate_policy(&mut eval_env, &mut stage, &eval)?;
    println!(
        "PD + residual after {steps} steps ({:.0} s): {:.1} ± {:.1}",
        started.elapsed().as_secs_f64(),
        r.mean_total,
        r.std_total
    );
    Ok(())
}
// ANCHOR_END: main
