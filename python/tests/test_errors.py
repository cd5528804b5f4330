"""Bad input raises GridError carrying the Rust core's message (file, line, field)."""

import numpy as np
import pytest

import rdrl_grid
from rdrl_grid import GridError


def test_grid_error_is_a_value_error():
    assert issubclass(GridError, ValueError)


def test_bad_case_file_names_file_and_line(tmp_path, repo):
    text = (repo / "apps/grid/data/cases/case33bw.m").read_text().splitlines()
    text.append("mpc.bus(:, PD) = frobnicate(mpc.bus(:, PD));")
    bad = tmp_path / "bad33.m"
    bad.write_text("\n".join(text) + "\n")
    with pytest.raises(GridError) as e:
        rdrl_grid.powerflow(bad)
    assert f"bad33.m:{len(text)}:" in str(e.value) and "`frobnicate(…)` is not a known function" in str(e.value)
    with pytest.raises(GridError, match="bad33.m"):
        rdrl_grid.VoltVarEnv(bad)


def test_missing_case():
    with pytest.raises(GridError, match="no_such_case"):
        rdrl_grid.powerflow("no_such_case.m")


def test_custom_case_needs_devices(tmp_path, repo):
    text = (repo / "apps/grid/data/cases/case33bw.m").read_text()
    # Another feeder (one load changed) is not the embedded one: no default devices.
    mine = tmp_path / "mine.m"
    mine.write_text(text.replace("\t2\t1\t100\t60\t", "\t2\t1\t101\t60\t", 1))
    with pytest.raises(GridError, match="devices"):
        rdrl_grid.VoltVarEnv(mine, days=1)
    with pytest.raises(GridError, match="devices"):
        rdrl_grid.opf(mine)
    devices = [
        {"kind": "IbEr", "bus_number": 18, "q_max_mvar": 1.5, "p_max_mw": 2.0},
        {"kind": "Svg", "bus_number": 33, "q_max_mvar": 1.0, "p_max_mw": 0.0},
    ]
    env = rdrl_grid.VoltVarEnv(mine, days=1, devices=devices)
    assert env.action_space.shape == (2,)
    assert list(env.description["device_buses"]) == [18, 33]
    out = rdrl_grid.opf(mine, devices=devices)
    assert out["q_mvar"].shape == (2,)
    toml = tmp_path / "devices.toml"
    toml.write_text('[[devices]]\nkind = "Svg"\nbus_number = 99\nq_max_mvar = 1.0\np_max_mw = 0.0\n')
    with pytest.raises(GridError, match="99"):
        rdrl_grid.VoltVarEnv(mine, days=1, devices=toml)
    toml.write_text('[[devices]]\nkind = "Svg"\nbus_numbr = 9\nq_max_mvar = 1.0\np_max_mw = 0.0\n')
    with pytest.raises(GridError, match=r"(?s)devices\.toml.*line 3.*bus_numbr"):
        rdrl_grid.VoltVarEnv(mine, days=1, devices=toml)


def test_bad_profile_names_its_line(tmp_path):
    rows = ["load,gen"] + ["0.5,0.1"] * 96
    rows[40] = "-0.5,0.1"
    bad = tmp_path / "profile.csv"
    bad.write_text("\n".join(rows) + "\n")
    with pytest.raises(GridError) as e:
        rdrl_grid.VoltVarEnv(days=1, profile=bad)
    assert "profile.csv" in str(e.value) and "41" in str(e.value)


def test_custom_profile_runs(tmp_path):
    rows = ["load,gen"] + ["0.8,0.3"] * 192
    good = tmp_path / "flat.csv"
    good.write_text("\n".join(rows) + "\n")
    env = rdrl_grid.VoltVarEnv(days=2, profile=good)
    assert env.episode_steps == 192
    with pytest.raises(GridError, match="outside the profile"):
        rdrl_grid.VoltVarEnv(days=3, profile=good)


