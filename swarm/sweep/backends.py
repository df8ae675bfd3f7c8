"""Where the runs execute: a local process pool or a Dask distributed cluster.

Both call the same :func:`swarm.sweep.runner.run_one` on the same jobs and hand
each record, as it comes, to ``on_record`` in the parent process (which writes
it), so results and resuming are the same either way.

- Local: ``concurrent.futures.ProcessPoolExecutor`` with the multiprocessing
  "spawn" context, never fork (Zenoh hangs in a forked child; a fresh
  interpreter per worker also keeps runs independent of the parent's state).
  On an interrupt the queued runs are cancelled; running ones end with the
  workers (Ctrl-C reaches them too). A sweep killed outright (SIGKILL) takes
  its workers with it (:mod:`swarm.sweep.lifeline`).
- Dask: ``distributed.Client(address)``; every job is one task
  (``pure=False``: never taken from the cluster's cache). The workers need
  this package installed, in the same version. A task that the cluster loses
  (a worker that dies, ``KilledWorker``) becomes a failed record.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from typing import Any, Callable, Sequence

from swarm.sweep.jobs import Job
from swarm.sweep.lifeline import die_with_parent
from swarm.sweep.runner import failed, run_one

log = logging.getLogger(__name__)
OnRecord = Callable[[dict[str, Any]], None]


def _collect(future: Any, job: Job) -> dict[str, Any]:
    """The record a finished future holds; a failed record if the backend lost the run."""
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 (the worker died, was killed, or could not unpickle)
        log.warning("run %s: the backend failed: %s", job.key, exc)
        return failed(job, exc)


def run_local(jobs: Sequence[Job], workers: int, on_record: OnRecord) -> None:
    """Run ``jobs`` on ``workers`` spawned processes (at most one per job)."""
    n = max(1, min(workers, len(jobs)))
    pool = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                               initializer=die_with_parent, initargs=(os.getpid(),))
    log.debug("local pool of %d spawned workers", n)
    try:
        futures: dict[Future[dict[str, Any]], Job] = {pool.submit(run_one, job): job for job in jobs}
        for future in as_completed(futures):
            on_record(_collect(future, futures[future]))
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def run_dask(jobs: Sequence[Job], address: str, on_record: OnRecord) -> None:
    """Run ``jobs`` on the Dask cluster whose scheduler is at ``address`` (ConnectionError
    if it cannot be reached within distributed's connect timeout)."""
    from distributed import Client
    from distributed import as_completed as dask_completed

    try:
        client = Client(address)
    except OSError as exc:
        raise ConnectionError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    with client:
        log.info("dask scheduler %s: %d workers", address, len(client.nthreads()))
        futures = {client.submit(run_one, job, pure=False): job for job in jobs}
        for future in dask_completed(list(futures)):
            on_record(_collect(future, futures[future]))
