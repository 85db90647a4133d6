"""The whole Engine.plan call from Python against the plan's own `seconds`
(the whole Rust call: search, certified bound, result), greedy and
exhaustive on the paper scenario, cpu, median of 21 calls on one engine.

    python benches/python_plan.py
"""

import pathlib
import statistics
import time

import activesense

root = pathlib.Path(__file__).resolve().parents[1]
engine = activesense.Engine(root / "scenarios" / "paper_tracking.json", backend="cpu")
for search in ["greedy", "exhaustive"]:
    engine.plan(search)
    wall, inside = [], []
    for _ in range(21):
        t0 = time.perf_counter()
        plan = engine.plan(search)
        wall.append(time.perf_counter() - t0)
        inside.append(plan["seconds"])
    w, s = statistics.median(wall), statistics.median(inside)
    print(f"{search:<10} Engine.plan {w * 1e6:8.1f} µs, its seconds {s * 1e6:8.1f} µs, Python overhead {(w - s) * 1e6:6.1f} µs")
