"""The Python API against the command line's JSON on the shipped scenarios,
batch scoring against the planner, and every error case."""

import json
import os

import numpy as np
import pytest

import activesense

TRACKING = ["paper_tracking", "three_cameras", "tracking_sides", "tracking_three_objects"]


def close(a, b, rel=1e-12):
    return abs(a - b) <= rel * max(abs(a), abs(b), 1e-300)


def same_plan(py, cli):
    assert set(py) == set(cli), (sorted(py), sorted(cli))
    assert py["placement"] == cli["placement"]
    assert py["evaluated"] == cli["evaluated"]
    # (How many a parallel search's bounds leave unscored varies with when
    # each thread's floor rises; never more than it evaluated.)
    assert 0 < py["scored"] <= py["evaluated"] and 0 < cli["scored"] <= cli["evaluated"]
    assert py["search"] == cli["search"] and py["backend"] == cli["backend"]
    for k in ["score", "ln_e_all", "e_assoc", "upper_bound"]:
        assert close(py[k], cli[k]), (k, py[k], cli[k])


@pytest.mark.parametrize("name", TRACKING)
@pytest.mark.parametrize("search", ["greedy", "refine", "exhaustive"])
def test_plan_matches_the_cli(root, cli, name, search):
    if name == "three_cameras" and search == "exhaustive":
        search = "exact"  # 3.9·10⁸ placements: the exact search returns the same placement
    path = str(root / "scenarios" / f"{name}.json")
    py = activesense.plan(path, search=search, backend="cpu")
    same_plan(py, cli("plan", path, "--search", search, "--backend", "cpu"))


def test_anytime_plan_reports_a_certified_gap(root):
    path = str(root / "scenarios" / "three_cameras.json")
    engine = activesense.Engine(path, backend="cpu")
    done = engine.plan("exact")
    assert done["optimal"] and done["gap"] == 0.0 and done["upper_bound"] == done["score"]
    for plan in [engine.plan("exact", deadline=0.005), activesense.plan(path, "refine", "cpu", deadline=1.0)]:
        assert plan["upper_bound"] >= done["score"] >= plan["score"]
        assert plan["gap"] == pytest.approx((plan["upper_bound"] - plan["score"]) / abs(plan["upper_bound"]))
    with pytest.raises(ValueError, match="deadline"):
        engine.plan("exact", deadline=-1)
    with pytest.raises(ValueError, match="deadline"):
        engine.plan("greedy", deadline=1)


def test_plan_takes_a_dict_and_top_k(root, cli):
    path = root / "scenarios" / "paper_tracking.json"
    scenario = json.loads(path.read_text())
    py = activesense.plan(scenario, search="exhaustive", backend="cpu", top=5)
    c = cli("plan", str(path), "--search", "exhaustive", "--backend", "cpu", "--top", "5")
    same_plan(py, c)
    assert [t["placement"] for t in py["top"]] == [t["placement"] for t in c["top"]]


def test_score_batch_agrees_with_the_planner(root):
    engine = activesense.Engine(root / "scenarios" / "paper_tracking.json", backend="cpu")
    k0, k1 = engine.candidate_counts
    grid = np.stack(np.meshgrid(np.arange(k0), np.arange(k1), indexing="ij"), axis=-1).reshape(-1, 2)
    scores = engine.score_batch(grid.astype(np.uint32))
    assert scores.shape == (k0 * k1,) and scores.dtype == np.float64
    best = engine.plan("exhaustive", top=3)
    order = np.lexsort((np.arange(len(scores)), -scores))  # ties: smaller placement first
    for rank, t in enumerate(best["top"]):
        assert list(grid[order[rank]]) == t["placement"]
        assert close(scores[order[rank]], t["scores"]["score"])
    # Every integer dtype and layout gives the same scores.
    sample = grid[::977]
    want = engine.score_batch(sample.astype(np.uint32))
    for a in [sample.astype(np.int64), sample.astype(np.int32), np.asfortranarray(sample.astype(np.uint32)),
              sample.astype(np.uint8 if k0 < 256 else np.uint16)]:
        assert np.array_equal(engine.score_batch(a), want)
    assert np.array_equal(engine.score_batch(grid.astype(np.uint32)[::977]), want)  # a strided view


