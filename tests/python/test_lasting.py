"""Tracking that lasts through Python: the metrics of ``simulate``, the
paper's loop with ``reacquire=False``, bad arguments, the per-step GOSPA
of the trajectory against Stone Soup's ``GOSPAMetric`` and MOTA and IDF1
against py-motmetrics (each skipped when its package is not installed)."""

import csv
import datetime
import math

import pytest

import activesense


def test_simulate_reports_the_metrics_and_the_papers_loop_declares_nothing(root):
    path = str(root / "scenarios" / "paper_tracking.json")
    on = activesense.simulate(path, policy="greedy", runs=2, steps=300, seed=2, backend="cpu")["policies"]["greedy"]
    off = activesense.simulate(path, policy="greedy", runs=2, steps=300, seed=2, backend="cpu", reacquire=False)[
        "policies"
    ]["greedy"]
    for key in ("coverage_own", "coverage_any", "gospa", "gospa_parts", "gospa_by_quarter", "declared_losses",
                "reacquisitions", "object_losses", "identity_switches", "declarations", "mota", "idf1", "identity",
                "switch_causes", "d_by_quarter"):
        assert key in on, key
    assert 0.0 <= on["coverage_own"] <= on["coverage_any"] <= 1.0
    assert off["declared_losses"] == 0 and off["reacquisitions"] == 0
    assert len(on["gospa_by_quarter"]) == 4
    truth = activesense.simulate(path, policy="truth", runs=1, steps=50, seed=2, backend="cpu")
    assert "truth" in truth["policies"]


@pytest.mark.parametrize(
    "kwargs, error, field",
    [
        ({"coverage_radius": 0.0}, ValueError, "coverage_radius"),
        ({"coverage_radius": True}, TypeError, "coverage_radius"),
        ({"gospa_cutoff": float("nan")}, ValueError, "gospa_cutoff"),
        ({"miss_steps": 0}, ValueError, "miss_steps"),
        ({"miss_steps": 1.5}, TypeError, "miss_steps"),
        ({"reacquire": 1}, TypeError, "reacquire"),
    ],
)
def test_bad_loop_arguments_name_the_argument(root, kwargs, error, field):
    path = str(root / "scenarios" / "paper_tracking.json")
    with pytest.raises(error, match=field):
        activesense.simulate(path, policy="greedy", runs=1, steps=5, backend="cpu", **kwargs)


def test_gospa_per_step_matches_stone_soup(root, tmp_path):
    """The trajectory's ``gospa`` column (p = 2, α = 2, c = 0.1) against
    Stone Soup's GOSPAMetric on the same truth and reported estimates."""
    pytest.importorskip("stonesoup")
    import numpy as np
    from stonesoup.measures import Euclidean
    from stonesoup.metricgenerator.ospametric import GOSPAMetric
    from stonesoup.types.state import State

    import os
    import subprocess

    exe = os.environ.get("ACTIVESENSE_CLI", str(root / "target" / "release" / "activesense"))
    if not os.path.exists(exe):
        pytest.fail(f"the CLI {exe} is missing: build it with `cargo build --release` or set ACTIVESENSE_CLI")
    out = tmp_path / "sim"
    subprocess.run(
        [exe, "simulate", "scenarios/tracking_three_objects.json", "--policy", "greedy", "--runs", "2", "--steps",
         "300", "--backend", "cpu", "--out", str(out), "--quiet"],
        cwd=root, check=True, capture_output=True,
    )
    metric = GOSPAMetric(c=0.1, p=2, measure=Euclidean(mapping=[0, 1]))
    when = datetime.datetime(2026, 1, 1)
    checked = unassigned = 0
    with open(out / "trajectory.csv", newline="") as f:
        for row in csv.DictReader(f):
            n = sum(1 for k in row if k.startswith("true_x"))
            truth = [State(np.array([[float(row[f"true_x{i}"])], [float(row[f"true_y{i}"])]]), timestamp=when)
                     for i in range(n)]
            est = [State(np.array([[float(row[f"est_x{i}"])], [float(row[f"est_y{i}"])]]), timestamp=when)
                   for i in range(n) if row[f"lost{i}"] == "0"]
            theirs = metric.compute_gospa_metric(est, truth)[0].value["distance"]
            ours = float(row["gospa"])
            assert math.isclose(ours, theirs, rel_tol=1e-9, abs_tol=1e-12), (row["run"], row["step"], ours, theirs)
            checked += 1
            unassigned += ours > 0.0 and len(est) < n
    assert checked == 2 * 301
    assert unassigned > 0, "some step has a lost track, so the missed part is exercised"


