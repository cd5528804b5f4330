"""The Volt-Var control environment (the ``vvc`` crate's ``VvcEnv``).

**Observation** (float32, length ``3 n + m`` for ``n`` buses and ``m`` devices), raw
physical units, not normalised: the net active injection of every bus in MW, its net
reactive injection in MVAr (bus-row order; the slack's is the import from the grid),
every bus voltage magnitude in p.u., and the reactive power of every device in MVAr,
from an AC power flow of the step's scenario with the devices still at the previous
action. ``description["bus_numbers"]`` and ``description["device_buses"]`` name them.

**Action** (float32, length ``m``): each device's reactive power in MVAr, in the box
``[-q_max, q_max]`` of its rating; values outside are clipped, a wrong length or a
non-finite value raises :class:`GridError`.

**Reward** ``r = r_loss + c_v * r_violation`` (``c_v = 50`` unless given), with
``r_loss = -loss`` (MW) and ``r_violation = -sum_i [max(V_i - 1.05, 0) + max(0.95 - V_i,
0)]`` (p.u.), from the AC power flow of the executed action: exactly ``vvc``'s reward.

**Episode**: ``days`` days of the profile from ``first_day`` (96 steps a day), then
``truncated``; ``terminated`` is always False (nothing ends the feeder's day early).
The defaults are the paper's training period: days 0-299 of the built-in 401-day
profile.

**Info** after a step: ``reward_loss``, ``reward_violation`` (the components),
``loss_kw``, ``violation`` (p.u.), ``vmin_pu``, ``vmax_pu``, ``vm_pu`` (every bus's
voltage, p.u., of the power flow the reward came from), ``q_mvar`` (the executed,
clipped action), ``seed`` and ``profile_step`` (of the new state), and ``base_<name>``
for each base of ``bases``: the base action in the new state. After a reset: ``seed``,
``profile_step`` and the bases.

**Bases**: ``"mbo"`` (the OPF on the accurate network, the ideal reference), ``"ambo"``
(the OPF on a network with r and x scaled by ``rx_scale``, the paper's base policy) and
``"droop"`` (IEEE 1547-2018 Category B Volt-Var droop from each device's bus voltage).
``env.base_action(name)`` gives any of them on demand; ``bases=`` puts them into every
info. An OPF takes about a millisecond on the 33-bus feeder, a step without bases tens of
microseconds.
"""

from __future__ import annotations

import os
from typing import Any, Dict, Iterable, Optional, Sequence, Union

from ._core import GridError
from ._env import RustEnv, RustVectorEnv, _check_int, _to_json

PathLike = Union[str, "os.PathLike[str]"]


def _config(
    case: PathLike,
    days: int,
    first_day: int,
    devices: Union[PathLike, Sequence[Dict[str, Any]], None],
    profile: Optional[PathLike],
    c_v: Optional[float],
    rx_scale: Optional[float],
    noise: Optional[float],
    gen_scale_mw: Optional[float],
    bases: Iterable[str],
    droop_curve: Optional[Dict[str, Sequence[float]]],
) -> Dict[str, Any]:
    # The type here (NumPy integers are integers); the range in the Rust core, the one
    # check the CLI's configuration files pass too.
    days = _check_int("days", days, 0, 2**64 - 1)
    first_day = _check_int("first_day", first_day, 0, 2**64 - 1)
    if isinstance(bases, str):
        bases = [bases]
    cfg: Dict[str, Any] = {
        "case": os.fspath(case),
        "days": days,
        "first_day": first_day,
        "profile": None if profile is None else os.fspath(profile),
        "c_v": c_v,
        "rx_scale": rx_scale,
        "noise": noise,
        "gen_scale_mw": gen_scale_mw,
        "bases": list(bases),
        "devices": None,
        "devices_json": None,
        "droop_v_pu": None,
        "droop_q_per_s": None,
    }
    if devices is not None:
        if isinstance(devices, (str, os.PathLike)):
            cfg["devices"] = os.fspath(devices)
        else:
            cfg["devices_json"] = _to_json(list(devices), "devices")
    if droop_curve is not None:
        unknown = set(droop_curve) - {"v_pu", "q_per_s"}
        if unknown:
            raise GridError(f"droop_curve keys {sorted(unknown)}: expected v_pu and q_per_s")
        cfg["droop_v_pu"] = [float(x) for x in droop_curve.get("v_pu", ())] or None
        cfg["droop_q_per_s"] = [float(x) for x in droop_curve.get("q_per_s", ())] or None
    return cfg


class VoltVarEnv(RustEnv):
    """The Volt-Var control environment (see the module's documentation).

    ``case``: ``"case33bw"``, ``"case69"``, ``"case118zh"`` or a MATPOWER ``.m`` file;
    ``devices``: a TOML/JSON devices file or a list of dicts (``kind`` ``"IbEr"`` or
    ``"Svg"``, ``bus_number``, ``q_max_mvar``, ``p_max_mw``), required for a case that is
    not an embedded feeder; ``profile``: a load/generation CSV (columns ``load``, ``gen``;
    96 rows a day); ``noise`` and ``gen_scale_mw``: the scenario noise and IB-ER scale
    (both or neither; the paper's for an embedded feeder); ``rx_scale``: AMBO's factor;
    ``droop_curve``: ``{"v_pu": [4], "q_per_s": [4]}``. The same inputs, defaults and
    checks as ``vvc train``.
    """

    kind = "volt_var"

    def __init__(
        self,
        case: PathLike = "case33bw",
        seed: int = 0,
        *,
        days: int = 300,
        first_day: int = 0,
        devices: Union[PathLike, Sequence[Dict[str, Any]], None] = None,
        profile: Optional[PathLike] = None,
        c_v: Optional[float] = None,
        rx_scale: Optional[float] = None,
        noise: Optional[float] = None,
        gen_scale_mw: Optional[float] = None,
        bases: Iterable[str] = (),
        droop_curve: Optional[Dict[str, Sequence[float]]] = None,
        render_mode: Optional[str] = None,
    ):
        cfg = _config(
            case, days, first_day, devices, profile, c_v, rx_scale, noise, gen_scale_mw,
            bases, droop_curve,
        )
        super().__init__(cfg, seed=seed, render_mode=render_mode)


class VoltVarVectorEnv(RustVectorEnv):
    """``num_envs`` Volt-Var environments (the arguments of :class:`VoltVarEnv`),
    environment ``i`` with seed ``seed + i``, stepped on ``num_threads`` Rust threads
    (default: the cores this process may use)."""

    kind = "volt_var"

    def __init__(
        self,
        num_envs: int = 1,
        case: PathLike = "case33bw",
        seed: int = 0,
        *,
        days: int = 300,
        first_day: int = 0,
        devices: Union[PathLike, Sequence[Dict[str, Any]], None] = None,
        profile: Optional[PathLike] = None,
        c_v: Optional[float] = None,
        rx_scale: Optional[float] = None,
        noise: Optional[float] = None,
        gen_scale_mw: Optional[float] = None,
        bases: Iterable[str] = (),
        droop_curve: Optional[Dict[str, Sequence[float]]] = None,
        autoreset_mode: Any = "next_step",
        num_threads: Optional[int] = None,
        render_mode: Optional[str] = None,
    ):
        cfg = _config(
            case, days, first_day, devices, profile, c_v, rx_scale, noise, gen_scale_mw,
            bases, droop_curve,
        )
        super().__init__(
            cfg,
            num_envs,
            seed=seed,
            autoreset_mode=autoreset_mode,
            num_threads=num_threads,
            render_mode=render_mode,
        )
