"""Type stubs of the native module (PyO3); use the wrappers in ``activesense``."""

from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import numpy.typing as npt

__version__: str

def plan(source: str, is_path: bool, search: str, backend: str, top: int, deadline_s: Optional[float] = None) -> str: ...
def simulate(
    source: str,
    is_path: bool,
    policy: str,
    runs: int,
    steps: int,
    seed: int,
    backend: str,
    association: str,
    reacquire: bool,
    miss_steps: int,
    coverage_radius: float,
    gospa_cutoff: float,
) -> str: ...
def tactile(
    source: str,
    is_path: bool,
    model_json: str,
    contacts: int,
    strategy: str,
    trials: int,
    seed: int,
    backend: str,
) -> str: ...
def devices() -> str: ...

class Engine:
    def __init__(self, source: str, is_path: bool, backend: str) -> None: ...
    def plan(self, search: str, top: int, deadline_s: Optional[float] = None) -> Dict[str, Any]: ...
    def scenario_json(self) -> str: ...
    def backend(self) -> Tuple[str, str]: ...
    def fallback(self) -> Optional[str]: ...
    def candidate_counts(self) -> List[int]: ...
    def score_batch(self, placements: npt.NDArray[np.integer], components: bool = False) -> List[npt.NDArray[np.float64]]: ...
    def candidates(self, sensor: int) -> npt.NDArray[np.float64]: ...
    def allowed(self, sensor: int) -> npt.NDArray[np.uint32]: ...
