"""``sweep_missions_per_minute`` for ``swarm bench``.

The default mission with different seeds through the local spawned pool on
every core, into a temporary folder, exactly as ``swarm sweep`` runs them
(run files written, no tables). Two sweeps, of seeds 1..n1 and 1..n2, n1 = 2
x cores and n2 = 10 x cores (n2 = 4 x cores with ``quick``), each with a
fresh pool: the pool's start-up (fresh interpreters importing the package)
and the first n1 seeds cancel in the difference, so
``sweep_missions_per_minute`` = (n2 - n1) / (t2 - t1) is the rate of a long
sweep on the seeds n1 + 1..n2 (the same ones every time), and
``sweep_startup_s`` = t1 - n1 / rate what a sweep pays once.
``sweep_1000_missions_min`` is what the two give for the issue's 1000
missions.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
from pathlib import Path

from swarm.config import loader as scn
from swarm.sweep.driver import is_done, run_jobs
from swarm.sweep.jobs import make_job


def _timed_sweep(seeds: range, cores: int) -> float:
    base = scn.load(None)
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp) / "runs"
        jobs = [make_job(dataclasses.replace(base, seed=s), 0, {}, "inproc", runs) for s in seeds]
        t0 = time.perf_counter()
        run_jobs("bench", jobs, runs, cores)
        wall_s = time.perf_counter() - t0
        failed = [j.key for j in jobs if not is_done(runs / f"{j.key}.json")]
    if failed:
        raise RuntimeError(f"{len(failed)} of {len(jobs)} bench missions failed")
    return wall_s


def sweep_throughput(quick: bool = False, workers: int | None = None) -> dict[str, float]:
    cores = workers or os.cpu_count() or 1
    n1, n2 = 2 * cores, (4 if quick else 10) * cores
    t1 = _timed_sweep(range(1, n1 + 1), cores)
    t2 = _timed_sweep(range(1, n2 + 1), cores)
    per_min = (n2 - n1) / max(t2 - t1, 1e-9) * 60.0
    startup_s = max(t1 - n1 / per_min * 60.0, 0.0)
    return {
        "sweep_missions_per_minute": per_min,
        "sweep_startup_s": startup_s,
        "sweep_1000_missions_min": (startup_s + 1000 / per_min * 60.0) / 60.0,
    }
