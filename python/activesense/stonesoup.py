"""Stone Soup on top of activesense: a ``SensorManager`` that plans with the
placement tables of SPEC 4, and a ``RewardFunction`` that computes the same
score through Stone Soup's own extended Kalman updates.

Imported only where Stone Soup is installed (``import activesense.stonesoup``).

Each action combination of a sensor is a candidate: the sensor is copied,
given the actions and moved to the planning time, and its measurement model
is linearised at each track's prediction (``jacobian``, ``covar``,
``function``); ``is_detectable`` decides ``visible``; the measurement
components Stone Soup returns as angles are angular. The table then goes to
activesense's searches: ``exact`` (the default, with its certified bound),
``exhaustive``, ``refine`` or ``greedy``.

Sensors of any number of measurement components are planned (a
bearing-range radar's entries have rank two, SPEC 4), on every backend.
"""

from __future__ import annotations

import copy
import itertools
import math
from typing import Any, Dict, List, Sequence, Tuple

import numpy as np
from stonesoup.base import Property
from stonesoup.predictor.kalman import KalmanPredictor
from stonesoup.sensormanager.base import SensorManager
from stonesoup.sensormanager.reward import RewardFunction
from stonesoup.types.angle import Angle
from stonesoup.types.groundtruth import GroundTruthState

from . import plan as _plan

__all__ = ["ActiveSensingSensorManager", "ActiveSensingReward", "placement_table"]


def _candidates(actionable: Any, timestamp: Any) -> List[Tuple[Any, ...]]:
    """Every action combination of `actionable` up to `timestamp`, in the
    order ``BruteForceSensorManager`` enumerates them."""
    return list(itertools.product(*actionable.actions(timestamp)))


def _acted(actionable: Any, actions: Sequence[Any], timestamp: Any) -> Any:
    """A copy of `actionable` given `actions` and moved to `timestamp`."""
    sensor = copy.deepcopy(actionable)
    sensor.add_actions(actions)
    sensor.act(timestamp, noise=False)
    return sensor


def placement_table(sensors: Sequence[Any], predictions: Sequence[Any], timestamp: Any,
                    score: Dict[str, Any]) -> Tuple[Dict[str, Any], List[List[Tuple[Any, ...]]]]:
    """The placement table (SPEC 4.6, as a dict of numpy arrays) of `sensors`'
    action combinations against the predicted states `predictions`, and
    each sensor's combinations in candidate order."""
    choices = [_candidates(s, timestamp) for s in sensors]
    n = len(predictions[0].state_vector)
    table_sensors = []
    for sensor, combos in zip(sensors, choices):
        rows = []
        for combo in combos:
            acted = _acted(sensor, combo, timestamp)
            model = acted.measurement_model
            row = []
            for p in predictions:
                h = model.function(p, noise=False)
                truth = GroundTruthState(p.state_vector, timestamp=p.timestamp)
                row.append((bool(acted.is_detectable(truth)), np.asarray(model.jacobian(p), dtype=float),
                            np.asarray(model.covar(), dtype=float), h))
            rows.append(row)
        m = rows[0][0][1].shape[0]
        angular = [isinstance(rows[0][0][3][q, 0], Angle) for q in range(m)]
        table_sensors.append({
            "m": m,
            "visible": np.array([[e[0] for e in r] for r in rows]),
            "H": np.array([[e[1] for e in r] for r in rows]),
            "R": np.array([[e[2] for e in r] for r in rows]),
            "h": np.array([[[float(e[3][q, 0]) for q in range(m)] for e in r] for r in rows]),
            "angular": angular,
        })
    table = {
        "version": 1,
        "kind": "tables",
        "n": n,
        "objects": [{"covariance": np.asarray(p.covar, dtype=float)} for p in predictions],
        "sensors": table_sensors,
        "score": score,
    }
    return table, choices


