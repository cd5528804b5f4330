"""AC results against references that share no code with the Rust core: MATPOWER's
published solution of case33bw and a NumPy backward/forward sweep."""

import numpy as np
import pytest

import rdrl_grid
from reference import read_case33bw, sweep, violation


@pytest.fixture(scope="module")
def case(repo):
    return read_case33bw(repo / "apps/grid/data/cases/case33bw.m")


def test_powerflow_matches_matpower_and_the_sweep(case):
    pf = rdrl_grid.powerflow("case33bw")
    # MATPOWER 8 runpf(case33bw): 202.68 kW losses, Vmin 0.9131 p.u. at bus 18.
    assert pf["p_loss_kw"] == pytest.approx(202.677, abs=5e-3)
    assert pf["vmin_bus"] == 18 and pf["vmin_pu"] == pytest.approx(0.91309, abs=5e-5)
    v, loss_kw = sweep(case, -case["pd_mw"], -case["qd_mvar"])
    # To Newton's tolerance (1e-8 p.u. of mismatch).
    np.testing.assert_allclose(pf["vm_pu"], np.abs(v), rtol=0, atol=1e-8)
    np.testing.assert_allclose(pf["va_deg"], np.degrees(np.angle(v)), rtol=0, atol=1e-6)
    assert pf["p_loss_kw"] == pytest.approx(loss_kw, rel=1e-7)
    assert list(pf["bus"]) == list(case["bus"])


def test_powerflow_with_scaled_loads(case):
    m = np.linspace(0.5, 1.5, 33)
    pf = rdrl_grid.powerflow("case33bw", load_multiplier=m)
    v, loss_kw = sweep(case, -case["pd_mw"] * m, -case["qd_mvar"] * m)
    np.testing.assert_allclose(pf["vm_pu"], np.abs(v), rtol=0, atol=1e-8)
    assert pf["p_loss_kw"] == pytest.approx(loss_kw, rel=1e-7)


def test_env_step_is_the_ac_power_flow_of_its_scenario_and_action(case):
    env = rdrl_grid.VoltVarEnv("case33bw", days=2)
    desc = env.description
    buses = list(desc["bus_numbers"])
    dev_bus = [buses.index(b) for b in desc["device_buses"]]
    kinds = desc["device_kinds"].split(",")
    env.action_space.seed(7)
    obs, _ = env.reset(seed=11)
    for _ in range(30):
        state = env.state()
        action = env.action_space.sample() * 1.3  # some beyond the bounds: clipped
        obs, reward, terminated, truncated, info = env.step(action)
        q = np.clip(action.astype(np.float32), env.action_space.low, env.action_space.high)
        p_net = -case["pd_mw"] * state["load_multiplier"]
        q_net = -case["qd_mvar"] * state["load_multiplier"]
        ib = 0
        for k, i in enumerate(dev_bus):
            q_net[i] += float(q[k])
            if kinds[k] == "IbEr":
                p_net[i] += state["der_p_mw"][ib]
                ib += 1
        assert ib == len(state["der_p_mw"])
        v, loss_kw = sweep(case, p_net, q_net)
        np.testing.assert_allclose(info["vm_pu"], np.abs(v), rtol=0, atol=1e-8)
        assert info["loss_kw"] == pytest.approx(loss_kw, rel=1e-7)
        viol = violation(np.abs(v))
        # The violation sums up to 33 voltages, each to Newton's tolerance; the reward
        # weighs it by c_v = 50.
        assert info["violation"] == pytest.approx(viol, abs=2e-7)
        assert reward == pytest.approx(-loss_kw / 1e3 - desc["c_v"] * viol, rel=1e-7, abs=1e-5)
        assert reward == -info["loss_kw"] / 1e3 - desc["c_v"] * info["violation"]
        assert info["reward_loss"] == pytest.approx(-loss_kw / 1e3, rel=1e-7)
        assert info["reward_violation"] == -info["violation"]
        np.testing.assert_array_equal(info["q_mvar"], q.astype(np.float64))
        # The observation's device part is the action just executed.
        np.testing.assert_array_equal(obs[3 * len(buses):], q)
        assert not terminated and not truncated


def test_observation_is_the_power_flow_at_the_previous_action(case):
    env = rdrl_grid.VoltVarEnv("case33bw", days=1)
    n = len(case["bus"])
    desc = env.description
    buses = list(desc["bus_numbers"])
    kinds = desc["device_kinds"].split(",")
    obs, _ = env.reset(seed=5)
    action = env.action_space.sample()
    for _ in range(2):  # at reset the devices are at zero, then at the action
        state = env.state()
        q_dev = obs[3 * n:]
        p_net = -case["pd_mw"] * state["load_multiplier"]
        q_net = -case["qd_mvar"] * state["load_multiplier"]
        ib = 0
        for k, b in enumerate(desc["device_buses"]):
            q_net[buses.index(b)] += float(q_dev[k])
            if kinds[k] == "IbEr":
                p_net[buses.index(b)] += state["der_p_mw"][ib]
                ib += 1
        v, loss_kw = sweep(case, p_net, q_net)
        s_slack = -(np.sum(p_net[1:]) + 1j * np.sum(q_net[1:]))  # what the feeder draws
        np.testing.assert_allclose(obs[2 * n:3 * n], np.abs(v), rtol=0, atol=2e-7)  # float32
        np.testing.assert_allclose(obs[1:n], p_net[1:], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(obs[n + 1:2 * n], q_net[1:], rtol=1e-6, atol=1e-7)
        assert obs[0] == pytest.approx(s_slack.real + loss_kw / 1e3, rel=1e-5)
        obs, *_ = env.step(action)
