"""One run of a sweep: :func:`run_one`, executed in a worker of either backend.

``run_one`` never raises: whatever goes wrong in the mission becomes a
``failed`` record with the error's message and traceback, so one bad run
does not stop the sweep. An interrupted mission (Ctrl-C reaches the workers
too) is a failed run, so that the next pass runs it again.

The missions themselves: :func:`execute_inproc` runs the in-process lockstep
driver and keeps only the summary (no timeline, not even built, and no
figure: throughput matters); :func:`execute_zenoh` runs the swarm of processes over Zenoh
(``run_zenoh``, lockstep), with its whole run folder at ``runs/<key>/``.
"""

from __future__ import annotations

import contextlib
import io
import logging
import threading
import time
import traceback
from pathlib import Path
from typing import Any

from swarm.config import loader as scn
from swarm.config.types import Scenario
from swarm.drivers.mission import run_coroutine
from swarm.outputs.run_folder import SUMMARY
from swarm.sweep.jobs import Job, resolve

log = logging.getLogger(__name__)
STDERR_TAIL = 2000  # characters of a failed zenoh run's captured stderr kept in its error


def execute_inproc(sc: Scenario, run_dir: Path | None = None) -> dict[str, Any]:
    """The mission in this process; its summary only."""
    from swarm.drivers.lockstep import run_inproc

    return run_inproc(sc, timeline=False).summary()


def execute_zenoh(sc: Scenario, run_dir: Path | None) -> dict[str, Any]:
    """The mission as a swarm of processes over Zenoh, in lockstep, writing ``run_dir``.

    The run's own progress line and log go to a buffer (in the main thread),
    not to the sweep's terminal; a failure's error ends with the buffer's tail.
    A retried run reuses its folder, less the earlier try's summary."""
    from swarm.drivers.runtime.run import run_zenoh

    if run_dir is None:
        raise ValueError("the zenoh runner needs a run folder")
    (run_dir / SUMMARY).unlink(missing_ok=True)  # a failed earlier try's: never taken for this one's
    buf = io.StringIO()
    main = threading.current_thread() is threading.main_thread()
    with contextlib.redirect_stderr(buf) if main else contextlib.nullcontext():
        summary = run_coroutine(run_zenoh(sc, run_dir, "lockstep", None))
    if summary is None:
        raise RuntimeError(f"the swarm failed; logs in {run_dir / 'logs'}\n{buf.getvalue()[-STDERR_TAIL:]}")
    return summary


def record(job: Job, status: str, summary: dict[str, Any] | None = None,
           error: dict[str, str] | None = None, wall_time_s: float | None = None) -> dict[str, Any]:
    """A run file's content. ``summary`` for an ok run, ``error`` for a failed one, else None."""
    return {
        "key": job.key,
        "point": job.point,
        "seed": job.seed,
        "runner": job.runner,
        "execute": job.execute,
        "status": status,
        "error": error,
        "wall_time_s": wall_time_s,
        "summary": summary,
        "scenario": scn.to_toml(job.scenario),
    }


def failed(job: Job, exc: BaseException, wall_time_s: float | None = None) -> dict[str, Any]:
    """The failed record of ``job`` for ``exc`` (raised in it, or by the backend)."""
    tb = "".join(traceback.format_exception(exc))
    return record(job, "failed", error={"message": f"{type(exc).__name__}: {exc}", "traceback": tb},
                  wall_time_s=wall_time_s)


def run_one(job: Job) -> dict[str, Any]:
    """Run one job; its record (never raises an ``Exception``)."""
    started = time.perf_counter()
    try:
        run_dir = Path(job.run_dir) if job.run_dir else None
        summary = resolve(job.execute)(job.scenario, run_dir)
        if summary.get("interrupted"):
            raise RuntimeError("the mission was interrupted")
    except Exception as exc:  # noqa: BLE001 (any failure of a run is recorded, the sweep goes on)
        log.warning("run %s (%s, seed %d) failed: %s", job.key, job.point, job.seed, exc)
        return failed(job, exc, time.perf_counter() - started)
    return record(job, "ok", summary=summary, wall_time_s=time.perf_counter() - started)