class ActiveSensingSensorManager(SensorManager):
    """Chooses every sensor's actions by activesense's placement search over
    the table of its action combinations (SPEC 4): the posterior
    information ``det P⁻¹`` of every track (eq. 8–9) and, with ``lambda_``,
    how separable their predicted measurements are (eq. 13–16)."""

    predictor: KalmanPredictor = Property(doc="Predicts each track to the planning time.")
    search: str = Property(default="exact", doc="greedy, refine, exhaustive or exact.")
    form: str = Property(default="log", doc="The score form: log, paper or constrained.")
    lambda_: float = Property(default=0.0, doc="λ, the association term's weight.")
    backend: str = Property(default="cpu", doc="auto, cpu, gpu or reference.")

    def choose_actions(self, tracks, timestamp, nchoose=1, **kwargs):
        """The ``nchoose`` best configurations, each a dict of actionable:
        actions, best first (``BruteForceSensorManager``'s return)."""
        tracks = list(tracks)
        sensors = list(self.actionables)
        if not tracks:
            return [{s: _candidates(s, timestamp)[0] for s in sensors} for _ in range(nchoose)]
        predictions = [self.predictor.predict(t, timestamp=timestamp) for t in tracks]
        score = {"form": self.form, "lambda": self.lambda_}
        table, choices = placement_table(sensors, predictions, timestamp, score)
        result = _plan(table, search=self.search, backend=self.backend, top=nchoose)
        ranked = result.get("top") or [{"placement": [p["candidate"] for p in result["placement"]]}]
        return [{s: choices[j][c] for j, (s, c) in enumerate(zip(sensors, r["placement"]))} for r in ranked[:nchoose]]


class ActiveSensingReward(RewardFunction):
    """SPEC 4.2's score of a configuration computed through Stone Soup's own
    EKF: each sensor's predicted measurement of each track (no noise) is
    applied with ``updater`` in turn, ``ln E_all = −ln Σ_i 1/det P_i⁻¹`` of
    the posteriors, and ``E_a = −Σ_j 1/D_j`` from the updater's innovation
    covariances. An independent evaluation of what the manager maximises,
    so that ``BruteForceSensorManager`` can be run with it."""

    predictor: KalmanPredictor = Property(doc="Predicts each track to the planning time.")
    updater: Any = Property(doc="An ExtendedKalmanUpdater.")
    lambda_: float = Property(default=0.0, doc="λ.")
    d_floor: float = Property(default=1e-3, doc="The floor of D_j (eq. 16).")

    def __call__(self, config, tracks, metric_time, *args, **kwargs):
        from stonesoup.types.detection import Detection
        from stonesoup.types.hypothesis import SingleHypothesis

        tracks = list(tracks)
        # D_j is of the predictions (SPEC 1.4, 4.2: S = H P(t+1|t) Hᵀ + R);
        # the information of the sensors' updates in turn.
        priors = [self.predictor.predict(t, timestamp=metric_time) for t in tracks]
        states = list(priors)
        e_assoc = 0.0
        for actionable, actions in config.items():
            sensor = _acted(actionable, actions, metric_time)
            model = sensor.measurement_model
            seen = []
            for k, (prior, state) in enumerate(zip(priors, states)):
                truth = GroundTruthState(prior.state_vector, timestamp=prior.timestamp)
                if not sensor.is_detectable(truth):
                    continue
                prediction = self.updater.predict_measurement(prior, measurement_model=model)
                seen.append((np.asarray(prediction.state_vector, dtype=float).ravel(),
                             np.asarray(prediction.covar, dtype=float), isinstance(prediction.state_vector[0, 0], Angle)))
                detection = Detection(model.function(prior, noise=False), timestamp=metric_time,
                                      measurement_model=model)
                states[k] = self.updater.update(SingleHypothesis(state, detection))
            d = math.inf
            for a in range(len(seen)):
                for b in range(a + 1, len(seen)):
                    delta = seen[a][0] - seen[b][0]
                    if seen[a][2]:
                        delta[0] = (delta[0] + math.pi) % (2 * math.pi) - math.pi
                    d = min(d, float(delta @ np.linalg.solve(seen[a][1] + seen[b][1], delta)))
            e_assoc -= 1.0 / max(d, self.d_floor) if math.isfinite(d) else 1.0 / self.d_floor
        ln_e = [float(np.linalg.slogdet(np.linalg.inv(s.covar))[1]) for s in states]
        low = min(ln_e)
        ln_e_all = low - math.log(sum(math.exp(low - x) for x in ln_e))
        return ln_e_all + (self.lambda_ * e_assoc if len(states) > 1 else 0.0)
