"""A sweep's runs: one :class:`Job` per (point, seed), each with its key.

Every job's scenario is built here with ``from_dict``, so an unknown key or
an out-of-range value in any point fails before the first run starts, and so
does a grid that this machine's memory or, over Zenoh, the wire cannot take
(:func:`check_grids`).

A run's key is the blake2b hash (8 bytes, hex) of the resolved scenario's TOML
(``to_toml``, which includes the seed) and the runner, plus the ``execute``
function's path when one other than the runner's own is given: what ran
decides the key, so changing the base scenario, ``[set]`` or a point gives new
keys, while renaming the sweep or reordering its grid does not.
"""

from __future__ import annotations

import copy
import hashlib
import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from swarm.config import loader as scn
from swarm.config.schema import ScenarioError
from swarm.config.types import Scenario
from swarm.config.vocab import RUNNERS, Runner
from swarm.drivers.preflight import check_grid
from swarm.sweep.spec import Sweep, SweepError

DEFAULT_EXECUTE: dict[Runner, str] = {
    "inproc": "swarm.sweep.runner:execute_inproc",
    "zenoh": "swarm.sweep.runner:execute_zenoh",
}

Execute = Callable[[Scenario, Path | None], dict[str, Any]]


@dataclass(frozen=True)
class Job:
    """One run: picklable, so either backend can ship it to a worker."""

    key: str
    index: int  # the point's index in the sweep
    point: dict[str, Any]  # swept key -> value
    seed: int
    runner: Runner
    scenario: Scenario
    run_dir: str | None  # the zenoh runner's run folder (absolute); None in process
    execute: str  # "module:function", called as function(scenario, run_dir) -> summary


def resolve(path: str) -> Execute:
    """The function named ``module:function``."""
    module, sep, name = path.partition(":")
    if not sep or not module or not name:
        raise ValueError(f"expected module:function, got {path!r}")
    fn = getattr(importlib.import_module(module), name, None)
    if not callable(fn):
        raise ValueError(f"{path!r}: no function {name!r} in module {module!r}")
    return fn


def run_key(sc: Scenario, runner: Runner, execute: str | None = None) -> str:
    text = f"{scn.to_toml(sc)}\nrunner = {runner!r}\n"
    if execute is not None and execute != DEFAULT_EXECUTE[runner]:
        text += f"execute = {execute!r}\n"
    return hashlib.blake2b(text.encode(), digest_size=8).hexdigest()


def describe(point: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in point.items()) or "(no swept keys)"


def _apply(raw: scn.Raw, values: dict[str, Any]) -> scn.Raw:
    out = copy.deepcopy(raw)
    for key, value in values.items():
        scn.set_value(out, key, copy.deepcopy(value))
    return out


def _base_raw(sweep: Sweep) -> scn.Raw:
    """The base scenario's dict with ``[set]`` applied; each checked on its own."""
    try:
        raw = scn.raw_scenario(sweep.base)
        scn.from_dict(raw)
    except ScenarioError as exc:
        raise SweepError(sweep.file, "base", str(exc)) from None
    try:
        raw = _apply(raw, sweep.fixed)
        scn.from_dict(raw)
    except ScenarioError as exc:
        raise SweepError(sweep.file, "set", str(exc)) from None
    return raw


def make_job(sc: Scenario, index: int, point: dict[str, Any], runner: Runner,
             runs: Path | None, execute: str | None = None) -> Job:
    """The job running ``sc`` (its seed already set); ``runs`` is the folder of run files."""
    key = run_key(sc, runner, execute)
    run_dir = str((runs / key).resolve()) if runner == "zenoh" and runs is not None else None
    return Job(key, index, dict(point), sc.seed, runner, sc, run_dir, execute or DEFAULT_EXECUTE[runner])


def build_jobs(sweep: Sweep, runner: Runner, runs: Path, execute: str | None = None) -> list[Job]:
    """Every run of the sweep, in order (points in sweep order, then seeds), all checked."""
    if runner not in RUNNERS:
        raise SweepError(sweep.file, "--runner", f"must be one of {', '.join(RUNNERS)}, got {runner!r}")
    if execute is not None:
        try:
            resolve(execute)
        except (ImportError, ValueError) as exc:
            raise SweepError(sweep.file, "--execute", str(exc)) from None
    base = _base_raw(sweep)
    jobs: list[Job] = []
    for index, point in enumerate(sweep.points):
        for seed in sweep.seeds:
            try:
                sc = scn.from_dict(_apply(base, {**point, "seed": seed}))
            except ScenarioError as exc:
                raise SweepError(sweep.file, _at(sweep, index), f"point {describe(point)}: {exc}") from None
            jobs.append(make_job(sc, index, point, runner, runs, execute))
    return jobs


def _at(sweep: Sweep, index: int) -> str:
    """Where in the sweep file the point ``index`` comes from."""
    return "grid" if "grid" in sweep.spec else f"points[{index}]"


def check_grids(sweep: Sweep, jobs: Sequence[Job], available: int | None, at_once: int) -> None:
    """Every run's grid against ``available`` bytes (None: not checked), with
    ``at_once`` runs like it at a time, and, over Zenoh, against the wire
    (:func:`swarm.drivers.preflight.check_grid`); a SweepError names the first bad point."""
    for job in jobs:
        try:
            check_grid(job.scenario, job.runner, available, at_once)
        except ScenarioError as exc:
            raise SweepError(sweep.file, _at(sweep, job.index), f"point {describe(job.point)}: {exc}") from None
