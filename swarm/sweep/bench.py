"""``sweep_missions_per_minute`` for ``swarm bench``.

The default mission with seeds 1..n (n = 2 x cores with ``quick``, else
4 x cores) through the local spawned pool on every core, into a temporary
folder, exactly as ``swarm sweep`` runs them (run files written, no tables):
missions per minute of wall time, the pool's start-up (fresh interpreters
importing the package) included.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from pathlib import Path

from swarm import scenario as scn
from swarm.sweep.driver import is_done, run_jobs
from swarm.sweep.jobs import make_job


def sweep_missions_per_minute(quick: bool = False, workers: int | None = None) -> float:
    cores = workers or os.cpu_count() or 1
    n = (2 if quick else 4) * cores
    base = scn.load(None)
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp) / "runs"
        jobs = [make_job(dataclasses.replace(base, seed=s), 0, {}, "inproc", runs) for s in range(1, n + 1)]
        t0 = time.perf_counter()
        run_jobs("bench", jobs, runs, cores)
        wall_s = time.perf_counter() - t0
        failed = [j.key for j in jobs if not is_done(runs / f"{j.key}.json")]
    if failed:
        raise RuntimeError(f"{len(failed)} of {n} bench missions failed")
    return n / wall_s * 60.0
