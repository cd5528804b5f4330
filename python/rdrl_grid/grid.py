"""``powerflow`` and ``opf``: the ``vvc powerflow --json`` and ``vvc opf --json``
commands as functions returning dicts, with NumPy arrays for the per-bus and per-device
values."""

from __future__ import annotations

import os
from typing import Any, Dict, Optional, Sequence, Union

from . import _core
from ._env import _to_json

PathLike = Union[str, "os.PathLike[str]"]


def powerflow(
    case: PathLike = "case33bw",
    *,
    load_multiplier: Optional[Sequence[float]] = None,
    tolerance: Optional[float] = None,
    max_iterations: Optional[int] = None,
) -> Dict[str, Any]:
    """The AC power flow (Newton-Raphson, flat start) of ``case`` (an embedded feeder or
    a MATPOWER file) at its nominal loads, or with bus ``i``'s load multiplied by
    ``load_multiplier[i]`` (bus-row order).

    Returns ``case``, ``n_bus``, ``iterations``, ``mismatch_pu``, ``p_loss_kw``,
    ``q_loss_kvar``, ``vmin_pu``/``vmin_bus``, ``vmax_pu``/``vmax_bus``, ``solve_us`` and
    the arrays ``bus`` (MATPOWER numbers), ``vm_pu``, ``va_deg``, ``p_inj_mw``,
    ``q_inj_mvar`` (per bus), ``p_from_mw``, ``q_from_mvar``, ``p_loss_branch_kw`` (per
    branch row)."""
    lm = None if load_multiplier is None else [float(x) for x in load_multiplier]
    return _core.powerflow(os.fspath(case), lm, tolerance, max_iterations)


def opf(
    case: PathLike = "case33bw",
    scenario: Union[PathLike, Dict[str, Sequence[float]], None] = None,
    *,
    model: str = "accurate",
    rx_scale: Optional[float] = None,
    devices: Union[PathLike, Sequence[Dict[str, Any]], None] = None,
) -> Dict[str, Any]:
    """The model-based base policy for one scenario: the DistFlow SOCP OPF on the
    accurate network (``model="accurate"``, MBO) or on the one with branch r and x
    scaled by ``rx_scale`` (``"approximate"``, AMBO), and the AC power flow of its
    action on the accurate network.

    ``scenario``: ``{"load_multiplier": [one per bus], "der_p_mw": [one per IB-ER]}`` or
    the path of such a JSON file; nominal loads and zero IB-ER output without it.
    ``devices``: as for :class:`VoltVarEnv`. Returns the fields of ``vvc opf --json``:
    ``q_mvar`` and ``device_buses`` as arrays, ``loss_kw``, ``violation``,
    ``objective_mw``, voltages, the model's and fictitious losses, ``path`` (how the
    solution was obtained, as JSON text), ``solves``, ``iterations``, ``solve_ms``."""
    scenario_path = scenario_json = None
    if isinstance(scenario, (str, os.PathLike)):
        scenario_path = os.fspath(scenario)
    elif scenario is not None:
        scenario_json = _to_json({k: [float(x) for x in v] for k, v in dict(scenario).items()}, "scenario")
    devices_path = devices_json = None
    if isinstance(devices, (str, os.PathLike)):
        devices_path = os.fspath(devices)
    elif devices is not None:
        devices_json = _to_json(list(devices), "devices")
    return _core.opf(
        os.fspath(case), scenario_path, scenario_json, model, rx_scale, devices_path, devices_json
    )
