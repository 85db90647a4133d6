"""activesense: where to put sensors so that what they measure next is worth the most.

Mukai & Ishikawa's active sensing for multisensor fusion, from Python. The
engine is the Rust library (``cpu``: multi-threaded f64; ``gpu``: WGSL
compute shaders; ``reference``: faer), so a placement costs nanoseconds.

>>> import activesense
>>> plan = activesense.plan("scenarios/paper_tracking.json", search="exhaustive")
>>> plan["placement"], plan["evaluated"]  # doctest: +SKIP
([.., ..], 531441)

A scenario is a path to a JSON file (SPEC 1.6 for tracking, SPEC 2 for
tactile) or a dict in the same format. A bad scenario raises ``ValueError``
with the field-path message of the command line, e.g.
``objects[0].covariance: not positive definite``.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np


def _quiet_mesa() -> None:
    """Give Mesa's Vulkan loader a private ``XDG_RUNTIME_DIR`` when none is set.

    Mesa probes window systems when a gpu ``Engine`` opens an adapter and
    prints a bare ``error: XDG_RUNTIME_DIR is invalid or not set`` without
    one, which reads like an error of ours; compute needs no display. The
    command line does the same (``activesense-runtime-$USER`` in the
    temporary directory, mode 0700). Set here, before the native module
    loads, while the interpreter's environment is still its own.
    """
    if os.environ.get("XDG_RUNTIME_DIR"):
        return
    import tempfile

    user = os.environ.get("USER") or "user"
    path = os.path.join(tempfile.gettempdir(), f"activesense-runtime-{user}")
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        os.chmod(path, 0o700)
    except OSError:
        return
    os.environ["XDG_RUNTIME_DIR"] = path


_quiet_mesa()

from . import _native  # noqa: E402

__all__ = ["plan", "Engine", "simulate", "tactile", "devices", "__version__"]
__version__: str = _native.__version__

Scenario = Union[str, "os.PathLike[str]", Dict[str, Any]]


def _jsonable(value: Any) -> Any:
    """numpy arrays and scalars (anything with ``tolist``) as JSON lists and
    numbers, so a table's arrays can be given as numpy arrays."""
    tolist = getattr(value, "tolist", None)
    if callable(tolist):
        return tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _source(scenario: Scenario) -> Tuple[str, bool]:
    """(text or path, is_path) for the native module: a scenario or a
    placement table (``"kind": "tables"``, SPEC 4.6), whose arrays may be
    numpy arrays of the shapes of the file."""
    if isinstance(scenario, dict):
        return json.dumps(scenario, default=_jsonable), False
    if isinstance(scenario, (str, os.PathLike)):
        return os.fspath(scenario), True
    raise TypeError(f"scenario: expected a path or a dict, got {type(scenario).__name__}")


def plan(
    scenario: Scenario,
    search: str = "greedy",
    backend: str = "auto",
    top: int = 1,
    deadline: Optional[float] = None,
) -> Dict[str, Any]:
    """Plans the next placement of every sensor.

    ``search``: ``greedy`` (the paper's), ``refine``, ``exact`` (branch and
    bound, the optimum) or ``exhaustive``. ``backend``: ``auto`` (a hardware
    GPU if any, else ``cpu``), ``gpu``, ``cpu`` or ``reference``. Returns the
    keys of ``activesense plan --json``: ``search``, ``backend``, ``score``,
    ``ln_e_all``, ``e_assoc``, ``upper_bound`` (certified: no placement
    scores more), ``gap`` (``(upper_bound - score) / |upper_bound|``),
    ``optimal``, ``placement`` (a candidate index per sensor),
    ``evaluated`` (placements decided, by a bound or a score), ``scored``
    (those whose score was computed), ``seconds``, ``unsafe_sensors`` (the sensors with no
    association-safe candidate under ``score.form: "constrained"``, SPEC
    1.7; empty otherwise) and, when ``top > 1``, ``top``.

    ``deadline`` (seconds; ``refine`` and ``exact`` only) makes the search
    anytime: it returns by then with the best placement found, the bound and
    the gap (``plan --deadline``).
    """
    text, is_path = _source(scenario)
    return json.loads(_native.plan(text, is_path, search, backend, _whole("top", top), _seconds(deadline)))


_U64_MAX = 2**64 - 1


