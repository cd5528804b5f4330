"""Grid environments for gymnasium on a Rust core.

``VoltVarEnv`` is the Volt-Var control environment of *Residual Deep Reinforcement
Learning for Inverter-based Volt-Var Control* (the ``vvc`` crate's ``VvcEnv``): an AC
power flow in tens of microseconds, the paper's 33-, 69- and 118-bus feeders and its
load/generation profile built in, and the exact OPF baselines (MBO, AMBO) and the IEEE
1547 droop available as base actions of every step. ``VoltVarVectorEnv`` steps N of
them on Rust threads with the GIL released; ``ResidualWrapper`` turns any of them into
a residual task for any gymnasium agent; ``BatteryDispatchEnv`` is the battery-dispatch
task of the ``ess`` crate (RL-ADN's 34-node feeder) with its MPC base; ``powerflow`` and ``opf`` are the ``vvc
powerflow`` and ``vvc opf`` commands as functions.

Every error of the Rust core is raised as :class:`GridError` (a ``ValueError``) with
its whole message, naming the file, line and field at fault.
"""

from ._core import GridError
from ._env import MAX_NUM_ENVS, MAX_NUM_THREADS, RustEnv, RustVectorEnv
from .grid import opf, powerflow
from .volt_var import VoltVarEnv, VoltVarVectorEnv
from .battery import BatteryDispatchEnv, BatteryDispatchVectorEnv
from .wrappers import ResidualWrapper
from .registration import register_envs

__all__ = [
    "GridError",
    "MAX_NUM_ENVS",
    "MAX_NUM_THREADS",
    "RustEnv",
    "RustVectorEnv",
    "VoltVarEnv",
    "VoltVarVectorEnv",
    "BatteryDispatchEnv",
    "BatteryDispatchVectorEnv",
    "ResidualWrapper",
    "powerflow",
    "opf",
    "register_envs",
]
__version__ = "0.1.0"

register_envs()
