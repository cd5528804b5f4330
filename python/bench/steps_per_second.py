"""Environment steps per second from Python: one VoltVarEnv (base actions off), through
gymnasium.make, and the Rust-threaded VoltVarVectorEnv for N = 1, 8, 64.

    python python/bench/steps_per_second.py [--case case33bw] [--seconds 3] [--threads 2]

Each figure is the median of --repeats timed runs of about --seconds each, on random
actions in the box drawn beforehand (one AC power flow for the reward and one for the
next observation per step, as in training; a jump across the box costs Newton more
iterations than the small moves of a trained policy), and for the single environment
also on a constant action (the devices at zero: the fewest iterations)."""

import argparse
import os
import platform
import statistics
import time

import gymnasium as gym
import numpy as np

import rdrl_grid


def timed(fn, seconds, repeats):
    rates = []
    for _ in range(repeats):
        n, t0 = 0, time.perf_counter()
        while True:
            n += fn()
            dt = time.perf_counter() - t0
            if dt >= seconds:
                break
        rates.append(n / dt)
    return statistics.median(rates)


def single_rate(env, seconds, repeats, chunk=1000, random=True):
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    lo, hi = env.action_space.low, env.action_space.high
    acts = rng.uniform(lo, hi, (chunk,) + lo.shape).astype(np.float32)
    if not random:
        acts[:] = 0.0
    step = env.step

    def run():
        for a in acts:
            _, _, te, tr, _ = step(a)
            if te or tr:
                env.reset()
        return chunk

    return timed(run, seconds, repeats)


def vector_rate(n, case, threads, seconds, repeats, chunk=64):
    venv = rdrl_grid.VoltVarVectorEnv(n, case, days=300, num_threads=threads)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    lo, hi = venv.single_action_space.low, venv.single_action_space.high
    acts = rng.uniform(lo, hi, (chunk, n) + lo.shape).astype(np.float32)
    step = venv.step

    def run():
        for a in acts:
            step(a)
        return chunk * n

    return timed(run, seconds, repeats)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", default="case33bw")
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=None, help="vector threads (default: the cores)")
    args = p.parse_args()
    threads = args.threads or len(os.sched_getaffinity(0))
    print(f"# {args.case}, {platform.processor() or platform.machine()}, {len(os.sched_getaffinity(0))} cores, "
          f"Python {platform.python_version()}, vector threads {threads}")
    print("| what | env steps/s | µs per step |")
    print("|---|---|---|")
    env = rdrl_grid.VoltVarEnv(args.case, days=300)
    r = single_rate(env, args.seconds, args.repeats)
    print(f"| VoltVarEnv.step, base actions off | {r:,.0f} | {1e6 / r:.1f} |")
    r = single_rate(env, args.seconds, args.repeats, random=False)
    print(f"| VoltVarEnv.step, base actions off, constant action | {r:,.0f} | {1e6 / r:.1f} |")
    env = gym.make("rdrl_grid/VoltVar-v0", case=args.case, days=300)
    r = single_rate(env, args.seconds, args.repeats)
    print(f"| gymnasium.make(\"rdrl_grid/VoltVar-v0\").step | {r:,.0f} | {1e6 / r:.1f} |")
    env = rdrl_grid.VoltVarEnv(args.case, days=300, bases=["droop"])
    r = single_rate(env, args.seconds, args.repeats)
    print(f"| VoltVarEnv.step, droop base in info | {r:,.0f} | {1e6 / r:.1f} |")
    for n in (1, 8, 64):
        r = vector_rate(n, args.case, threads, args.seconds, args.repeats)
        print(f"| VoltVarVectorEnv N = {n}, {min(threads, n)} thread(s) | {r:,.0f} | {1e6 / r:.1f} |")
    for n in (8, 64):
        r = vector_rate(n, args.case, 1, args.seconds, args.repeats)
        print(f"| VoltVarVectorEnv N = {n}, 1 thread | {r:,.0f} | {1e6 / r:.1f} |")


if __name__ == "__main__":
    main()
