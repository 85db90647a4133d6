"""activesense's Stone Soup sensor manager against Stone Soup's own
``BruteForceSensorManager`` run with ``ActiveSensingReward`` (the same score
through Stone Soup's EKF updates): on every step of a small two-radar,
three-target scenario the manager's choice scores the brute force's best
(ties aside), with bearing-only radars (m = 1) and bearing-range radars
(m = 2, entries of rank two). Skipped when Stone Soup is not installed."""

import datetime
import time

import numpy as np
import pytest

stonesoup = pytest.importorskip("stonesoup")


def scenario(kind="bearing"):
    from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, ConstantVelocity
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.sensor.radar.radar import RadarRotatingBearing, RadarRotatingBearingRange
    from stonesoup.types.angle import Angle
    from stonesoup.types.array import StateVector
    from stonesoup.types.state import GaussianState
    from stonesoup.types.track import Track
    from stonesoup.updater.kalman import ExtendedKalmanUpdater

    start = datetime.datetime(2026, 1, 1)
    transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(0.05), ConstantVelocity(0.05)])
    predictor = KalmanPredictor(transition)
    updater = ExtendedKalmanUpdater(measurement_model=None)
    sensors = []
    for x, y in [(-10.0, 0.0), (10.0, 5.0)]:
        common = dict(position_mapping=(0, 2), ndim_state=4, position=np.array([[x], [y]]), rpm=60,
                      fov_angle=np.radians(40), dwell_centre=StateVector([0.0]), resolution=Angle(np.radians(30)))
        if kind == "bearing":
            s = RadarRotatingBearing(noise_covar=np.array([[np.radians(1.0) ** 2]]), **common)
        else:
            s = RadarRotatingBearingRange(noise_covar=np.diag([np.radians(1.0) ** 2, 0.1]), **common)
        s.timestamp = start
        sensors.append(s)
    rng = np.random.default_rng(5)
    tracks = set()
    for k in range(3):
        mean = np.array([[rng.uniform(-5, 5)], [rng.uniform(-0.5, 0.5)], [rng.uniform(-5, 10)], [rng.uniform(-0.5, 0.5)]])
        tracks.add(Track([GaussianState(mean, np.diag([1.0 + k, 0.2, 1.5, 0.2]), timestamp=start)]))
    return start, predictor, updater, sensors, tracks


@pytest.mark.parametrize("kind", ["bearing", "bearing-range"])
def test_the_manager_chooses_what_brute_force_chooses(kind):
    from stonesoup.sensormanager import BruteForceSensorManager
    from stonesoup.types.detection import Detection
    from stonesoup.types.groundtruth import GroundTruthState
    from stonesoup.types.hypothesis import SingleHypothesis

    from activesense.stonesoup import ActiveSensingReward, ActiveSensingSensorManager

    start, predictor, updater, sensors, tracks = scenario(kind)
    assert sensors[0].measurement_model.ndim_meas == (1 if kind == "bearing" else 2)
    reward = ActiveSensingReward(predictor=predictor, updater=updater, lambda_=0.0)
    ours = ActiveSensingSensorManager(sensors=set(sensors), predictor=predictor, search="exact")
    brute = BruteForceSensorManager(sensors=set(sensors), reward_function=reward)
    times = {"ours": 0.0, "brute": 0.0}
    for k in range(1, 9):
        now = start + datetime.timedelta(seconds=k)
        t0 = time.perf_counter()
        mine = ours.choose_actions(tracks, now)[0]
        t1 = time.perf_counter()
        best, best_reward = brute.choose_actions(tracks, now, return_reward=True)
        t2 = time.perf_counter()
        times["ours"] += t1 - t0
        times["brute"] += t2 - t1
        got = reward(mine, tracks, now)
        assert got >= best_reward[0] - 1e-9 * abs(best_reward[0]), (k, got, best_reward[0])
        # Carry out the brute force's choice; update each track with the
        # noise-free measurement of every sensor that detects it.
        for sensor, actions in best[0].items():
            sensor.add_actions(actions)
            sensor.act(now)
        for track in tracks:
            state = predictor.predict(track, timestamp=now)
            for sensor in sensors:
                model = sensor.measurement_model
                if sensor.is_detectable(GroundTruthState(state.state_vector, timestamp=now)):
                    det = Detection(model.function(state, noise=False), timestamp=now, measurement_model=model)
                    state = updater.update(SingleHypothesis(state, det))
            track.append(state)
    print(f"decision time over 8 steps: activesense {times['ours']:.3f} s, brute force {times['brute']:.3f} s")
