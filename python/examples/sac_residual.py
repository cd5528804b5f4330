"""Stable-Baselines3's SAC learning a residual on AMBO on the 33-bus feeder.

    pip install ./python stable-baselines3        # torch comes with stable-baselines3
    python python/examples/sac_residual.py --days 20 --test-days 5

The agent sees (state, AMBO's action) and outputs u in [-1, 1]^m; the feeder executes
clip(a_AMBO + 0.5 (q_max - q_min) / 2 u): RDRL with lambda = 0.5, as in the paper, on
gymnasium's interface, with the paper's settings (gamma = 0: a step's reward depends on
its own action, and the next state does not; 512 x 512 networks, 4 updates of 128
samples per step from step 960, the actor starting at the base). Training plays days 0..days-1 of the profile,
the test plays the days after them with the deterministic policy, beside AMBO and MBO
on the same scenarios.
"""

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC

import rdrl_grid


def daily(env_fn, act):
    """Mean reward and loss per day of policy `act(obs, info)` on `env_fn()`."""
    env = env_fn()
    obs, info = env.reset(seed=1)
    rewards, losses = [], []
    done = False
    while not done:
        obs, r, terminated, truncated, info = env.step(act(obs, info))
        rewards.append(r)
        losses.append(info["loss_kw"])
        done = terminated or truncated
    return 96 * float(np.mean(rewards)), float(np.mean(losses))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--days", type=int, default=20, help="training days (96 steps each)")
    p.add_argument("--test-days", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    def residual_env(first_day, days, seed):
        env = rdrl_grid.VoltVarEnv("case33bw", seed=seed, first_day=first_day, days=days)
        return rdrl_grid.ResidualWrapper(env, base="ambo", scale=0.5)

    # The observation is in raw units (voltages vary by hundredths of a p.u.): normalise
    # it with running statistics, as rdrl's SAC does.
    train = gym.wrappers.NormalizeObservation(residual_env(0, args.days, args.seed))
    # The paper's settings (rdrl's SacConfig::rdrl_paper, TrainConfig::rdrl_paper).
    model = SAC(
        "MlpPolicy",
        train,
        gamma=0.0,
        learning_rate=3e-4,
        policy_kwargs=dict(net_arch=[512, 512]),
        learning_starts=960,
        gradient_steps=4,
        batch_size=128,
        buffer_size=30_000,
        seed=args.seed,
        verbose=0,
    )
    # Start at the base: the actor's mean layer near zero, so tanh(mu) = 0 and the first
    # deterministic actions are AMBO's (rdrl's actor_last_layer_init).
    with torch.no_grad():
        model.actor.mu.weight.uniform_(-1e-3, 1e-3)
        model.actor.mu.bias.zero_()
    t0 = time.perf_counter()
    model.learn(total_timesteps=96 * args.days)
    wall = time.perf_counter() - t0
    print(f"trained {96 * args.days} steps in {wall:.1f} s ({96 * args.days / wall:.0f} steps/s)")

    first = args.days
    test = dict(first_day=first, days=args.test_days)
    normalise = train  # the trained statistics, frozen for the test
    normalise.update_running_mean = False

    def test_env():
        env = gym.wrappers.NormalizeObservation(residual_env(first, args.test_days, 0))
        env.obs_rms = normalise.obs_rms
        env.update_running_mean = False
        return env

    sac = daily(test_env, lambda obs, info: model.predict(obs, deterministic=True)[0])
    ambo = daily(lambda: rdrl_grid.VoltVarEnv(**test, bases=["ambo"]),
                 lambda obs, info: info["base_ambo"])
    mbo = daily(lambda: rdrl_grid.VoltVarEnv(**test, bases=["mbo"]),
                lambda obs, info: info["base_mbo"])
    print(f"test days {first}..{first + args.test_days - 1}: reward per day (loss kW per step)")
    for name, (r, loss) in (("MBO", mbo), ("AMBO", ambo), ("SAC residual on AMBO", sac)):
        print(f"  {name:22s} {r:9.4f}  ({loss:.2f} kW)")
    print(f"  error to MBO: AMBO {mbo[0] - ambo[0]:.4f}, SAC residual {mbo[0] - sac[0]:.4f} per day")


if __name__ == "__main__":
    main()
