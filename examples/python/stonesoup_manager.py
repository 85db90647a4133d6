"""activesense's Stone Soup sensor manager in a closed loop, beside Stone
Soup's own managers, on a scenario modelled on Stone Soup's multi-sensor
management tutorial: rotating bearing-range radars (30° beams that turn in
30° steps; ``--radar bearing`` for bearing-only ones), several targets on
near-constant-velocity paths, 100 steps, each track updated by its own
target's detection (known association, as there).

For each manager the run's mean OSPA and GOSPA (Stone Soup's metric
generators) and the decision time per step, and on every step whether
activesense's choice scores Stone Soup's brute-force best under the same
reward (``ActiveSensingReward``, the score through Stone Soup's own EKF
updates; ties aside).

Runs only where stonesoup is installed (``pip install stonesoup``); otherwise
it says so and exits 0. From the repository root after ``pip install .``:
    python examples/python/stonesoup_manager.py [--steps 100] [--targets 3] [--sensors 2] [--radar bearing-range]
"""

import argparse
import datetime
import sys
import time

import numpy as np

try:
    from stonesoup.measures import Euclidean
    from stonesoup.metricgenerator.ospametric import GOSPAMetric, OSPAMetric
    from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, ConstantVelocity
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.sensor.radar.radar import RadarRotatingBearing, RadarRotatingBearingRange
    from stonesoup.sensormanager import BruteForceSensorManager
    from stonesoup.sensormanager.reward import UncertaintyRewardFunction
    from stonesoup.types.angle import Angle
    from stonesoup.types.array import StateVector
    from stonesoup.types.detection import Detection
    from stonesoup.types.groundtruth import GroundTruthPath, GroundTruthState
    from stonesoup.types.hypothesis import SingleHypothesis
    from stonesoup.types.state import GaussianState
    from stonesoup.types.track import Track
    from stonesoup.updater.kalman import ExtendedKalmanUpdater
except ImportError:
    print("stonesoup is not installed: skipped (pip install stonesoup to run the comparison)")
    sys.exit(0)

from activesense.stonesoup import ActiveSensingReward, ActiveSensingSensorManager


def world(steps, targets, sensors, radar, seed=1):
    rng = np.random.default_rng(seed)
    start = datetime.datetime(2026, 1, 1)
    transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(0.05), ConstantVelocity(0.05)])
    truths = []
    for _ in range(targets):
        x = GroundTruthState(
            StateVector([rng.uniform(-10, 10), rng.uniform(-0.5, 0.5), rng.uniform(0, 20), rng.uniform(-0.5, 0.5)]),
            timestamp=start)
        path = GroundTruthPath([x])
        for k in range(1, steps + 1):
            path.append(GroundTruthState(transition.function(path[-1], noise=True, time_interval=datetime.timedelta(seconds=1)),
                                         timestamp=start + datetime.timedelta(seconds=k)))
        truths.append(path)
    radars = []
    for j in range(sensors):
        a = 2 * np.pi * j / sensors
        common = dict(position_mapping=(0, 2), ndim_state=4, position=np.array([[25 * np.cos(a)], [10 + 25 * np.sin(a)]]),
                      rpm=60, fov_angle=np.radians(30), dwell_centre=StateVector([0.0]), resolution=Angle(np.radians(30)))
        if radar == "bearing":
            s = RadarRotatingBearing(noise_covar=np.array([[np.radians(1.0) ** 2]]), **common)
        else:
            # Stone Soup's tutorial radar: 1° in bearing, range variance 1.
            s = RadarRotatingBearingRange(noise_covar=np.diag([np.radians(1.0) ** 2, 1.0]), **common)
        s.timestamp = start
        radars.append(s)
    return start, transition, truths, radars


def run(name, make_manager, steps, targets, sensors, radar, check=None):
    start, transition, truths, radars = world(steps, targets, sensors, radar)
    predictor = KalmanPredictor(transition)
    updater = ExtendedKalmanUpdater(measurement_model=None)
    tracks = [Track([GaussianState(t[0].state_vector, np.diag([1.5, 0.5, 1.5, 0.5]), timestamp=start)]) for t in truths]
    manager = make_manager(radars, predictor, updater)
    spent, agree = 0.0, 0
    for k in range(1, steps + 1):
        now = start + datetime.timedelta(seconds=k)
        t0 = time.perf_counter()
        config = manager.choose_actions(set(tracks), now)[0]
        spent += time.perf_counter() - t0
        if check is not None:
            agree += check(config, set(tracks), now)
        for sensor, actions in config.items():
            sensor.add_actions(actions)
            sensor.act(now)
        for truth, track in zip(truths, tracks):
            state = predictor.predict(track, timestamp=now)
            for sensor in radars:
                if sensor.is_detectable(truth[k]):
                    model = sensor.measurement_model
                    z = Detection(model.function(truth[k], noise=True), timestamp=now, measurement_model=model)
                    state = updater.update(SingleHypothesis(state, z))
            track.append(state)
    measure = Euclidean(mapping=[0, 2])
    ospa = OSPAMetric(c=10, p=1, measure=measure)
    gospa = GOSPAMetric(c=10, p=1, measure=measure)
    times = [start + datetime.timedelta(seconds=k) for k in range(1, steps + 1)]
    def at(states, when):
        return [s for s in states if s.timestamp == when]
    track_states = [s for t in tracks for s in t]
    truth_states = [s for t in truths for s in t]
    o = np.mean([ospa.compute_OSPA_distance(at(track_states, w), at(truth_states, w)).value for w in times])
    g = np.mean([gospa.compute_gospa_metric(at(track_states, w), at(truth_states, w))[0].value["distance"]
                 for w in times])
    return name, o, g, spent / steps, agree


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--targets", type=int, default=3)
    parser.add_argument("--sensors", type=int, default=2)
    parser.add_argument("--radar", choices=["bearing-range", "bearing"], default="bearing-range")
    a = parser.parse_args()
    reward_of = {}

    def ours(radars, predictor, updater):
        reward_of["r"] = ActiveSensingReward(predictor=predictor, updater=updater)
        reward_of["brute"] = BruteForceSensorManager(sensors=set(radars), reward_function=reward_of["r"])
        return ActiveSensingSensorManager(sensors=set(radars), predictor=predictor, search="exact")

    def check(config, tracks, now):
        # Stone Soup's brute force on the same reward, from the same state
        # (choose_actions copies the sensors it tries).
        _, best = reward_of["brute"].choose_actions(tracks, now, return_reward=True)
        return int(reward_of["r"](config, tracks, now) >= best[0] - 1e-9 * abs(best[0]))

    rows = [
        run("activesense (exact)", ours, a.steps, a.targets, a.sensors, a.radar, check),
        run("brute force, UncertaintyRewardFunction",
            lambda r, p, u: BruteForceSensorManager(
                sensors=set(r), reward_function=UncertaintyRewardFunction(predictor=p, updater=u)),
            a.steps, a.targets, a.sensors, a.radar),
    ]
    print(f"{a.sensors} rotating {a.radar} radars, {a.targets} targets, {a.steps} steps")
    print(f"{'manager':<40} {'OSPA':>8} {'GOSPA':>8} {'s/step':>9}")
    for name, o, g, t, _ in rows:
        print(f"{name:<40} {o:>8.3f} {g:>8.3f} {t:>9.4f}")
    print(f"activesense's choice scored the brute force's best on {rows[0][4]} of {a.steps} steps")


if __name__ == "__main__":
    main()