def test_bad_actions():
    env = rdrl_grid.VoltVarEnv(days=1)
    a = np.zeros(env.action_space.shape, np.float32)
    with pytest.raises(GridError, match="before reset"):
        env.step(a)
    env.reset(seed=0)
    with pytest.raises(GridError, match=r"step 0: invalid action: 2 values for \d+ devices"):
        env.step(np.zeros(2, np.float32))
    bad = a.copy()
    bad[1] = np.nan
    with pytest.raises(GridError, match="device 1 has Q = NaN"):
        env.step(bad)
    with pytest.raises(GridError, match="shape"):
        env.step(np.zeros((1,) + a.shape))
    env.step(a)  # still usable


def test_bad_arguments():
    with pytest.raises(GridError, match="unknown base `opt`"):
        rdrl_grid.VoltVarEnv(days=1, bases=["opt"])
    env = rdrl_grid.VoltVarEnv(days=1)
    with pytest.raises(GridError, match="before reset"):
        env.base_action("droop")
    env.reset(seed=0)
    with pytest.raises(GridError, match="unknown base `opt`"):
        env.base_action("opt")
    with pytest.raises(GridError, match=r"^env\.days = 0 must be in 1\.\."):
        rdrl_grid.VoltVarEnv(days=0)
    with pytest.raises(GridError, match="c_v"):
        rdrl_grid.VoltVarEnv(days=1, c_v=-1.0)
    with pytest.raises(GridError, match="noise and gen_scale_mw"):
        rdrl_grid.VoltVarEnv(days=1, noise=0.1)
    with pytest.raises(GridError, match="seed"):
        rdrl_grid.VoltVarEnv(days=1, seed=-1)
    with pytest.raises(GridError, match="droop"):
        rdrl_grid.VoltVarEnv(days=1, droop_curve={"v_pu": [1.0, 0.9, 1.0, 1.1], "q_per_s": [0.4, 0, 0, -0.4]})
    with pytest.raises(GridError, match="rx_scale applies only"):
        rdrl_grid.opf("case33bw", rx_scale=1.5)
    with pytest.raises(GridError, match="model `exact`"):
        rdrl_grid.opf("case33bw", model="exact")
    with pytest.raises(GridError, match="load_multiplier"):
        rdrl_grid.opf("case33bw", {"load_multiplier": [1.0] * 5, "der_p_mw": [0.0] * 3})
    with pytest.raises(GridError, match="load_multiplier has 5 values"):
        rdrl_grid.powerflow("case33bw", load_multiplier=[1.0] * 5)
    with pytest.raises(GridError, match="tolerance"):
        rdrl_grid.powerflow("case33bw", tolerance=1.0)
    with pytest.raises(GridError, match="scale"):
        rdrl_grid.ResidualWrapper(rdrl_grid.VoltVarEnv(days=1), scale=0.0)
    with pytest.raises(GridError, match="num_envs"):
        rdrl_grid.VoltVarVectorEnv(0, days=1)
    with pytest.raises(GridError, match="autoreset_mode"):
        rdrl_grid.VoltVarVectorEnv(2, days=1, autoreset_mode="sometimes")
    venv = rdrl_grid.VoltVarVectorEnv(2, days=1)
    venv.reset(seed=0)
    with pytest.raises(GridError, match=r"shape \[3, \d+\]"):
        venv.step(np.zeros((3, venv.single_action_space.shape[0]), np.float32))


def test_power_flow_failure_explains(tmp_path):
    with pytest.raises(GridError, match="no power flow at these loads; the scaled loads"):
        rdrl_grid.powerflow("case33bw", load_multiplier=[40.0] * 33)


def test_vector_sizes_are_bounded():
    # Each of these used to loop over every seed (2**64 environments) or start no thread.
    for n in (2**64, 10**9, rdrl_grid.MAX_NUM_ENVS + 1):
        with pytest.raises(GridError, match=rf"num_envs must be an integer in 1\.\.=4096, got {n}"):
            rdrl_grid.VoltVarVectorEnv(n, days=1)
    for n in (1.5, True, "2"):
        with pytest.raises(GridError, match="num_envs must be an integer"):
            rdrl_grid.VoltVarVectorEnv(n, days=1)
    for t in (0, -1, 10**6, 2.0):
        with pytest.raises(GridError, match=r"num_threads must be an integer in 1\.\.=256"):
            rdrl_grid.VoltVarVectorEnv(2, days=1, num_threads=t)
    with pytest.raises(GridError, match="num_threads"):
        rdrl_grid.BatteryDispatchVectorEnv(2, num_threads=0)
    with pytest.raises(GridError, match=r"seed \d+ with num_envs 2"):
        rdrl_grid.VoltVarVectorEnv(2, days=1, seed=2**64 - 1)


