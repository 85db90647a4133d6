"""Placement tables (SPEC 4) from Python: a table built by hand in numpy
(a bearing-only sensor on two platforms), its plans against the brute
force over its own batch scores, the exported paper scenario against the
scenario, pickling, and bad tables."""

import pickle

import numpy as np
import pytest

import activesense


def random_priors(rng, objects, n):
    """`objects` random n × n priors, A Aᵀ + 0.01 I with A of scale 0.05."""
    covs = []
    for _ in range(objects):
        a = rng.normal(size=(n, n)) * 0.05
        covs.append(a @ a.T + 0.01 * np.eye(n))
    return covs


def sensor_dict(m, jac, noise, h, angular):
    """One sensor of a table (SPEC 4.6): every object visible from every
    candidate, `noise` the R of every entry."""
    candidates, objects = jac.shape[:2]
    return {
        "m": m,
        "visible": np.ones((candidates, objects), dtype=bool),
        "H": jac,
        "R": np.broadcast_to(noise, (candidates, objects, m, m)).copy(),
        "h": h,
        "angular": angular,
    }


def table_dict(n, covs, sensors):
    """A table (SPEC 4.6) of the priors `covs` and `sensors`, log form, λ 0.1."""
    return {
        "version": 1,
        "kind": "tables",
        "n": n,
        "objects": [{"covariance": p} for p in covs],
        "sensors": sensors,
        "score": {"form": "log", "lambda": 0.1},
    }


def bearing_table(candidates=12, objects=3, seed=3, radar=False):
    """Two bearing-only sensors (m = 1, angular) on platforms that can move
    to `candidates` stations each, tracking planar objects with state
    [x, vx, y, vy] (n = 4): h = atan2(y − sy, x − sx), H from its
    derivative, R = 0.02² rad². With `radar`, range-bearing radars
    (m = 2: h = (|o − s|, atan2), R = diag(0.01², 0.02²)), whose entries
    have rank two."""
    m = 2 if radar else 1
    rng = np.random.default_rng(seed)
    means = rng.uniform(0.2, 0.8, size=(objects, 2))
    covs = random_priors(rng, objects, 4)
    sensors = []
    for base in ([0.0, 0.0], [1.0, 0.0]):
        stations = np.array(base) + rng.uniform(-0.3, 0.3, size=(candidates, 2))
        h = np.zeros((candidates, objects, m))
        jac = np.zeros((candidates, objects, m, 4))
        for c, s in enumerate(stations):
            for i, (x, y) in enumerate(means):
                dx, dy = x - s[0], y - s[1]
                r2 = dx * dx + dy * dy
                h[c, i, m - 1] = np.arctan2(dy, dx)
                jac[c, i, m - 1] = [-dy / r2, 0.0, dx / r2, 0.0]
                if radar:
                    r = np.sqrt(r2)
                    h[c, i, 0] = r
                    jac[c, i, 0] = [dx / r, 0.0, dy / r, 0.0]
        noise = np.diag([0.01 ** 2, 0.02 ** 2]) if radar else np.array([[0.02 ** 2]])
        sensors.append(sensor_dict(m, jac, noise, h, [False, True] if radar else [True]))
    return table_dict(4, covs, sensors)


def brute_force(engine, counts):
    grid = np.array(np.meshgrid(*[np.arange(c) for c in counts], indexing="ij")).reshape(len(counts), -1).T
    scores = engine.score_batch(grid.astype(np.uint32))
    best = int(np.argmax(scores))  # the first maximum: the smallest placement
    return list(map(int, grid[best])), float(scores[best])


@pytest.mark.parametrize("radar", [False, True])
@pytest.mark.parametrize("search", ["exhaustive", "exact"])
def test_a_numpy_table_plans_as_its_brute_force(search, radar):
    table = bearing_table(radar=radar)
    engine = activesense.Engine(table, backend="cpu")
    plan = engine.plan(search)
    placement, score = brute_force(engine, [12, 12])
    assert [p["candidate"] for p in plan["placement"]] == placement
    assert plan["score"] == score and plan["optimal"]
    assert plan["upper_bound"] >= score
    assert all("joints" not in p for p in plan["placement"])
    greedy = activesense.plan(table, search="greedy", backend="reference")
    assert greedy["score"] <= score + 1e-9 * abs(score)
    assert_gpu_plans_near(table, search, score)


