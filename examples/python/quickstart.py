"""Plan the shipped two-camera scenario from Python, then score placements in bulk.

Run from the repository root after `pip install .`:  python examples/python/quickstart.py
"""

import pathlib

import numpy as np

import activesense

scenario = pathlib.Path(__file__).resolve().parents[2] / "scenarios" / "paper_tracking.json"

# One call: the best placement of both cameras (exhaustive over 729 × 729).
plan = activesense.plan(scenario, search="exhaustive", backend="cpu")
print(f"best score {plan['score']:.4e} after {plan['evaluated']} placements in {plan['seconds'] * 1e3:.2f} ms")
for p in plan["placement"]:
    print(f"  sensor {p['sensor']}: candidate {p['candidate']}, joints {np.round(p['joints'], 3)}")

# An engine keeps the prepared scenario: score any placements you like.
engine = activesense.Engine(scenario, backend="cpu")
rng = np.random.default_rng(1)
placements = rng.integers(0, engine.candidate_counts, size=(100_000, 2), dtype=np.uint32)
scores = engine.score_batch(placements)
print(f"100 000 random placements: best {scores.max():.4e} ({scores.max() / plan['score']:.1%} of the optimum)")