def test_complex_and_non_numeric_actions_are_refused():
    env = rdrl_grid.VoltVarEnv(days=1)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, np.complex64)
    with pytest.raises(GridError, match="action of complex dtype complex64"):
        env.step(a)
    with pytest.raises(GridError, match="action of dtype <U1"):
        env.step(np.array(["a"] * a.shape[0]))
    venv = rdrl_grid.VoltVarVectorEnv(2, days=1)
    venv.reset(seed=0)
    with pytest.raises(GridError, match="actions of complex dtype complex128"):
        venv.step(np.zeros((2, a.shape[0]), np.complex128))
    wrapped = rdrl_grid.ResidualWrapper(rdrl_grid.VoltVarEnv(days=1), base="droop")
    wrapped.reset(seed=0)
    with pytest.raises(GridError, match="residual of complex dtype"):
        wrapped.step(np.zeros(a.shape, np.complex64) + 0.5j)
    env.step(np.zeros(a.shape, np.float32))  # still usable


def test_non_finite_numbers_and_bad_indices_are_named():
    # JSON cannot carry NaN or infinity: the field is named instead of a parser position.
    with pytest.raises(GridError, match=r"configuration: c_v = nan: must be a finite number"):
        rdrl_grid.VoltVarEnv(days=1, c_v=float("nan"))
    with pytest.raises(GridError, match=r"configuration: rx_scale = inf"):
        rdrl_grid.VoltVarEnv(days=1, rx_scale=float("inf"))
    with pytest.raises(GridError, match=r"scenario: load_multiplier\[0\] = inf"):
        rdrl_grid.opf("case33bw", {"load_multiplier": [float("inf")] * 33, "der_p_mw": [0.0] * 3})
    with pytest.raises(GridError, match=r"devices: \[0\]\.q_max_mvar = nan"):
        rdrl_grid.VoltVarEnv(days=1, devices=[{"kind": "Svg", "bus_number": 33, "q_max_mvar": float("nan"), "p_max_mw": 0.0}])
    # NumPy scalars are numbers.
    assert rdrl_grid.VoltVarEnv(days=1, c_v=np.float32(50.0)).action_space.shape == (4,)
    env = rdrl_grid.VoltVarEnv(days=1)
    for bad in (-5, 1.0):
        with pytest.raises(GridError, match="seed must be an integer"):
            env.reset(seed=bad)
    venv = rdrl_grid.VoltVarVectorEnv(2, days=1)
    with pytest.raises(GridError, match="seed must be an integer"):
        venv.reset(seed=-1)
    venv.reset(seed=0)
    for bad in (-1, 2):
        with pytest.raises(GridError, match=rf"index must be an integer in 0\.\.=1, got {bad}"):
            venv.state(bad)


def test_numpy_numbers_are_numbers_and_odd_seeds_are_refused():
    env = rdrl_grid.VoltVarEnv(days=np.int64(1), c_v=np.array(50.0))
    assert env.episode_steps == 96
    with pytest.raises(GridError, match=r"configuration: c_v = nan"):
        rdrl_grid.VoltVarEnv(days=1, c_v=np.array(np.nan))
    with pytest.raises(GridError, match="days must be an integer"):
        rdrl_grid.VoltVarEnv(days=1.0)
    venv = rdrl_grid.VoltVarVectorEnv(2, days=1)
    for bad in (True, np.bool_(True), "12", 1.0):
        with pytest.raises(GridError, match="seed must be an integer"):
            venv.reset(seed=bad)
