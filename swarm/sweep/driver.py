"""Running a sweep: check it all, skip what is done, run the rest, write the tables.

Resuming: a run whose file ``runs/<key>.json`` exists with status ``ok`` is
skipped; a failed one is run again, as is one with no file (the sweep was
stopped before it finished). Each finished run is written at once, atomically,
by this (the parent) process, so a sweep killed at any moment leaves whole
run files only, and running the same command again gives the same tables as
a sweep that was never stopped.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from swarm.config.vocab import Runner
from swarm.drivers.preflight import InputError, available_bytes, ensure_writable
from swarm.outputs.run_folder import write_json_atomic
from swarm.sweep.backends import run_dask, run_local
from swarm.sweep.jobs import Job, build_jobs, check_grids
from swarm.sweep.progress import Progress
from swarm.sweep.results import write_results
from swarm.sweep.spec import Sweep, SweepError, load_sweep

log = logging.getLogger(__name__)
RUNS = "runs"


@dataclass(frozen=True)
class Options:
    """The command's options; ``jobs`` None means the runner's default."""

    out: str | None = None
    jobs: int | None = None
    runner: Runner = "inproc"
    scheduler: str | None = None
    execute: str | None = None  # "module:function" run instead of the runner's mission
    plots: bool = True


@dataclass(frozen=True)
class Outcome:
    name: str
    out: Path
    total: int
    ran: int  # in this pass
    ok: int
    failed: int
    plots: int


def default_jobs(runner: Runner) -> int:
    """All cores in process; one swarm at a time over Zenoh (each is several processes)."""
    return (os.cpu_count() or 1) if runner == "inproc" else 1


def is_done(path: Path) -> bool:
    """Whether the run file at ``path`` holds an ok run."""
    try:
        return json.loads(path.read_text(encoding="utf-8")).get("status") == "ok"
    except (OSError, ValueError):
        return False


def run_jobs(name: str, jobs: Sequence[Job], runs: Path, workers: int, scheduler: str | None = None) -> int:
    """Run the jobs not done yet, writing each record at once; how many ran."""
    runs.mkdir(parents=True, exist_ok=True)
    # two points that resolve to the same scenario are one run (one key, one file)
    first: dict[str, Job] = {}
    for job in jobs:
        first.setdefault(job.key, job)
    unique = list(first.values())
    pending = [j for j in unique if not is_done(runs / f"{j.key}.json")]
    done = len(unique) - len(pending)
    log.info("sweep %s: %d runs, %d done before, %d to run", name, len(unique), done, len(pending))
    progress = Progress(name, len(unique), done)

    def on_record(record: dict[str, Any]) -> None:
        write_json_atomic(runs / f"{record['key']}.json", record)
        progress.update(record["status"] == "ok")

    if pending:
        try:
            if scheduler:
                run_dask(pending, scheduler, on_record)
            else:
                run_local(pending, workers, on_record)
        finally:
            progress.close()
    return len(pending)


def _checked(file: str, opts: Options) -> tuple[Sweep, Path, list[Job], int]:
    """The sweep, its folder, its jobs and its workers, all checked before any run
    starts: the file, every run's scenario and grid, then the folder (created)."""
    sweep = load_sweep(file)
    if opts.jobs is not None and opts.jobs < 1:
        raise SweepError(file, "--jobs", f"must be >= 1, got {opts.jobs}")
    out = Path(opts.out) if opts.out else Path("sweeps") / sweep.name
    jobs = build_jobs(sweep, opts.runner, out / RUNS, opts.execute)
    workers = opts.jobs or default_jobs(opts.runner)
    # on a cluster the runs hold the workers' memory, not this machine's
    check_grids(sweep, jobs, None if opts.scheduler else available_bytes(), max(1, min(workers, len(jobs))))
    try:
        ensure_writable(out / RUNS)
    except InputError as exc:
        raise SweepError(file, "--out", f"{out / RUNS}: {exc.message}") from None
    return sweep, out, jobs, workers


def run_sweep(file: str | Path, opts: Options = Options()) -> Outcome:
    """The whole sweep. Raises :class:`SweepError` before writing anything if the
    sweep, or any of its runs' scenarios, is bad."""
    sweep, out, jobs, workers = _checked(str(file), opts)
    if opts.scheduler and opts.jobs:
        log.warning("--jobs is ignored with --scheduler: the cluster's workers decide")
    ran = run_jobs(sweep.name, jobs, out / RUNS, workers, opts.scheduler)
    options = {"out": str(out), "jobs": None if opts.scheduler else workers, "runner": opts.runner, "scheduler": opts.scheduler,
               "execute": opts.execute}
    counts = write_results(out, sweep, jobs, options)
    plots = 0
    if opts.plots:
        from swarm.sweep.plot import draw_plots

        plots = len(draw_plots(out))
    return Outcome(sweep.name, out, len(jobs), ran, counts["ok"], counts["failed"], plots)
