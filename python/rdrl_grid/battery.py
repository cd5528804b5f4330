"""The battery-dispatch environment (the ``ess`` crate's ``EssEnv``): five batteries on
RL-ADN's 34-node feeder, one day of 96 fifteen-minute slots per episode, an AC power
flow at every step, on the embedded 169 days of load, PV and price.

**Observation** (float32, 45 values), normalised as ``ess`` defines it: the net load of
the 33 load buses (MW / 0.5), each battery's state of charge scaled to ``[0, 1]`` over
its limits, the price (EUR/MWh / 100), the slot (``t / 95``) and the no-battery voltage at
the battery buses (``(V - 1) / 0.05``).

**Action** (float32, 5 values): each battery's charging power in kW, in
``[-power_max_kw, power_max_kw]``; the environment clamps it further to the power that
keeps every state of charge within its limits after the step (``info["bounds_lo_kw"]``,
``info["bounds_hi_kw"]`` give those bounds for the next step).

**Reward** ``r = saving_eur + voltage``: the saving (EUR) of the substation import against
the same slot without batteries, ``price * 0.25 h * (P0_sub - P_sub)``, and RL-ADN's
voltage penalty form ``2000 * sum_b min(0, 0.05 - |1 - V_b|)`` (EUR) at the battery buses
(RL-ADN's weight of 100 in its normalised units is about 1,940 EUR; ``ess::env::PENALTY``).
This is RL-ADN's task (``ess --task rl-adn``). The day ends after slot 95 as a terminal
state (``terminated=True``).

**Days**: ``days="train"`` (default; RL-ADN's split), ``"test"`` or ``"all"``, drawn by
``order="random"`` (seeded by ``reset``'s seed, with replacement) or ``"in_order"``.

**Info** after a step: ``reward_saving_eur``, ``reward_voltage``, ``power_kw`` (executed),
``import_mw``, ``import0_mw`` (without batteries), ``price_eur_mwh``, ``vm_pu``, and of the
new state ``day``, ``date``, ``slot``, ``energy_kwh``, the bounds, and ``base_mpc`` with
``bases=["mpc"]``: the action of the MPC base (LinDistFlow over the rest of the day inside a band narrowed by
0.005 p.u., with the training-mean forecast; ``forecast="perfect"`` for perfect
foresight).
"""

from __future__ import annotations

from typing import Any, Iterable, Optional

from ._env import RustEnv, RustVectorEnv


def _config(days: str, order: str, forecast: str, bases: Iterable[str]):
    if isinstance(bases, str):
        bases = [bases]
    return {"days": days, "order": order, "forecast": forecast, "bases": list(bases)}


class BatteryDispatchEnv(RustEnv):
    """The battery-dispatch environment (see the module's documentation)."""

    kind = "battery"

    def __init__(
        self,
        seed: int = 0,
        *,
        days: str = "train",
        order: str = "random",
        forecast: str = "training_mean",
        bases: Iterable[str] = (),
        render_mode: Optional[str] = None,
    ):
        super().__init__(_config(days, order, forecast, bases), seed=seed, render_mode=render_mode)


class BatteryDispatchVectorEnv(RustVectorEnv):
    """``num_envs`` battery-dispatch environments (the arguments of
    :class:`BatteryDispatchEnv`), environment ``i`` with seed ``seed + i``."""

    kind = "battery"

    def __init__(
        self,
        num_envs: int = 1,
        seed: int = 0,
        *,
        days: str = "train",
        order: str = "random",
        forecast: str = "training_mean",
        bases: Iterable[str] = (),
        autoreset_mode: Any = "next_step",
        num_threads: Optional[int] = None,
        render_mode: Optional[str] = None,
    ):
        super().__init__(
            _config(days, order, forecast, bases),
            num_envs,
            seed=seed,
            autoreset_mode=autoreset_mode,
            num_threads=num_threads,
            render_mode=render_mode,
        )