def test_constrained_form_reports_unsafe_sensors_and_masks_the_batch(root, cli):
    path = root / "scenarios" / "tracking_three_objects.json"
    scenario = json.loads(path.read_text())
    # The file's own score settings (its d_safe included), with the form and detection the CLI overrides.
    scenario["score"] = {**scenario.get("score", {}), "form": "constrained", "detection": "bearing"}
    py = activesense.plan(scenario, search="exhaustive", backend="cpu")
    assert py["unsafe_sensors"] == [] or all(0 <= j < 2 for j in py["unsafe_sensors"])
    assert py["score"] == py["ln_e_all"]
    c = cli("plan", str(path), "--search", "exhaustive", "--backend", "cpu", "--form", "constrained",
            "--detection", "bearing")
    same_plan(py, c)
    engine = activesense.Engine(scenario, backend="cpu")
    k0, k1 = engine.candidate_counts
    grid = np.stack(np.meshgrid(np.arange(k0), np.arange(k1), indexing="ij"), axis=-1).reshape(-1, 2)
    scores = engine.score_batch(grid.astype(np.uint32))
    assert np.isfinite(scores).all()
    a0, a1 = engine.allowed(0), engine.allowed(1)
    assert a0.dtype == np.uint32 and 0 < len(a0) <= k0 and 0 < len(a1) <= k1
    feasible = np.isin(grid[:, 0], a0) & np.isin(grid[:, 1], a1)
    chosen = [c["candidate"] for c in py["placement"]]
    assert feasible[chosen[0] * k1 + chosen[1]]  # the plan is allowed
    assert close(scores[feasible].max(), py["score"], rel=1e-9)  # and the best of the allowed ones
    with pytest.raises(ValueError, match="sensor: 2 is out of range"):
        engine.allowed(2)


def test_candidates_are_the_joint_vectors_of_the_plan(root):
    engine = activesense.Engine(root / "scenarios" / "paper_tracking.json", backend="cpu")
    plan = engine.plan("greedy")
    for p in plan["placement"]:
        c = engine.candidates(p["sensor"])
        assert c.shape == (engine.candidate_counts[p["sensor"]], 3)
        assert np.allclose(c[p["candidate"]], p["joints"], rtol=0, atol=1e-15)


def test_simulate_matches_the_cli(root, cli, tmp_path):
    path = str(root / "scenarios" / "paper_tracking.json")
    py = activesense.simulate(path, policy="all", runs=2, steps=20, seed=3, backend="cpu")
    c = cli("simulate", path, "--policy", "all", "--runs", "2", "--steps", "20", "--seed", "3", "--backend", "cpu",
            "--out", str(tmp_path), "--quiet")
    assert py == c
    assert py["association"] == "jpda"
    for rule in ("global", "nearest", "truth"):
        py = activesense.simulate(path, policy="greedy", runs=2, steps=20, seed=3, backend="cpu", association=rule)
        c = cli("simulate", path, "--policy", "greedy", "--runs", "2", "--steps", "20", "--seed", "3", "--backend",
                "cpu", "--association", rule, "--out", str(tmp_path), "--quiet")
        assert py == c and py["association"] == rule
    with pytest.raises(ValueError, match="association"):
        activesense.simulate(path, association="hungarian")


def test_tactile_matches_the_cli(root, cli):
    path = str(root / "scenarios" / "tactile_bracket.json")
    py = activesense.tactile(path, contacts=2, strategy="all", trials=12, seed=4, backend="cpu")
    c = cli("tactile", path, "--contacts", "2", "--strategy", "all", "--trials", "12", "--seed", "4", "--backend",
            "cpu", "--quiet")
    py.pop("seconds"), c.pop("seconds")
    assert py == c


def test_tactile_takes_a_dict_with_its_model(root):
    scenario = json.loads((root / "scenarios" / "tactile_box.json").read_text())
    scenario["model"] = json.loads((root / "scenarios" / "models" / "box.json").read_text())
    r = activesense.tactile(scenario, contacts=1, strategy="greedy", trials=3, backend="cpu")
    assert r["trials_run"] == 3 and set(r["strategies"]) == {"greedy"}


def test_devices_is_a_list():
    d = activesense.devices()
    assert isinstance(d, list) and all("name" in a and "software" in a for a in d)


def test_the_wheel_is_portable():
    # Built for x86-64-v2 (pyproject.toml), not for the build machine.
    assert activesense._native._built_with_avx is False


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda s: s["objects"][0].__setitem__("covariance", [[1, 0, 0, 0]] * 4), "objects[0].covariance"),
        (lambda s: s.__setitem__("dt", -1), "dt"),
        (lambda s: s.__setitem__("colour", "red"), "colour"),
        (lambda s: s["sensors"][1]["camera"].__setitem__("focal_length", "wide"), "sensors[1].camera.focal_length"),
        (lambda s: s.__setitem__("version", 7), "version"),
    ],
)
def test_a_bad_scenario_is_a_value_error_naming_the_field(root, edit, field):
    scenario = json.loads((root / "scenarios" / "paper_tracking.json").read_text())
    edit(scenario)
    for call in [lambda: activesense.plan(scenario), lambda: activesense.Engine(scenario, backend="cpu"),
                 lambda: activesense.simulate(scenario, runs=1, steps=1)]:
        with pytest.raises(ValueError) as e:
            call()
        assert field in str(e.value), str(e.value)