def _whole(name: str, value: Any, low: int = 0, high: int = _U64_MAX) -> int:
    """``value`` as an int in ``[low, high]``: a ``TypeError`` naming ``name``
    for anything but an integer (``True`` and ``1.7`` included), a
    ``ValueError`` naming it when out of range."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name}: expected an integer, got {type(value).__name__} {value!r}")
    v = int(value)
    if not low <= v <= high:
        raise ValueError(f"{name}: must be an integer from {low} to {high}, got {v}")
    return v


def _real(name: str, value: Any) -> float:
    """``value`` as a positive finite float: a ``TypeError`` naming ``name``
    for a non-number (``True`` included), a ``ValueError`` for one out of range."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name}: expected a number, got {type(value).__name__} {value!r}")
    try:
        v = float(value)
    except OverflowError:
        raise ValueError(f"{name}: must be positive and finite, got {value}") from None
    if not (v > 0.0 and math.isfinite(v)):
        raise ValueError(f"{name}: must be positive and finite, got {v}")
    return v


def _seconds(deadline: Optional[float]) -> Optional[float]:
    """A deadline in seconds (``None``: none); ``bool`` is no number of seconds."""
    if deadline is None:
        return None
    if isinstance(deadline, (bool, np.bool_)) or not isinstance(deadline, (int, float, np.integer, np.floating)):
        raise TypeError(f"deadline: expected a number of seconds, got {type(deadline).__name__} {deadline!r}")
    try:
        return float(deadline)
    except OverflowError:
        raise ValueError(f"deadline: must be a number of seconds in [0, 3.2e7], got {deadline}") from None


class Engine:
    """A tracking scenario prepared once (predictions and the stage-1
    table) on one backend, for many plans and batch scoring."""

    def __init__(self, scenario: Scenario, backend: str = "auto") -> None:
        text, is_path = _source(scenario)
        self._native = _native.Engine(text, is_path, backend)
        self._backend = backend

    def __reduce__(self) -> Tuple[Any, Tuple[str, str]]:
        """Pickles by its scenario (as the engine holds it, JSON, floats
        exact) and the backend asked for, so that multiprocessing, Dask and Ray
        can ship an engine: the receiving process prepares it again (``auto``
        choosing there)."""
        return (_engine_from_json, (self._native.scenario_json(), self._backend))

    @property
    def backend(self) -> str:
        """The backend's name (``cpu``, ``gpu`` or ``reference``)."""
        return self._native.backend()[0]

    @property
    def fallback(self) -> Optional[str]:
        """Why ``auto`` chose ``cpu``, if it did."""
        return self._native.fallback()

    @property
    def candidate_counts(self) -> List[int]:
        """Candidates per sensor."""
        return list(self._native.candidate_counts())

    def plan(self, search: str = "greedy", top: int = 1, deadline: Optional[float] = None) -> Dict[str, Any]:
        """Like :func:`plan`, on this engine's prepared scenario."""
        return self._native.plan(search, _whole("top", top), _seconds(deadline))

    def score_batch(self, placements: np.ndarray, components: bool = False) -> Any:
        """The score ``I`` (SPEC 1.4) of each row of an ``(n, M)`` integer
        array of candidate indices, as an ``(n,)`` float64 array; with
        ``components=True`` a dict of three such arrays, ``score``,
        ``ln_e_all`` and ``e_assoc`` (only what is asked for is computed).

        A C-contiguous ``uint32`` array is read in place; other integer
        arrays are converted (checking the range). The GIL is released while
        scoring. An index out of range raises ``ValueError``. Every row is
        scored, allowed or not (under ``score.form: "constrained"`` the score
        is ``ln E_all``); :meth:`allowed` says which candidates are feasible.
        """
        a = np.asarray(placements)
        if a.ndim != 2:
            raise ValueError(f"placements: expected a 2-D array of shape (n, M), got {a.ndim} dimensions")
        if a.dtype.kind not in "iu":
            raise ValueError(f"placements: expected integer candidate indices, got dtype {a.dtype}")
        if a.dtype not in (np.uint32, np.int64, np.int32):
            # Range-checked in its own dtype (a uint64 past 2^63 would wrap
            # negative as int64), then narrowed.
            lo, hi = (int(a.min()), int(a.max())) if a.size else (0, 0)
            if lo < 0 or hi > np.iinfo(np.uint32).max:
                raise ValueError(f"placements: candidate index {lo if lo < 0 else hi} is out of range")
            a = a.astype(np.uint32)
        if not isinstance(components, (bool, np.bool_)):
            raise TypeError(f"components: expected True or False, got {type(components).__name__} {components!r}")
        cols = self._native.score_batch(a, bool(components))
        if components:
            return dict(zip(("score", "ln_e_all", "e_assoc"), cols))
        return cols[0]

    def candidates(self, sensor: int) -> np.ndarray:
        """The ``(C, 3)`` joint vectors of ``sensor``'s candidates, in index order."""
        return self._native.candidates(_whole("sensor", sensor))

    def allowed(self, sensor: int) -> np.ndarray:
        """The sorted ``uint32`` candidate indices ``sensor`` may take: all of
        them, or under ``score.form: "constrained"`` its association-safe ones
        (all again when none is safe; SPEC 1.7)."""
        return self._native.allowed(_whole("sensor", sensor))


