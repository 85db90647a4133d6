"""score_batch from Python against the Rust batch (`activesense bench`, batch
scoring of 10^6 placements on the paper scenario, cpu), in one run.

    python benches/python_batch.py [path/to/activesense]
"""

import json
import pathlib
import subprocess
import sys
import time

import numpy as np

import activesense

root = pathlib.Path(__file__).resolve().parents[1]
cli = sys.argv[1] if len(sys.argv) > 1 else str(root / "target" / "release" / "activesense")
engine = activesense.Engine(root / "scenarios" / "paper_tracking.json", backend="cpu")
rng = np.random.default_rng(7)
u32 = rng.integers(0, engine.candidate_counts, size=(1_000_000, 2), dtype=np.uint32)
i64 = u32.astype(np.int64)


def median_time(f, runs=9):
    f()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


t_u32 = median_time(lambda: engine.score_batch(u32))
t_i64 = median_time(lambda: engine.score_batch(i64))
bench = json.loads(subprocess.run([cli, "bench", "--backends", "cpu", "--json"], capture_output=True, text=True,
                                  check=True).stdout)
t_rust = next(m["seconds"] for m in bench["results"] if m["benchmark"].startswith("batch scoring"))
print(f"machine {bench['machine']}")
print(f"Rust batch (activesense bench, 10^6 placements): {t_rust * 1e3:.2f} ms")
print(f"Python score_batch, uint32 (read in place):      {t_u32 * 1e3:.2f} ms = {t_u32 / t_rust:.2f}x the Rust batch")
print(f"Python score_batch, int64 (converted):           {t_i64 * 1e3:.2f} ms = {t_i64 / t_rust:.2f}x the Rust batch")
