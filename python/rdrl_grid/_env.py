"""The generic gymnasium classes over the Rust core: one environment, and N vectorised.

A new kind of environment is a Rust module implementing ``GymEnv`` (``python/src``) and
a subclass of these two classes that sets ``kind`` and turns its keyword arguments into
the JSON configuration the Rust side reads (see ``volt_var.py``).
"""

from __future__ import annotations

import json
import math
from typing import Any, ClassVar, Dict, List, Optional, Sequence, Tuple, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils import batch_space

from . import _core
from ._core import GridError

try:  # gymnasium >= 1.1
    from gymnasium.vector import AutoresetMode
except ImportError:  # pragma: no cover - gymnasium 1.0
    AutoresetMode = None  # type: ignore[assignment,misc]


#: Most environments one vector environment holds (each owns a power flow and its data).
MAX_NUM_ENVS = 4096
#: Most Rust threads one vector environment starts.
MAX_NUM_THREADS = 256


def _check_int(name: str, value: Any, lo: int, hi: int) -> int:
    """``value`` as an ``int`` in ``lo..=hi``, or a ``GridError`` naming ``name`` and the
    value (booleans, floats and other types are refused, not rounded)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise GridError(f"{name} must be an integer in {lo}..={hi}, got {value!r}")
    value = int(value)
    if not lo <= value <= hi:
        raise GridError(f"{name} must be an integer in {lo}..={hi}, got {value}")
    return value


def _check_seed(seed: Any) -> int:
    return _check_int("seed", seed, 0, 2**64 - 1)


def _non_finite(value: Any, path: str) -> Optional[Tuple[str, Any]]:
    """The first non-finite number in ``value`` (nested dicts and lists) and its path."""
    if isinstance(value, (float, np.floating)) and not math.isfinite(float(value)):
        return path, value
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return _non_finite(value.item(), path)
    if isinstance(value, dict):
        items = ((f"{path}.{k}" if path else str(k), v) for k, v in value.items())
    elif isinstance(value, (list, tuple, np.ndarray)):
        items = ((f"{path}[{i}]", v) for i, v in enumerate(value))
    else:
        return None
    for p, v in items:
        found = _non_finite(v, p)
        if found is not None:
            return found
    return None


def _to_json(value: Any, what: str) -> str:
    """``value`` as the JSON the Rust core reads; a NaN or infinity (which JSON cannot
    carry) is a ``GridError`` naming its field, and NumPy scalars and arrays are
    plain numbers and lists."""
    found = _non_finite(value, "")
    if found is not None:
        path, v = found
        raise GridError(f"{what}: {path} = {v}: must be a finite number")

    def plain(o: Any) -> Any:
        if isinstance(o, (np.generic, np.ndarray)):
            return o.tolist()
        raise GridError(f"{what}: a value of type {type(o).__name__} is not a number, text or list")

    return json.dumps(value, allow_nan=False, default=plain)


def _actions(value: Any, what: str) -> np.ndarray:
    """``value`` as float32, refusing complex numbers (numpy would drop the imaginary part
    with only a warning) and non-numeric arrays."""
    a = np.asarray(value)
    if np.iscomplexobj(a):
        raise GridError(f"{what} of complex dtype {a.dtype}: expected real numbers")
    if a.dtype.kind not in "biuf":
        raise GridError(f"{what} of dtype {a.dtype}: expected real numbers")
    return a.astype(np.float32, copy=False)


def _spaces(spec: Dict[str, Any]) -> Tuple[spaces.Box, spaces.Box]:
    obs = spaces.Box(-np.inf, np.inf, shape=(int(spec["obs_dim"]),), dtype=np.float32)
    act = spaces.Box(
        np.asarray(spec["act_lo"], dtype=np.float32),
        np.asarray(spec["act_hi"], dtype=np.float32),
        dtype=np.float32,
    )
    return obs, act


class RustEnv(gym.Env):
    """A ``gymnasium.Env`` on one Rust environment of kind ``kind``.

    ``reset(seed=s)`` starts an episode of scenario seed ``s``, and its observations
    depend on ``s`` alone (the power flow starts flat). ``reset()`` without a seed uses
    the constructor's seed for the first episode and then a new seed drawn from the last
    one, so a sequence of episodes is reproducible from the constructor's seed.
    """

    metadata: ClassVar[Dict[str, Any]] = {"render_modes": []}
    kind: ClassVar[str] = ""

    def __init__(self, config: Dict[str, Any], seed: int = 0, render_mode: Optional[str] = None):
        if render_mode is not None:
            raise GridError(f"render_mode {render_mode!r}: this environment does not render")
        self.render_mode = None
        self._core = _core.CoreEnv(self.kind, _to_json(config, "configuration"), _check_seed(seed))
        spec = self._core.spec()
        self.observation_space, self.action_space = _spaces(spec)
        self.episode_steps: Optional[int] = spec["episode_steps"]
        self.base_names: Tuple[str, ...] = tuple(spec["bases"])
        self.description: Dict[str, Any] = dict(spec["description"])

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        seed = None if seed is None else _check_seed(seed)
        super().reset(seed=seed)
        if options:
            raise GridError(f"reset options {sorted(options)}: none are accepted")
        return self._core.reset(seed)

    def step(self, action: Any) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        a = _actions(action, "action")
        if a.ndim != 1:
            raise GridError(
                f"action of shape {a.shape}: expected a vector of shape {self.action_space.shape}"
            )
        return self._core.step(a)

    def base_action(self, name: str) -> np.ndarray:
        """The action (float32, in the action's units) of base policy ``name`` (one of
        ``base_names``) in the current state."""
        return self._core.base_action(name)

    def state(self) -> Dict[str, Any]:
        """What the current state is made of (for the Volt-Var environment: scenario
        seed, profile step, load multipliers, IB-ER active powers)."""
        return self._core.state()


_MODES = {
    "next_step": "next_step",
    "nextstep": "next_step",
    "same_step": "same_step",
    "samestep": "same_step",
    "disabled": "disabled",
}
_MODE_ENUM = {"next_step": "NEXT_STEP", "same_step": "SAME_STEP", "disabled": "DISABLED"}


def _autoreset_name(mode: Any) -> str:
    """``AutoresetMode.NEXT_STEP`` (its value ``"NextStep"``) or ``"next_step"`` ->
    ``"next_step"``, and so on."""
    name = str(getattr(mode, "value", mode)).lower()
    if name not in _MODES:
        raise GridError(
            f"autoreset_mode {mode!r}: expected AutoresetMode.NEXT_STEP, SAME_STEP or DISABLED"
        )
    return _MODES[name]


class RustVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` Rust environments of kind ``kind`` stepped together on ``num_threads``
    Rust threads with the GIL released (a ``gymnasium.vector.VectorEnv``).

    Environment ``i`` is exactly the single environment built with seed ``seed + i``:
    the same observations, rewards and infos, bit for bit. ``autoreset_mode`` is
    gymnasium's: ``NEXT_STEP`` (default; the step after an episode's last one resets
    that environment, ignoring its action and returning reward 0), ``SAME_STEP`` (the
    last step resets at once; its observation and info are in ``info["final_obs"]`` and
    ``info["final_info"]``) or ``DISABLED`` (``reset(options={"reset_mask": m})``).
    Infos are in gymnasium's vector form: an array per key over the environments, and
    a boolean mask ``_key`` of the environments that have it.
    """

    metadata: ClassVar[Dict[str, Any]] = {"render_modes": []}
    kind: ClassVar[str] = ""

    def __init__(
        self,
        config: Dict[str, Any],
        num_envs: int,
        seed: int = 0,
        autoreset_mode: Any = "next_step",
        num_threads: Optional[int] = None,
        render_mode: Optional[str] = None,
    ):
        if render_mode is not None:
            raise GridError(f"render_mode {render_mode!r}: this environment does not render")
        self.num_envs = _check_int("num_envs", num_envs, 1, MAX_NUM_ENVS)
        seed = _check_seed(seed)
        if seed + self.num_envs - 1 >= 2**64:
            raise GridError(
                f"seed {seed} with num_envs {self.num_envs}: the last environment's seed "
                f"seed + num_envs - 1 would pass 2**64 - 1"
            )
        mode = _autoreset_name(autoreset_mode)
        if num_threads is None:
            import os

            cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
            num_threads = min(cores, MAX_NUM_THREADS)
        else:
            num_threads = _check_int("num_threads", num_threads, 1, MAX_NUM_THREADS)
        self._core = _core.CoreVectorEnv(
            self.kind,
            _to_json(config, "configuration"),
            [seed + i for i in range(self.num_envs)],
            mode,
            int(num_threads),
        )
        spec = self._core.spec()
        self.single_observation_space, self.single_action_space = _spaces(spec)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.episode_steps: Optional[int] = spec["episode_steps"]
        self.base_names: Tuple[str, ...] = tuple(spec["bases"])
        self.description: Dict[str, Any] = dict(spec["description"])
        self.render_mode = None
        self.metadata = dict(type(self).metadata)
        self.metadata["autoreset_mode"] = (
            getattr(AutoresetMode, _MODE_ENUM[mode]) if AutoresetMode is not None else mode
        )
        self._obs = np.zeros(self.observation_space.shape, dtype=np.float32)

    def reset(
        self,
        *,
        seed: Union[int, Sequence[Optional[int]], None] = None,
        options: Optional[Dict[str, Any]] = None,
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        n = self.num_envs
        if seed is None:
            seeds: List[Optional[int]] = [None] * n
        elif isinstance(seed, (int, np.integer, bool, np.bool_, float, str, bytes)):
            first = _check_seed(seed)  # raises for all but a non-negative integer
            seeds = [_check_seed(first + i) for i in range(n)]
        else:
            seeds = [None if s is None else _check_seed(s) for s in seed]
            if len(seeds) != n:
                raise GridError(f"{len(seeds)} seeds for {n} environments")
        super().reset(seed=seeds[0] if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) else None)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise GridError(f"reset options {sorted(options)}: only reset_mask is accepted")
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (n,):
                raise GridError(f"reset_mask of shape {mask.shape}: expected ({n},)")
        obs, info = self._core.reset(seeds, None if mask is None else mask.tolist())
        if mask is not None:
            obs[~mask] = self._obs[~mask]
        self._obs = obs
        return obs, info

    def step(
        self, actions: Any
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        a = _actions(actions, "actions")
        obs, rewards, terminations, truncations, info, final = self._core.step(a)
        if final is not None:
            mask, final_obs, final_info = final
            objs = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(mask):
                objs[i] = final_obs[i]
            info["final_obs"] = objs
            info["_final_obs"] = mask
            info["final_info"] = final_info
            info["_final_info"] = mask
        self._obs = obs
        return obs, rewards, terminations, truncations, info

    def base_actions(self, name: str) -> np.ndarray:
        """The actions ``(num_envs, m)`` of base policy ``name`` in every environment's
        current state."""
        return self._core.base_actions(name)

    def state(self, index: int) -> Dict[str, Any]:
        """What environment ``index``'s current state is made of."""
        return self._core.state(_check_int("index", index, 0, self.num_envs - 1))
