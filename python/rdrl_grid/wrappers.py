"""The residual wrapper: any gymnasium agent learns a bounded correction of a base
policy's action, as in residual RL (the ``rdrl`` crate's ``ResidualMap``)."""

from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ._core import GridError
from ._env import _actions


class ResidualWrapper(gym.Wrapper):
    """The agent's action ``u`` in ``[-1, 1]^m`` is a residual on the base action ``a_b``
    of the current state; the environment executes

        a = clip(a_b + scale * (high - low) / 2 * u, low, high)

    (``scale`` is the paper's lambda, in ``(0, 1]``). With ``observe_base`` (default) the
    observation is ``concat(obs, a_b)``: the base action is part of the state the agent
    acts on, as in RDRL. ``info`` gains ``base_action``, ``residual`` and ``action``
    (what was executed). ``base`` is one of the environment's ``base_names`` (``"ambo"``,
    ``"mbo"``, ``"droop"`` for the Volt-Var environment).
    """

    def __init__(self, env: gym.Env, base: str = "ambo", scale: float = 0.5, observe_base: bool = True):
        super().__init__(env)
        names = getattr(env.unwrapped, "base_names", ())
        if base not in names:
            raise GridError(f"unknown base {base!r}: this environment has {list(names)}")
        scale = float(scale)
        if not (0.0 < scale <= 1.0):
            raise GridError(f"scale must be in (0, 1], got {scale}")
        space = env.action_space
        if not isinstance(space, spaces.Box):
            raise GridError("ResidualWrapper needs a Box action space")
        self.base = base
        self.scale = scale
        self.observe_base = bool(observe_base)
        self._low = space.low.astype(np.float32)
        self._high = space.high.astype(np.float32)
        self._delta = (np.float32(scale) * (self._high - self._low) / np.float32(2.0)).astype(np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=space.shape, dtype=np.float32)
        if self.observe_base:
            obs = env.observation_space
            self.observation_space = spaces.Box(
                np.concatenate([obs.low, self._low]).astype(np.float32),
                np.concatenate([obs.high, self._high]).astype(np.float32),
                dtype=np.float32,
            )
        self._base = np.zeros(space.shape, dtype=np.float32)

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        self._base = np.asarray(self.env.unwrapped.base_action(self.base), dtype=np.float32)
        if self.observe_base:
            return np.concatenate([obs, self._base]).astype(np.float32, copy=False)
        return obs

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        obs = self._observe(obs)
        info["base_action"] = self._base.copy()
        return obs, info

    def action(self, residual: Any) -> np.ndarray:
        """The executed action of ``residual`` in the current state."""
        u = np.clip(_actions(residual, "residual"), -1.0, 1.0)
        return np.clip(self._base + self._delta * u, self._low, self._high).astype(np.float32)

    def step(self, residual: Any) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        u = np.clip(_actions(residual, "residual"), -1.0, 1.0)
        base = self._base
        a = self.action(u)
        obs, reward, terminated, truncated, info = self.env.step(a)
        obs = self._observe(obs)
        info["base_action"] = base
        info["residual"] = u
        info["action"] = a
        return obs, reward, terminated, truncated, info
