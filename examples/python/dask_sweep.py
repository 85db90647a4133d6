"""Planning and batch scoring over a Dask cluster, the engines shipped to the workers.

An ``activesense.Engine`` pickles by its scenario, so Dask (or
multiprocessing, or Ray) ships it to a worker, which prepares it again. This
sweep plans every shipped tracking scenario with greedy, refine and exact
search on the workers, and scores a batch of ``paper_tracking`` placements
in chunks on the workers (the engine scattered to each once); then it does
the same work serially and checks that the results are equal, bit for bit.

    pip install "dask[distributed]"
    python examples/python/dask_sweep.py --workers 2 --rows 1000000
"""

from __future__ import annotations

import argparse
import hashlib
import pathlib
import sys
import time
from typing import Any, Dict, Optional

import numpy as np

import activesense

ROOT = pathlib.Path(__file__).resolve().parents[2]

SCENARIOS = [
    "paper_tracking",
    "three_cameras",
    "tracking_three_objects",
    "tracking_sides",
    "tracking_corner",
    "tracking_left_top",
    "tracking_opposite",
    "tracking_three_arms",
]
SEARCHES = ["greedy", "refine", "exact"]


def plan_task(engine: activesense.Engine, search: str) -> Dict[str, Any]:
    """One plan on a worker, without its wall time (which differs run to run)."""
    plan = engine.plan(search)
    plan.pop("seconds")
    return plan


def score_task(engine: activesense.Engine, rows: np.ndarray) -> np.ndarray:
    """One chunk of batch scores on a worker."""
    return engine.score_batch(rows)


def sweep(root: pathlib.Path, client: Optional[Any], batch_rows: int = 1_000_000, chunks: int = 16) -> Dict[str, Any]:
    """Every (scenario, search) plan and the batch's scores, on `client`'s
    workers (Dask) or here (``client=None``). The scores come back as a
    SHA-256 of their bytes, so that two sweeps compare exactly."""
    engines = {n: activesense.Engine(str(root / "scenarios" / f"{n}.json"), backend="cpu") for n in SCENARIOS}
    jobs = [(n, s) for n in SCENARIOS for s in SEARCHES]
    counts = engines["paper_tracking"].candidate_counts
    rows = np.random.default_rng(1).integers(0, counts[0], size=(batch_rows, len(counts))).astype(np.uint32)
    parts = np.array_split(rows, chunks)
    if client is None:
        plans = [plan_task(engines[n], s) for n, s in jobs]
        scores = [score_task(engines["paper_tracking"], p) for p in parts]
    else:
        plan_futures = [client.submit(plan_task, engines[n], s, pure=False) for n, s in jobs]
        shipped = client.scatter(engines["paper_tracking"], broadcast=True)
        score_futures = [client.submit(score_task, shipped, p, pure=False) for p in parts]
        plans, scores = client.gather(plan_futures), client.gather(score_futures)
    digest = hashlib.sha256(np.concatenate(scores).tobytes()).hexdigest()
    return {"plans": {f"{n}/{s}": p for (n, s), p in zip(jobs, plans)}, "scores": digest}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2, help="Dask worker processes (default 2)")
    parser.add_argument("--rows", type=int, default=1_000_000, help="placements batch-scored (default 10^6)")
    parser.add_argument("--chunks", type=int, default=16, help="chunks the batch is cut into (default 16)")
    args = parser.parse_args()
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        print('this example needs Dask: pip install "dask[distributed]"', file=sys.stderr)
        return 2
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            start = time.perf_counter()
            distributed = sweep(ROOT, client, args.rows, args.chunks)
            on_cluster = time.perf_counter() - start
    start = time.perf_counter()
    serial = sweep(ROOT, None, args.rows, args.chunks)
    here = time.perf_counter() - start
    print(f"{'scenario / search':<34} {'score':>14} {'gap':>8}  optimal")
    for key, plan in distributed["plans"].items():
        print(f"{key:<34} {plan['score']:>14.6g} {plan['gap']:>8.4f}  {plan['optimal']}")
    print(f"\n{len(distributed['plans'])} plans and {args.rows} batch scores: {on_cluster:.2f} s on "
          f"{args.workers} Dask workers (start-up and shipping included), {here:.2f} s serially")
    same = distributed == serial
    print("distributed results equal the serial ones" if same else "MISMATCH between distributed and serial results")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
