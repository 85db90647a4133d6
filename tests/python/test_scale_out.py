"""Scale-out with an existing engine: an Engine pickles by its scenario, so
multiprocessing and Dask ship it, and the distributed results are the
serial ones. Batch scoring's components on request."""

import multiprocessing
import pickle
import sys

import numpy as np
import pytest

import activesense

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[2] / "examples" / "python"))
import dask_sweep  # noqa: E402


def without_time(plan):
    return {k: v for k, v in plan.items() if k != "seconds"}


def test_an_engine_pickles_by_its_scenario(root):
    engine = activesense.Engine(str(root / "scenarios" / "tracking_three_objects.json"), backend="cpu")
    copy = pickle.loads(pickle.dumps(engine))
    assert copy.backend == "cpu" and copy.candidate_counts == engine.candidate_counts
    for search in ["greedy", "refine", "exhaustive"]:
        assert without_time(copy.plan(search, top=3)) == without_time(engine.plan(search, top=3))
    rows = np.random.default_rng(3).integers(0, 729, size=(1000, 2)).astype(np.uint32)
    assert np.array_equal(copy.score_batch(rows), engine.score_batch(rows))
    # The backend asked for travels, not the one chosen: `auto` chooses again.
    auto = pickle.loads(pickle.dumps(activesense.Engine(str(root / "scenarios" / "paper_tracking.json"))))
    assert auto._backend == "auto"


def _plans(engine):
    return [without_time(engine.plan(s)) for s in ("greedy", "refine")]


def test_multiprocessing_ships_engines(root):
    engines = [activesense.Engine(str(root / "scenarios" / f"{n}.json"), backend="cpu") for n in dask_sweep.SCENARIOS]
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        shipped = pool.map(_plans, engines)
    assert shipped == [_plans(e) for e in engines]


def test_dask_results_equal_the_serial_ones(root):
    pytest.importorskip("dask.distributed")
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            distributed = dask_sweep.sweep(root, client, batch_rows=20_000, chunks=4)
    assert distributed == dask_sweep.sweep(root, None, batch_rows=20_000, chunks=4)


def test_score_batch_components_on_request(root):
    engine = activesense.Engine(str(root / "scenarios" / "tracking_three_objects.json"), backend="cpu")
    rows = np.random.default_rng(5).integers(0, 729, size=(5000, 2)).astype(np.uint32)
    parts = engine.score_batch(rows, components=True)
    assert sorted(parts) == ["e_assoc", "ln_e_all", "score"]
    assert np.array_equal(parts["score"], engine.score_batch(rows))
    for k in (0, 1234, 4999):
        plan_like = engine.score_batch(rows[k : k + 1], components=True)
        assert plan_like["ln_e_all"][0] == parts["ln_e_all"][k] and plan_like["e_assoc"][0] == parts["e_assoc"][k]
    top = engine.plan("exhaustive")
    best = np.array([[p["candidate"] for p in top["placement"]]], dtype=np.uint32)
    got = engine.score_batch(best, components=True)
    assert (got["score"][0], got["ln_e_all"][0], got["e_assoc"][0]) == (top["score"], top["ln_e_all"], top["e_assoc"])
    with pytest.raises(TypeError, match="components"):
        engine.score_batch(rows, components=1)
