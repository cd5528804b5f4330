"""The gymnasium contract: check_env, registration, seeding, the vector form."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rdrl_grid


def small(**kw):
    return rdrl_grid.VoltVarEnv("case33bw", days=1, **kw)


@pytest.mark.parametrize(
    "make",
    [
        lambda: small(),
        lambda: small(bases=["mbo", "ambo", "droop"]),
        lambda: rdrl_grid.VoltVarEnv("case69", days=1, first_day=200),
        lambda: rdrl_grid.ResidualWrapper(small(), base="ambo", scale=0.5),
        lambda: rdrl_grid.ResidualWrapper(small(), base="droop", scale=1.0, observe_base=False),
        lambda: gym.make("rdrl_grid/VoltVar-v0", days=1),
    ],
    ids=["plain", "bases", "case69", "residual-ambo", "residual-droop", "make"],
)
def test_check_env(make):
    env = make()
    check_env(env.unwrapped if isinstance(env, gym.wrappers.common.OrderEnforcing) else env,
              skip_render_check=True)
    check_env(env, skip_render_check=True)


def test_spaces_and_units():
    env = small()
    n, m = 33, len(env.description["device_buses"])
    assert env.observation_space.shape == (3 * n + m,)
    assert env.observation_space.dtype == np.float32
    assert env.action_space.dtype == np.float32 and env.action_space.shape == (m,)
    np.testing.assert_array_equal(env.action_space.low, -env.action_space.high)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs in env.observation_space
    assert info["seed"] == 0 and info["profile_step"] == 0
    vm = obs[2 * n:3 * n]
    assert 0.85 < vm.min() and vm.max() < 1.1 and vm[0] == 1.0
    obs, r, te, tr, info = env.step(np.zeros(m, np.float32))
    assert isinstance(r, float) and te is False and tr is False
    assert info["profile_step"] == 1 and info["vm_pu"].shape == (n,)
    assert env.episode_steps == 96


def test_episode_truncates_at_the_end_of_its_days_and_refuses_to_go_on():
    env = small()
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, np.float32)
    for k in range(96):
        _, _, te, tr, info = env.step(a)
        assert te is False and tr == (k == 95)
    with pytest.raises(rdrl_grid.GridError, match="episode has ended"):
        env.step(a)
    env.reset()
    env.step(a)


def test_reset_with_a_seed_is_independent_of_the_past():
    env = small(bases=["ambo"])
    rng = np.random.default_rng(0)
    first = env.reset(seed=42)
    traj = [env.step(rng.uniform(-1, 1, env.action_space.shape))[:4] for _ in range(5)]
    for _ in range(3):  # play other seeds, then come back
        env.reset(seed=int(rng.integers(1000)))
        for _ in range(7):
            env.step(env.action_space.sample())
    rng = np.random.default_rng(0)
    again = env.reset(seed=42)
    np.testing.assert_array_equal(first[0], again[0])
    np.testing.assert_array_equal(first[1]["base_ambo"], again[1]["base_ambo"])
    for want in traj:
        got = env.step(rng.uniform(-1, 1, env.action_space.shape))[:4]
        np.testing.assert_array_equal(want[0], got[0])
        assert want[1:] == got[1:]
    fresh = small(bases=["ambo"])
    np.testing.assert_array_equal(fresh.reset(seed=42)[0], first[0])


def test_unseeded_resets_follow_the_constructor_seed():
    a, b = small(seed=9), small(seed=9)
    seeds_a = [a.reset()[1]["seed"] for _ in range(4)]
    seeds_b = [b.reset()[1]["seed"] for _ in range(4)]
    assert seeds_a == seeds_b and seeds_a[0] == 9 and len(set(seeds_a)) == 4
    assert small(seed=10).reset()[1]["seed"] == 10
    # Scenarios differ between seeds.
    assert not np.array_equal(small().reset(seed=1)[0], small().reset(seed=2)[0])


def single_trajectory(seed, actions, days=1, mode="next_step"):
    env = rdrl_grid.VoltVarEnv("case33bw", seed=seed, days=days, bases=["droop"])
    obs, info = env.reset()
    out = [(obs, 0.0, False, False, info)]
    pending = False
    for a in actions:
        if pending and mode == "next_step":
            obs, info = env.reset()
            out.append((obs, 0.0, False, False, info))
            pending = False
            continue
        obs, r, te, tr, info = env.step(a)
        if (te or tr) and mode == "same_step":
            final = (obs, info)
            obs, info = env.reset()
            info = dict(info, final=final)
        pending = te or tr
        out.append((obs, r, te, tr, info))
    return out


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
@pytest.mark.parametrize("threads", [1, 2])
def test_vector_env_equals_single_envs(mode, threads):
    n, steps = 3, 200  # past two episode ends of 96 steps
    venv = rdrl_grid.VoltVarVectorEnv(
        n, "case33bw", seed=5, days=1, bases=["droop"], autoreset_mode=mode, num_threads=threads
    )
    assert venv.metadata["autoreset_mode"] == {"next_step": gym.vector.AutoresetMode.NEXT_STEP, "same_step": gym.vector.AutoresetMode.SAME_STEP}[mode]
    rng = np.random.default_rng(1)
    acts = rng.uniform(-2, 2, (steps, n) + venv.single_action_space.shape).astype(np.float32)
    singles = [single_trajectory(5 + i, acts[:, i], mode=mode) for i in range(n)]
    obs, info = venv.reset()
    assert obs.shape == (n, venv.single_observation_space.shape[0]) and obs in venv.observation_space
    for i in range(n):
        np.testing.assert_array_equal(obs[i], singles[i][0][0])
        assert info["seed"][i] == singles[i][0][4]["seed"]
    for t in range(steps):
        obs, rew, te, tr, info = venv.step(acts[t])
        assert obs.dtype == np.float32 and rew.dtype == np.float64 and te.dtype == bool
        for i in range(n):
            s_obs, s_r, s_te, s_tr, s_info = singles[i][t + 1]
            np.testing.assert_array_equal(obs[i], s_obs)
            assert rew[i] == s_r and te[i] == s_te and tr[i] == s_tr
            np.testing.assert_array_equal(info["base_droop"][i], s_info["base_droop"])
            if "loss_kw" in s_info:
                assert info["_loss_kw"][i] and info["loss_kw"][i] == s_info["loss_kw"]
                assert info["reward_violation"][i] == s_info["reward_violation"]
                np.testing.assert_array_equal(info["vm_pu"][i], s_info["vm_pu"])
            else:  # a reset step: no step entries (absent keys when no environment has them)
                assert not info.get("_loss_kw", np.zeros(n, bool))[i]
            if "final" in s_info:
                assert info["_final_obs"][i]
                np.testing.assert_array_equal(info["final_obs"][i], s_info["final"][0])
                assert info["final_info"]["loss_kw"][i] == s_info["final"][1]["loss_kw"]
    assert tr.shape == (n,)


def test_vector_env_disabled_autoreset_and_masks():
    venv = rdrl_grid.VoltVarVectorEnv(2, days=1, autoreset_mode=gym.vector.AutoresetMode.DISABLED)
    obs, _ = venv.reset(seed=3)
    a = np.zeros(venv.action_space.shape, np.float32)
    for _ in range(96):
        last, *_ , tr, info = venv.step(a)
    assert tr.all()
    with pytest.raises(rdrl_grid.GridError, match="environment 0: the episode has ended"):
        venv.step(a)
    obs, info = venv.reset(options={"reset_mask": np.array([False, True])})
    np.testing.assert_array_equal(obs[0], last[0])
    assert info["_seed"].tolist() == [False, True]
    single = rdrl_grid.VoltVarEnv(seed=4, days=1)
    single.reset(seed=4)
    np.testing.assert_array_equal(obs[1], single.reset()[0])


def test_make_vec_uses_the_rust_vector_env():
    venv = gym.make_vec("rdrl_grid/VoltVar-v0", num_envs=4, vectorization_mode="vector_entry_point", days=1)
    assert isinstance(venv.unwrapped, rdrl_grid.VoltVarVectorEnv) and venv.num_envs == 4
    obs, _ = venv.reset(seed=0)
    obs2, *_ = venv.step(venv.action_space.sample())
    assert obs2.shape == (4, venv.single_observation_space.shape[0])


def test_residual_wrapper_applies_base_plus_scaled_residual():
    inner = small(bases=["ambo"])
    env = rdrl_grid.ResidualWrapper(inner, base="ambo", scale=0.5)
    lo, hi = inner.action_space.low, inner.action_space.high
    obs, info = env.reset(seed=2)
    m = lo.shape[0]
    assert env.action_space.low.min() == -1 and env.action_space.high.max() == 1
    np.testing.assert_array_equal(obs[-m:], inner.base_action("ambo"))
    for u in (np.zeros(m), np.ones(m), -np.ones(m), np.full(m, 3.0)):
        base = inner.base_action("ambo")
        obs, r, te, tr, info = env.step(u)
        want = np.clip(base + np.float32(0.5) * (hi - lo) / np.float32(2) * np.clip(u, -1, 1).astype(np.float32), lo, hi)
        np.testing.assert_array_equal(info["action"], want)
        np.testing.assert_array_equal(info["q_mvar"], want.astype(np.float64))
        np.testing.assert_array_equal(info["base_action"], base)
        np.testing.assert_array_equal(obs[-m:], inner.base_action("ambo"))
    # A zero residual executes the base action itself: AMBO's reward.
    plain = small(bases=["ambo"])
    _, pinfo = plain.reset(seed=2)
    env.reset(seed=2)
    _, r_res, *_ = env.step(np.zeros(m))
    _, r_base, *_ = plain.step(pinfo["base_ambo"])
    assert r_res == r_base
