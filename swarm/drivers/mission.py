"""One mission from a resolved scenario to its run folder, with either runner:
what ``swarm run`` does, and what ``swarm.api.run`` does for a notebook.

:func:`refusal` says why a run cannot start (checked before the first step,
:mod:`swarm.drivers.preflight`); :func:`run_mission` runs it and writes the
folder: in process (:func:`~swarm.drivers.lockstep.run_inproc`, then
:func:`~swarm.outputs.run_folder.write_run`) or as a swarm of processes over
Zenoh (:func:`~swarm.drivers.runtime.run.run_zenoh`, whose world writes it).
:func:`run_coroutine` runs a coroutine from any thread, a notebook's (whose
event loop is already running) and a Dask worker's included.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import threading
from pathlib import Path
from typing import Any, Coroutine

from swarm.config.types import Scenario
from swarm.config.vocab import Runner, TimeMode
from swarm.drivers.live import LiveSpec
from swarm.outputs.recording import RecordLevel

log = logging.getLogger(__name__)


def refusal(sc: Scenario, out: Path, runner: Runner, mode: TimeMode, zenoh_config: str | None = None,
            agents_per_process: int = 1, secure: bool = False, live: LiveSpec | None = None,
            pace: float | None = None) -> str | None:
    """Why this run cannot start (None if it can); a grid that the machine or
    the wire cannot take raises ScenarioError."""
    from swarm.config.faults import FaultPlan
    from swarm.drivers.preflight import InputError, check_live, check_run, check_zenoh_config

    try:
        if runner == "inproc" and mode != "lockstep":
            raise InputError(f"--mode {mode}", "--runner inproc runs in lockstep only")
        if runner == "inproc":
            given = [flag for flag, on in (("--secure", secure), ("--zenoh-config", zenoh_config),
                                           ("--agents-per-process", agents_per_process != 1)) if on]
            if given:  # the in-process runner has no bus and no processes: these would be ignored
                raise InputError(given[0], "the in-process runner has no bus and no processes: use --runner zenoh")
        if runner == "zenoh" and zenoh_config:
            check_zenoh_config(zenoh_config)
        if runner == "zenoh" and agents_per_process != 1 and FaultPlan(sc).process_faults():
            raise InputError("--agents-per-process", "the scenario's [[faults]] crash, restart or freeze one "
                             "UAV's process: each UAV needs its own (leave it at 1)")
        if pace and mode != "lockstep":
            raise InputError("--pace", "paces the lockstep; realtime runs at the wall clock's pace")
        if live is not None:
            check_live(live, secure)
        check_run(sc, runner, out)
    except InputError as e:
        return str(e)
    return None


def run_inproc_folder(sc: Scenario, out: Path, record: RecordLevel = "none", live: LiveSpec | None = None,
                      pace: float | None = None) -> dict[str, Any]:
    """The mission in this process, its run folder written (with ``record``:
    its recording; ``live``: shown on a live view while it runs; ``pace``:
    at most this many times real time); its summary."""
    from swarm.drivers.lockstep import run_inproc
    from swarm.outputs.run_folder import write_run

    if live is None:
        result = run_inproc(sc, record=record, record_dir=out, pace=pace)
    else:
        from swarm.drivers.live import LiveSink
        from swarm.outputs.live import LiveServer

        server = LiveServer(sc, live.host, live.port)
        try:
            result = run_inproc(sc, record=record, record_dir=out, sinks=[LiveSink(sc, server.frame)], pace=pace)
        finally:
            server.close()
    summary = result.summary()
    maps, footprints = result.final_maps_and_footprints()
    rec = result.recorder
    write_run(out, sc, summary, rec.rows, maps, footprints, rec.snapshots, rec.strip.dropped)
    return summary


def run_mission(sc: Scenario, out: Path, runner: Runner, mode: TimeMode = "lockstep", zenoh_config: str | None = None,
                agents_per_process: int = 1, secure: bool = False, record: RecordLevel = "none",
                live: LiveSpec | None = None, pace: float | None = None) -> dict[str, Any] | None:
    """Run the mission and write ``out`` (``record``: the recording, ``mission.mcap``;
    ``live``: a live view and ``pace`` the lockstep's, :mod:`swarm.drivers.live`);
    its summary, or None if a process of the swarm failed (its log names why)."""
    if runner == "inproc":
        return run_inproc_folder(sc, out, record, live, pace)
    from swarm.drivers.runtime.run import run_zenoh

    summary: dict[str, Any] | None = run_coroutine(
        run_zenoh(sc, out, mode, zenoh_config, agents_per_process, secure, record, live, pace))
    return summary


class _ThreadLoop(asyncio.SelectorEventLoop):
    """An event loop for a thread other than the main one (a Dask worker's, a
    notebook's helper): only the main thread can take signals, so
    ``run_zenoh``'s stop signals are skipped there and the caller stops the run instead."""

    def add_signal_handler(self, sig: int, callback: Any, *args: Any) -> None:  # type: ignore[override]
        log.debug("signal %s not handled: not the main thread", sig)


def _run_here(coro: Coroutine[Any, Any, Any]) -> Any:
    if threading.current_thread() is threading.main_thread():
        return asyncio.run(coro)
    with asyncio.Runner(loop_factory=_ThreadLoop) as runner:
        return runner.run(coro)


def run_coroutine(coro: Coroutine[Any, Any, Any]) -> Any:
    """``coro``'s result, run to the end on a loop of its own: in this thread,
    or, if this thread already runs an event loop (a notebook's), in another."""
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return _run_here(coro)
    with concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="swarm-mission") as pool:
        return pool.submit(_run_here, coro).result()