@pytest.mark.parametrize("scenario", ["paper_tracking", "tracking_three_objects", "tracking_four_objects"])
def test_mota_and_idf1_match_py_motmetrics(root, tmp_path, scenario):
    """``simulate``'s MOTA, IDF1 and their counts against py-motmetrics on
    the trajectory's truth and reported estimates (the objects as ground
    truth, the tracks not declared lost as hypotheses named by their
    label, squared distances with ``max_d2 = r²``), each run its own
    sequence and the overall row summed; skipped without py-motmetrics."""
    mm = pytest.importorskip("motmetrics")
    import json
    import os
    import subprocess

    import numpy as np

    exe = os.environ.get("ACTIVESENSE_CLI", str(root / "target" / "release" / "activesense"))
    out = tmp_path / "sim"
    radius = 0.05
    run = subprocess.run(
        [exe, "simulate", f"scenarios/{scenario}.json", "--policy", "greedy", "--runs", "3", "--steps", "400",
         "--backend", "cpu", "--out", str(out), "--quiet", "--json", "--coverage-radius", str(radius)],
        cwd=root, check=True, capture_output=True, text=True,
    )
    ours = json.loads(run.stdout)["policies"]["greedy"]
    accs = {}
    with open(out / "trajectory.csv", newline="") as f:
        for row in csv.DictReader(f):
            if row["step"] == "0":
                continue
            acc = accs.setdefault(row["run"], mm.MOTAccumulator(auto_id=True))
            n = sum(1 for k in row if k.startswith("true_x"))
            truth = np.array([[float(row[f"true_x{i}"]), float(row[f"true_y{i}"])] for i in range(n)])
            hids = [i for i in range(n) if row[f"lost{i}"] == "0"]
            est = np.array([[float(row[f"est_x{i}"]), float(row[f"est_y{i}"])] for i in hids]).reshape(-1, 2)
            acc.update(list(range(n)), hids, mm.distances.norm2squared_matrix(truth, est, max_d2=radius * radius))
    mh = mm.metrics.create()
    names = ["mota", "idf1", "num_switches", "num_misses", "num_false_positives", "num_objects", "idtp"]
    summary = mh.compute_many(list(accs.values()), metrics=names, names=list(accs), generate_overall=True)
    overall = summary.loc["OVERALL"]
    counts = ours["identity"]
    assert counts["switches"] == overall["num_switches"], (counts, overall)
    assert counts["misses"] == overall["num_misses"] and counts["false_positives"] == overall["num_false_positives"]
    assert counts["objects"] == overall["num_objects"] and counts["idtp"] == overall["idtp"]
    assert math.isclose(ours["mota"], overall["mota"], rel_tol=1e-12), (ours["mota"], overall["mota"])
    assert math.isclose(ours["idf1"], overall["idf1"], rel_tol=1e-12), (ours["idf1"], overall["idf1"])
    assert counts["switches"] > 0 or counts["misses"] > 0, "the runs exercise the measures"
    assert sum(ours["switch_causes"].values()) == counts["switches"], "each switch has one cause in the account"


