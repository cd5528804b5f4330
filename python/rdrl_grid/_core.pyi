"""Type stubs of the native module ``rdrl_grid._core`` (Rust, PyO3)."""

from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import numpy.typing as npt

KINDS: List[str]

class GridError(ValueError):
    """An error of the Rust core, with its whole message (file, line, field)."""

class CoreEnv:
    def __init__(self, kind: str, config_json: str, seed: int) -> None: ...
    def spec(self) -> Dict[str, Any]: ...
    def reset(self, seed: Optional[int] = None) -> Tuple[npt.NDArray[np.float32], Dict[str, Any]]: ...
    def step(
        self, action: npt.NDArray[np.float32]
    ) -> Tuple[npt.NDArray[np.float32], float, bool, bool, Dict[str, Any]]: ...
    def base_action(self, name: str) -> npt.NDArray[np.float32]: ...
    def state(self) -> Dict[str, Any]: ...

class CoreVectorEnv:
    def __init__(
        self, kind: str, config_json: str, seeds: Sequence[int], autoreset: str, threads: int
    ) -> None: ...
    def spec(self) -> Dict[str, Any]: ...
    def reset(
        self, seeds: Sequence[Optional[int]], mask: Optional[Sequence[bool]] = None
    ) -> Tuple[npt.NDArray[np.float32], Dict[str, Any]]: ...
    def step(
        self, actions: npt.NDArray[np.float32]
    ) -> Tuple[
        npt.NDArray[np.float32],
        npt.NDArray[np.float64],
        npt.NDArray[np.bool_],
        npt.NDArray[np.bool_],
        Dict[str, Any],
        Optional[Tuple[npt.NDArray[np.bool_], npt.NDArray[np.float32], Dict[str, Any]]],
    ]: ...
    def base_actions(self, name: str) -> npt.NDArray[np.float32]: ...
    def state(self, index: int) -> Dict[str, Any]: ...

def powerflow(
    case: str = "case33bw",
    load_multiplier: Optional[Sequence[float]] = None,
    tolerance: Optional[float] = None,
    max_iterations: Optional[int] = None,
) -> Dict[str, Any]: ...
def opf(
    case: str = "case33bw",
    scenario_path: Optional[str] = None,
    scenario_json: Optional[str] = None,
    model: str = "accurate",
    rx_scale: Optional[float] = None,
    devices: Optional[str] = None,
    devices_json: Optional[str] = None,
) -> Dict[str, Any]: ...