def assert_gpu_plans_near(table, search, score):
    """The device's choice by `search` scores the optimum `score` to SPEC 3's
    tolerance (1e-4); a note, not a failure, where no adapter opens."""
    try:
        gpu = activesense.Engine(table, backend="gpu")
    except Exception as e:  # no adapter here: the cpu half stands
        print(f"SKIPPED (gpu half): {e}")
        return
    assert gpu.plan(search)["score"] >= score - 1e-4 * max(1.0, abs(score))


def pan_tilt_table(candidates=9, objects=2, seed=5):
    """Two pan-tilt cameras over objects in 3-D, state [x, vx, y, vy, z, vz]
    (n = 6): each measures azimuth atan2(dy, dx) and elevation
    atan2(dz, √(dx² + dy²)) (m = 2, both angular, R = 0.01² I). Stations
    at different heights see the objects from different directions, so
    each object's entries span its three position dimensions (k = 3)."""
    rng = np.random.default_rng(seed)
    means = rng.uniform(0.2, 0.8, size=(objects, 3))
    covs = random_priors(rng, objects, 6)
    sensors = []
    for base in ([0.0, 0.0, 0.2], [1.0, 0.0, 0.8]):
        stations = np.array(base) + rng.uniform(-0.3, 0.3, size=(candidates, 3))
        h = np.zeros((candidates, objects, 2))
        jac = np.zeros((candidates, objects, 2, 6))
        for c, s in enumerate(stations):
            for i, o in enumerate(means):
                dx, dy, dz = o - s
                r2 = dx * dx + dy * dy
                r, big2 = np.sqrt(r2), r2 + dz * dz
                h[c, i] = [np.arctan2(dy, dx), np.arctan2(dz, r)]
                jac[c, i, 0] = [-dy / r2, 0, dx / r2, 0, 0, 0]
                jac[c, i, 1] = [-dz * dx / (r * big2), 0, -dz * dy / (r * big2), 0, r / big2, 0]
        sensors.append(sensor_dict(2, jac, 1e-4 * np.eye(2), h, [True, True]))
    return table_dict(6, covs, sensors)


@pytest.mark.parametrize("search", ["exhaustive", "exact", "greedy"])
@pytest.mark.parametrize("producer", ["pan-tilt", "doppler"])
def test_a_numpy_table_of_three_or_four_dimensions_plans_as_its_brute_force(search, producer):
    """Pan-tilt cameras in 3-D (k = 3) and Doppler radars (k = 4), built in
    numpy, plan as their brute force on cpu and near it on the gpu."""
    table, counts = (pan_tilt_table(), [9, 9]) if producer == "pan-tilt" else (doppler_table(), [8, 8])
    engine = activesense.Engine(table, backend="cpu")
    plan = engine.plan(search)
    placement, score = brute_force(engine, counts)
    assert plan["upper_bound"] >= score
    if search == "greedy":
        assert plan["score"] <= score
        return
    assert [p["candidate"] for p in plan["placement"]] == placement
    assert plan["score"] == score and plan["optimal"]
    reference = activesense.Engine(table, backend="reference").score_batch(np.array([placement], dtype=np.uint32))
    assert abs(reference[0] - score) <= 1e-10 * max(1.0, abs(score))
    assert_gpu_plans_near(table, search, score)