@pytest.fixture(scope="module")
def large_search(root, tmp_path_factory):
    """A scenario whose search target is as large as validation admits (64
    targets of 16 384 points): its tables take about 20 s to build
    (reliability, fourth round, item 5)."""
    import json
    import random

    with open(root / "scenarios" / "paper_tracking.json") as f:
        s = json.load(f)
    r = random.Random(1)
    s["search"] = [{"points": [[r.random(), r.random(), 1.0 / 16384 * (1 - 1e-12)] for _ in range(16384)]}
                   for _ in range(64)]
    path = tmp_path_factory.mktemp("large") / "large_search.json"
    path.write_text(json.dumps(s))
    return str(path)


@pytest.mark.parametrize(
    "call",
    [
        "activesense.simulate('scenarios/paper_tracking.json', policy='greedy', runs=2, steps=10**6, backend='cpu')",
        "activesense.plan('scenarios/three_cameras.json', search='exhaustive', backend='reference')",
        "activesense.Engine('scenarios/three_cameras.json', backend='reference').plan('exhaustive')",
        "activesense.plan(LARGE, search='greedy', backend='cpu')",
        "activesense.Engine(LARGE, backend='cpu')",
        "activesense.simulate(LARGE, policy='greedy', runs=1, steps=5, backend='cpu')",
    ],
    ids=["simulate", "plan", "engine-plan", "plan-large-search", "engine-large-search", "simulate-large-search"],
)
def test_ctrl_c_interrupts_a_long_native_call_within_a_second(root, call, request):
    """Ctrl-C (SIGINT) during a long native call raises KeyboardInterrupt
    promptly (reliability, third round, item 4): the call runs on a thread of
    its own, the main thread checks for signals every 50 ms, and the work
    unwinds from its progress hook. Building a problem's tables checks too
    (fourth round, item 5), the `Engine` constructor included."""
    import signal
    import subprocess
    import sys
    import time

    if "LARGE" in call:
        call = call.replace("LARGE", repr(request.getfixturevalue("large_search")))
    script = (
        "import time, activesense\n"
        "print('started', flush=True)\n"
        "t = time.monotonic()\n"
        "try:\n"
        f"    {call}\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', flush=True)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "started"
    time.sleep(1.5)
    assert proc.poll() is None, "the call ended before the signal: make it longer"
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    waited = time.monotonic() - sent
    assert "interrupted" in out, (out, err)
    assert waited < 1.0, f"KeyboardInterrupt came {waited:.2f} s after the signal"


BAD_WHOLE = [None, "3", 1.5, -1, 2**64, True, [1], float("nan")]


@pytest.mark.parametrize("bad", BAD_WHOLE, ids=repr)
@pytest.mark.parametrize(
    "call, argument",
    [
        (lambda p, v: activesense.simulate(p, policy="greedy", runs=v, steps=2, backend="cpu"), "runs"),
        (lambda p, v: activesense.simulate(p, policy="greedy", runs=1, steps=v, backend="cpu"), "steps"),
        (lambda p, v: activesense.simulate(p, policy="greedy", runs=1, steps=2, seed=v, backend="cpu"), "seed"),
        (lambda p, v: activesense.simulate(p, policy="greedy", runs=1, steps=2, miss_steps=v, backend="cpu"),
         "miss_steps"),
        (lambda p, v: activesense.plan(p, top=v, backend="cpu"), "top"),
        (lambda p, v: activesense.Engine(p, backend="cpu").candidates(v), "sensor"),
    ],
)
def test_python_argument_types_are_type_or_value_errors_naming_the_argument(root, call, argument, bad):
    """The Python argument classes of the third reliability round: every
    integer argument given a string, a float, a negative, 2^64, a bool, a
    list, NaN or None raises TypeError or ValueError naming it, never
    OverflowError or a native panic."""
    path = str(root / "scenarios" / "paper_tracking.json")
    with pytest.raises((TypeError, ValueError)) as e:
        call(path, bad)
    assert argument in str(e.value), str(e.value)
