"""The package against the `vvc` command: the same numbers for the same case, seed and
actions."""

import csv
import json
import subprocess

import numpy as np
import pytest

import rdrl_grid


def run_json(vvc_bin, *args):
    out = subprocess.run([vvc_bin, *args, "--json"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def train_rows(vvc_bin, tmp_path, method, seed, days=1):
    out = tmp_path / method
    subprocess.run(
        [vvc_bin, "train", "--case", "case33bw", "--method", method, "--days", str(days),
         "--seed", str(seed), "--out", str(out)],
        check=True, capture_output=True, text=True,
    )
    [run] = [p for p in out.iterdir() if p.is_dir() and p.name.startswith("case33bw-")]
    with open(run / "steps.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("case", ["case33bw", "case69", "case118zh"])
def test_powerflow_equals_the_cli(vvc_bin, case):
    cli = run_json(vvc_bin, "powerflow", "--case", case)
    py = rdrl_grid.powerflow(case)
    for key in ("n_bus", "iterations", "vmin_bus", "vmax_bus", "n_branch_in_service"):
        assert py[key] == cli[key], key
    for key in ("p_loss_kw", "q_loss_kvar", "vmin_pu", "vmax_pu", "mismatch_pu"):
        assert py[key] == cli[key], key
    np.testing.assert_array_equal(py["vm_pu"], cli["vm_pu"])
    np.testing.assert_array_equal(py["va_deg"], cli["va_deg"])
    np.testing.assert_array_equal(py["bus"], cli["bus"])


@pytest.mark.parametrize("model", ["accurate", "approximate"])
def test_opf_equals_the_cli(vvc_bin, tmp_path, model):
    rng = np.random.default_rng(3)
    scenario = {"load_multiplier": list(rng.uniform(0.6, 1.2, 33)), "der_p_mw": [1.5, 0.4, 0.9]}
    env = rdrl_grid.VoltVarEnv("case33bw", days=1)
    n_ib_er = env.description["device_kinds"].split(",").count("IbEr")
    scenario["der_p_mw"] = scenario["der_p_mw"][:n_ib_er] + [0.2] * max(0, n_ib_er - 3)
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(scenario))
    cli = run_json(vvc_bin, "opf", "--case", "case33bw", "--model", model, "--scenario", str(path))
    for py in (rdrl_grid.opf("case33bw", scenario, model=model),
               rdrl_grid.opf("case33bw", path, model=model)):
        np.testing.assert_array_equal(py["q_mvar"], cli["q_mvar"])
        for key in ("loss_kw", "violation", "objective_mw", "vmin_pu", "vmax_pu", "model_loss_kw",
                    "fictitious_loss_kw", "rx_scale", "solves"):
            assert py[key] == cli[key], key
        assert json.loads(py["path"]) == cli["path"]
        np.testing.assert_array_equal(py["device_buses"], cli["device_buses"])


def test_droop_rewards_equal_the_cli_run(vvc_bin, tmp_path):
    """`vvc train --method droop` plays the droop through the environment; the Python
    environment fed the droop base action of each step gives the same rows, bit for bit."""
    rows = train_rows(vvc_bin, tmp_path, "droop", seed=3)
    env = rdrl_grid.VoltVarEnv("case33bw", days=1, bases=["droop"])
    obs, info = env.reset(seed=3)
    for k, row in enumerate(rows):
        action = np.asarray(info["base_droop"], dtype=np.float32)
        np.testing.assert_array_equal(action, env.base_action("droop"))
        obs, reward, terminated, truncated, info = env.step(action)
        assert info["loss_kw"] == float(row["train_loss_kw"]), k
        assert info["violation"] == float(row["train_violation"]), k
        assert reward == float(row["train_reward"]), k
        assert truncated == (k == len(rows) - 1)
    assert len(rows) == 96


@pytest.mark.parametrize("method", ["mbo", "ambo"])
def test_model_based_rewards_equal_the_cli_run(vvc_bin, tmp_path, method):
    """The CLI's MBO/AMBO rows are the OPF action of each step's scenario evaluated by
    an AC power flow; the environment executes the same action rounded to float32 (its
    action type) from another warm start, so they agree to float32's precision on Q
    (a few 1e-9 p.u. on each voltage), not to the last bit."""
    rows = train_rows(vvc_bin, tmp_path, method, seed=1)
    env = rdrl_grid.VoltVarEnv("case33bw", days=1, bases=[method])
    obs, info = env.reset(seed=1)
    for k, row in enumerate(rows):
        obs, reward, terminated, truncated, info = env.step(info["base_" + method])
        assert info["loss_kw"] == pytest.approx(float(row["train_loss_kw"]), rel=1e-6), k
        assert info["violation"] == pytest.approx(float(row["train_violation"]), abs=1e-7), k
        # c_v = 50 times the violation's tolerance.
        assert reward == pytest.approx(float(row["train_reward"]), rel=1e-6, abs=5e-6), k
    assert truncated