def doppler_table(candidates=8, objects=2, seed=7):
    """Two Doppler radars on platforms that can move, tracking planar
    objects with state [x, vx, y, vy] (n = 4) that move: each measures range
    |d|, bearing atan2(dy, dx) and range rate (dx vx + dy vy) / |d| (m = 3,
    R = diag(0.01², 0.02², 0.05²)). The range rate's Jacobian touches the
    velocities, so each object's entries span all four dimensions (k = 4)."""
    rng = np.random.default_rng(seed)
    states = np.column_stack([rng.uniform(0.2, 0.8, objects), rng.uniform(-0.5, 0.5, objects),
                              rng.uniform(0.2, 0.8, objects), rng.uniform(-0.5, 0.5, objects)])
    covs = random_priors(rng, objects, 4)
    sensors = []
    for base in ([0.0, 0.0], [1.0, 0.0]):
        stations = np.array(base) + rng.uniform(-0.3, 0.3, size=(candidates, 2))
        h = np.zeros((candidates, objects, 3))
        jac = np.zeros((candidates, objects, 3, 4))
        for c, s in enumerate(stations):
            for i, (x, vx, y, vy) in enumerate(states):
                dx, dy = x - s[0], y - s[1]
                r2 = dx * dx + dy * dy
                r = np.sqrt(r2)
                rate = (dx * vx + dy * vy) / r
                h[c, i] = [r, np.arctan2(dy, dx), rate]
                jac[c, i, 0] = [dx / r, 0, dy / r, 0]
                jac[c, i, 1] = [-dy / r2, 0, dx / r2, 0]
                jac[c, i, 2] = [(vx - rate * dx / r) / r, dx / r, (vy - rate * dy / r) / r, dy / r]
        sensors.append(sensor_dict(3, jac, np.diag([0.01 ** 2, 0.02 ** 2, 0.05 ** 2]), h, [False, True, False]))
    return table_dict(4, covs, sensors)


def test_an_exported_table_plans_as_its_scenario(root, tmp_path):
    import os
    import subprocess

    exe = os.environ.get("ACTIVESENSE_CLI", str(root / "target" / "release" / "activesense"))
    out = tmp_path / "paper_table.json"
    subprocess.run([exe, "export", str(root / "scenarios" / "paper_tracking.json"), "--out", str(out)], check=True)
    scenario = activesense.plan(str(root / "scenarios" / "paper_tracking.json"), search="exhaustive", backend="cpu")
    table = activesense.plan(str(out), search="exhaustive", backend="cpu")
    assert [p["candidate"] for p in table["placement"]] == [p["candidate"] for p in scenario["placement"]]
    assert abs(table["score"] - scenario["score"]) <= 1e-10 * abs(scenario["score"])


def test_a_table_engine_pickles():
    engine = activesense.Engine(bearing_table(), backend="cpu")
    again = pickle.loads(pickle.dumps(engine))
    a, b = engine.plan("exhaustive"), again.plan("exhaustive")
    assert (a["placement"], a["score"], a["upper_bound"]) == (b["placement"], b["score"], b["upper_bound"])


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t["sensors"][0]["R"].__setitem__((2, 1), [[-1.0]]), "sensors[0].R[2][1]: not positive definite"),
        (lambda t: t["sensors"][1].__setitem__("p", np.full((12, 3), 1.5)), "sensors[1].p[0][0]: must lie in [0, 1]"),
        (lambda t: t.__setitem__("n", 9), "n: the state dimension must be 1 to 6, got 9"),
        (lambda t: t["sensors"][0].__setitem__("m", 2), "sensors[0].H[0][0]: expected 2 entries (m), got 1"),
        (lambda t: t["objects"][1].__setitem__("covariance", np.eye(3)), "objects[1].covariance: expected 4 entries"),
    ],
)
def test_bad_tables_are_value_errors_naming_the_array(edit, message):
    table = bearing_table()
    edit(table)
    with pytest.raises(ValueError) as e:
        activesense.Engine(table, backend="cpu")
    assert str(e.value).startswith(message), str(e.value)


def test_the_usage_example_runs(root, capsys):
    """docs/usage.md's numpy table, run as written."""
    text = (root / "docs" / "usage.md").read_text()
    start = text.index("# One bearing-only sensor with 9 stations")
    code = "import numpy as np\nimport activesense\n" + text[start:text.index("```", start)]
    exec(compile(code, "docs/usage.md", "exec"), {})
    candidate, score, optimal = capsys.readouterr().out.split()
    assert 0 <= int(candidate) < 9 and float(score) > 0 and optimal == "True"


def test_simulate_on_a_table_says_it_needs_a_scenario():
    with pytest.raises(ValueError, match=r"^scenario: simulate needs a scenario"):
        activesense.simulate(bearing_table(), policy="greedy", runs=1, steps=2, backend="cpu")