def test_other_errors_are_value_errors(root, tmp_path):
    path = root / "scenarios" / "paper_tracking.json"
    with pytest.raises(ValueError, match="missing.json"):
        activesense.plan(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="search"):
        activesense.plan(path, search="fastest")
    with pytest.raises(ValueError, match="backend"):
        activesense.plan(path, backend="tpu")
    with pytest.raises(ValueError, match="top-k"):
        activesense.plan(path, top=0)
    with pytest.raises(ValueError, match="policy"):
        activesense.simulate(path, policy="clairvoyant")
    with pytest.raises(ValueError, match="contacts"):
        activesense.tactile(root / "scenarios" / "tactile_box.json", contacts=99)
    with pytest.raises(TypeError, match="scenario"):
        activesense.plan(42)
    engine = activesense.Engine(path, backend="cpu")
    with pytest.raises(ValueError, match="sensor"):
        engine.candidates(2)
    with pytest.raises(ValueError, match="shape"):
        engine.score_batch(np.zeros((3, 3), dtype=np.uint32))
    with pytest.raises(ValueError, match="2-D"):
        engine.score_batch(np.zeros(4, dtype=np.uint32))
    with pytest.raises(ValueError, match="integer"):
        engine.score_batch(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="out of range"):
        engine.score_batch(np.array([[0, -1]]))
    with pytest.raises(ValueError, match="729"):
        engine.score_batch(np.array([[0, 729]], dtype=np.uint32))


def test_bad_arguments_name_themselves(root):
    """Reliability, third round: every bad argument is a ValueError or a
    TypeError naming it (they were OverflowError, or silently truncated)."""
    path = root / "scenarios" / "paper_tracking.json"
    engine = activesense.Engine(path, backend="cpu")
    for call, name in [
        (lambda: engine.candidates(-1), "sensor"),
        (lambda: engine.allowed(-1), "sensor"),
        (lambda: activesense.plan(path, top=-1), "top"),
        (lambda: activesense.plan(path, top=2**64), "top"),
        (lambda: engine.plan("greedy", top=-1), "top"),
        (lambda: activesense.simulate(path, runs=-1, steps=1), "runs"),
        (lambda: activesense.simulate(path, runs=1, steps=1, seed=-1), "seed"),
        (lambda: activesense.plan(path, search="exact", deadline=10**400), "deadline"),
    ]:
        with pytest.raises(ValueError, match=name):
            call()
    for call, name in [
        (lambda: engine.candidates(1.7), "sensor"),
        (lambda: engine.allowed(True), "sensor"),
        (lambda: activesense.plan(path, search="exact", deadline=True), "deadline"),
        (lambda: activesense.plan(path, top="5"), "top"),
    ]:
        with pytest.raises(TypeError, match=name):
            call()


def test_huge_indices_and_batches_are_refused_by_what_they_are(root):
    engine = activesense.Engine(root / "scenarios" / "paper_tracking.json", backend="cpu")
    # A uint64 past 2^63 was reported as a negative index.
    with pytest.raises(ValueError, match=str(2**63 + 5)):
        engine.score_batch(np.array([[0, 2**63 + 5]], dtype=np.uint64))
    assert engine.score_batch(np.array([[364, 364]], dtype=np.uint64)).shape == (1,)
    # A broadcast array holds no memory, but scoring it would: refused, not an abort.
    huge = np.broadcast_to(np.zeros(2, dtype=np.uint32), (3 * 10**9, 2))
    with pytest.raises(ValueError, match="rows would need"):
        engine.score_batch(huge)


def test_a_gpu_engine_prints_nothing_of_mesa(root):
    """Without XDG_RUNTIME_DIR, a gpu Engine printed Mesa's "error:
    XDG_RUNTIME_DIR is invalid or not set" lines on stderr; the package gives
    the loader a private directory at import, as the command line does."""
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "XDG_RUNTIME_DIR"}
    env["WGPU_BACKEND"] = "vulkan"
    code = (
        "import activesense\n"
        "try:\n"
        "    activesense.Engine('scenarios/paper_tracking.json', backend='gpu')\n"
        "except ValueError:\n"
        "    pass\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "XDG_RUNTIME_DIR" not in out.stderr, out.stderr