def _engine_from_json(text: str, backend: str) -> Engine:
    """The engine a pickle of :class:`Engine` holds."""
    engine = Engine.__new__(Engine)
    engine._native = _native.Engine(text, False, backend)
    engine._backend = backend
    return engine


def simulate(
    scenario: Scenario,
    policy: str = "all",
    runs: int = 20,
    steps: int = 200,
    seed: int = 1,
    backend: str = "auto",
    association: str = "jpda",
    reacquire: bool = True,
    miss_steps: int = 2,
    coverage_radius: float = 0.05,
    gospa_cutoff: float = 0.1,
) -> Dict[str, Any]:
    """The closed tracking loop of paper Section IV (what ``activesense
    simulate --json`` prints, without the files): per policy (``fixed``,
    ``random``, ``greedy``, ``exhaustive``, ``exact``, ``truth`` or
    ``all``), ``mean_d``, ``median_d``, ``association_errors``,
    ``lost_tracks``, and the metrics of tracking that lasts:
    ``coverage_own``, ``coverage_any``, ``gospa`` (p = 2, α = 2, cutoff
    ``gospa_cutoff``) with ``gospa_parts`` and ``gospa_by_quarter``,
    ``declared_losses``, ``reacquisitions``, ``object_losses`` and
    ``identity_switches``. The tracker matches detections to tracks by
    ``association``: ``jpda`` (joint probabilistic data association: each
    track hedged between the detections in its gate, the default),
    ``global`` (least total Mahalanobis distance), ``nearest`` (smallest
    distance first) or ``truth`` (each detection to its own object's track,
    a bound for studies). With ``reacquire``
    (the default) it declares a track lost after ``miss_steps`` steps
    predicted in view without a detection, and searches for it;
    ``reacquire=False`` is the paper's loop of Fig. 2."""
    text, is_path = _source(scenario)
    if not isinstance(reacquire, (bool, np.bool_)):
        raise TypeError(f"reacquire: expected True or False, got {type(reacquire).__name__} {reacquire!r}")
    return json.loads(
        _native.simulate(
            text,
            is_path,
            policy,
            _whole("runs", runs),
            _whole("steps", steps),
            _whole("seed", seed),
            backend,
            association,
            bool(reacquire),
            _whole("miss_steps", miss_steps, 1, 2**32 - 1),
            _real("coverage_radius", coverage_radius),
            _real("gospa_cutoff", gospa_cutoff),
        )
    )


def tactile(
    scenario: Scenario,
    contacts: int = 2,
    strategy: str = "all",
    trials: int = 200,
    seed: int = 1,
    backend: str = "auto",
) -> Dict[str, Any]:
    """Visual–tactile trials of paper Section V (what ``activesense tactile
    --json`` prints, without the files). A dict scenario carries its model
    inline, or names a model file (read relative to the working directory)."""
    text, is_path = _source(scenario)
    model = "{}"
    if not is_path and isinstance(scenario.get("model"), str):  # type: ignore[union-attr]
        with open(scenario["model"], encoding="utf-8") as f:  # type: ignore[index]
            model = f.read()
    return json.loads(
        _native.tactile(
            text,
            is_path,
            model,
            _whole("contacts", contacts),
            strategy,
            _whole("trials", trials),
            _whole("seed", seed),
            backend,
        )
    )


def devices() -> List[Dict[str, Any]]:
    """The GPU adapters wgpu sees (what ``activesense devices --json`` prints)."""
    return json.loads(_native.devices())
