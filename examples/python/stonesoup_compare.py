"""Plan the shipped two-camera scenario with activesense and time it against
Stone Soup's brute-force sensor manager on an equivalent small problem: two
steerable sensors, two targets, every joint configuration of the sensors
scored by the expected information of the update.

Runs only where stonesoup is installed (`pip install stonesoup`); otherwise it
says so and exits 0. Run from the repository root after `pip install .`:
    python examples/python/stonesoup_compare.py
"""

import datetime
import pathlib
import sys
import time

import numpy as np

import activesense

try:
    from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, ConstantVelocity
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.sensor.radar.radar import RadarRotatingBearingRange
    from stonesoup.sensormanager import BruteForceSensorManager
    from stonesoup.sensormanager.reward import UncertaintyRewardFunction
    from stonesoup.types.angle import Angle
    from stonesoup.types.array import CovarianceMatrix, StateVector
    from stonesoup.types.state import GaussianState
    from stonesoup.types.track import Track
    from stonesoup.updater.kalman import ExtendedKalmanUpdater
except ImportError:
    print("stonesoup is not installed: skipped (pip install stonesoup to run the comparison)")
    sys.exit(0)


def stone_soup_rate(resolution_deg: float, repeats: int = 3) -> tuple:
    """Configurations scored per second by BruteForceSensorManager: two
    rotating bearing–range sensors whose dwell centre can point in
    360/resolution directions each, two targets."""
    start = datetime.datetime(2026, 1, 1)
    transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(0.005), ConstantVelocity(0.005)])
    predictor = KalmanPredictor(transition)
    updater = ExtendedKalmanUpdater(measurement_model=None)
    sensors = set()
    for x in (-1.0, 1.0):
        s = RadarRotatingBearingRange(
            position_mapping=(0, 2),
            noise_covar=np.array([[np.radians(0.5) ** 2, 0], [0, 0.01**2]]),
            ndim_state=4,
            position=np.array([[x], [0.0]]),
            rpm=60,
            fov_angle=np.radians(resolution_deg),
            dwell_centre=StateVector([0.0]),
            max_range=np.inf,
            resolution=Angle(np.radians(resolution_deg)),
        )
        s.timestamp = start
        sensors.add(s)
    tracks = {
        Track([GaussianState(StateVector([x, 0.1, y, 0.0]), CovarianceMatrix(np.diag([4e-4, 1e-2, 9e-4, 1e-2])), start)])
        for x, y in ((0.3, 0.5), (0.7, 0.6))
    }
    manager = BruteForceSensorManager(sensors=sensors, reward_function=UncertaintyRewardFunction(predictor, updater))
    when = start + datetime.timedelta(seconds=1)
    n_configs = 1
    for s in sensors:
        n_configs *= int(np.prod([len(list(g)) for g in s.actions(when)]))
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        manager.choose_actions(tracks, when)
        best = min(best, time.perf_counter() - t0)
    return n_configs, best


def activesense_rate(repeats: int = 5) -> tuple:
    scenario = pathlib.Path(__file__).resolve().parents[2] / "scenarios" / "paper_tracking.json"
    engine = activesense.Engine(scenario, backend="cpu")
    engine.plan("exhaustive")  # warm-up
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        plan = engine.plan("exhaustive")
        best = min(best, time.perf_counter() - t0)
    return plan["evaluated"], best


if __name__ == "__main__":
    n_ss, t_ss = stone_soup_rate(resolution_deg=30.0)
    n_as, t_as = activesense_rate()
    r_ss, r_as = n_ss / t_ss, n_as / t_as
    print(f"Stone Soup BruteForceSensorManager: {n_ss} configurations in {t_ss:.3f} s = {r_ss:.3g} configurations/s")
    print(f"activesense exhaustive (cpu), paper_tracking.json: {n_as} placements in {t_as * 1e3:.2f} ms = {r_as:.3g} placements/s")
    print(f"ratio: {r_as / r_ss:.3g}× more configurations per second")
