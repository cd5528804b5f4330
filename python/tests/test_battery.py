"""The battery-dispatch environment: the gymnasium contract, the `ess` command's numbers
for the same days and actions, and its physics from the environment's own AC results."""

import csv
import subprocess

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rdrl_grid


@pytest.mark.parametrize(
    "make",
    [
        lambda: rdrl_grid.BatteryDispatchEnv(),
        lambda: rdrl_grid.BatteryDispatchEnv(days="test", order="in_order", bases=["mpc"]),
        lambda: rdrl_grid.ResidualWrapper(rdrl_grid.BatteryDispatchEnv(), base="mpc", scale=0.5),
        lambda: gym.make("rdrl_grid/BatteryDispatch-v0"),
    ],
    ids=["plain", "mpc", "residual", "make"],
)
def test_check_env(make):
    check_env(make(), skip_render_check=True)


def test_mpc_days_equal_the_cli(ess_bin, tmp_path):
    """`ess train --method mpc` plays the MPC through the first test days in order; the
    Python environment fed `base_mpc` gives the same day sums, bit for bit."""
    subprocess.run(
        [ess_bin, "train", "--method", "mpc", "--eval-limit", "2", "--out", str(tmp_path)],
        check=True, capture_output=True, text=True,
    )
    [days_csv] = list(tmp_path.glob("*/days.csv"))
    with open(days_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2
    env = rdrl_grid.BatteryDispatchEnv(days="test", order="in_order", bases=["mpc"])
    obs, info = env.reset(seed=0)
    for row in rows:
        assert info["date"] == row["date"]
        saving = penalty = 0.0
        done = False
        while not done:
            lo, hi = info["bounds_lo_kw"], info["bounds_hi_kw"]
            a = np.clip(np.asarray(info["base_mpc"], np.float32), lo.astype(np.float32), hi.astype(np.float32))
            obs, r, te, tr, info = env.step(a)
            saving += info["reward_saving_eur"]
            penalty += info["reward_voltage"]
            done = te or tr
        assert te and not tr
        assert saving == float(row["saving_eur"])
        assert penalty == float(row["voltage_penalty"])
        obs, info = env.reset()


def test_reward_is_the_saving_of_the_ac_import():
    env = rdrl_grid.BatteryDispatchEnv(seed=3)
    obs, info = env.reset(seed=3)
    desc = env.description
    assert env.observation_space.shape == (45,) and env.action_space.shape == (5,)
    energy = info["energy_kwh"]
    rng = np.random.default_rng(0)
    for t in range(96):
        lo, hi = info["bounds_lo_kw"], info["bounds_hi_kw"]
        a = rng.uniform(-1.2, 1.2, 5).astype(np.float32) * env.action_space.high
        obs, r, te, tr, info = env.step(a)
        p = np.clip(a, lo.astype(np.float32), hi.astype(np.float32)).astype(np.float64)
        np.testing.assert_array_equal(info["power_kw"], p)
        saving = info["price_eur_mwh"] * 0.25 * (info["import0_mw"] - info["import_mw"])
        assert info["reward_saving_eur"] == pytest.approx(saving, rel=1e-12, abs=1e-12)
        buses = [list(desc["bus_numbers"]).index(b) for b in desc["battery_buses"]]
        vb = info["vm_pu"][buses]
        assert info["reward_voltage"] == pytest.approx(2000 * np.minimum(0, 0.05 - np.abs(1 - vb)).sum(), abs=1e-12)
        assert r == info["reward_saving_eur"] + info["reward_voltage"]
        assert info["slot"] == t + 1 and te == (t == 95) and not tr
        # Energy bookkeeping: within the state-of-charge limits, moved by the power.
        assert np.all(np.abs(info["energy_kwh"] - energy) <= desc["power_max_kw"] * 0.25 * 1.0001)
        energy = info["energy_kwh"]
        assert np.all(energy >= -1e-9) and np.all(energy <= desc["capacity_kwh"] + 1e-9)


def test_days_are_seeded_and_vector_equals_singles():
    a = rdrl_grid.BatteryDispatchEnv(seed=5)
    dates = [a.reset()[1]["date"] for _ in range(5)]
    b = rdrl_grid.BatteryDispatchEnv(seed=5)
    assert dates == [b.reset()[1]["date"] for _ in range(5)]
    assert a.reset(seed=11)[1]["date"] == b.reset(seed=11)[1]["date"]
    inorder = rdrl_grid.BatteryDispatchEnv(days="test", order="in_order")
    first = inorder.reset(seed=0)[1]["date"]
    second = inorder.reset()[1]["date"]
    assert first < second and inorder.reset(seed=0)[1]["date"] == first

    n, steps = 2, 100
    venv = rdrl_grid.BatteryDispatchVectorEnv(n, seed=7, num_threads=2)
    rng = np.random.default_rng(2)
    acts = rng.uniform(-50, 50, (steps, n, 5)).astype(np.float32)
    singles = [rdrl_grid.BatteryDispatchEnv(seed=7 + i) for i in range(n)]
    obs, _ = venv.reset()
    s_obs = [s.reset()[0] for s in singles]
    pending = [False] * n
    for t in range(steps):
        obs, rew, te, tr, info = venv.step(acts[t])
        for i, s in enumerate(singles):
            if pending[i]:
                o, _ = s.reset()
                r, d = 0.0, False
                pending[i] = False
            else:
                o, r, d, _, _ = s.step(acts[t, i])
                pending[i] = d
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r and te[i] == d
