"""The Python API, for notebooks: run a mission, load a run or a sweep, as pandas tables.

    from swarm import api
    r = api.run("my.toml", "network.loss=0.3", seed=4)   # or None, a TOML string, a dict, a Scenario
    r.summary["all_found"], r.timeline, r.comm, r.maps(r.map_steps[-1]), r.dir
    r = api.load_run("runs/20250101-120000-default-s4")
    s = api.load_sweep("sweeps/loss"); s.results, s.aggregate

A facade over the drivers: :func:`run` does what ``swarm run`` does
(:mod:`swarm.drivers.mission`: the same checks before the first step, the
same runners, the same run folder), then reads the folder back with
:func:`load_run`, so a result is the same whether it was just run or
loaded later. Without ``out``, the run folder is the command's default,
``runs/<time>-<name>-s<seed>/`` under the current folder: kept, and found
where ``swarm run``'s are.

pandas is an optional extra (``pip install -e '.[analysis]'``); without it,
this module imports, and its functions raise an ImportError saying so.

The tables. ``timeline``: a row per step and UAV (``step``, ``t_s``,
``uav``, ``x_m``, ``y_m``, ``heading_rad``, ``detected``: the target ids in
its footprint, then its report: ``mode``, ``n_tracks``, ``tracks``,
``map_crc32``, ``map_entropy_bits`` (on metric steps), ``radio_bytes``, and
``radio_bytes_by_kind.<kind>`` where reported). ``comm``: a row per
directed radio link (``sender``, ``receiver``, ``sent``, ``delivered``,
``duplicated``, ``bytes_sent``, ``dropped.<cause>``, ``latency_s.<p50|p90|p99|max>``).
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm.config import loader as scn
from swarm.config.schema import ScenarioError
from swarm.config.types import Scenario
from swarm.config.vocab import Runner, TimeMode
from swarm.outputs.run_folder import SNAPSHOT_MAPS, SUMMARY, TIMELINE
from swarm.sweep.spec import flatten

if TYPE_CHECKING:
    import pandas as pd

PANDAS_HINT = "swarm.api needs pandas, an optional extra: pip install -e '.[analysis]' (or pip install pandas)"
RUN_OPTIONS = ("zenoh_config", "agents_per_process", "secure")  # run()'s **kw: swarm run's bus options
ScenarioLike = str | os.PathLike[str] | Mapping[str, Any] | Scenario | None


def _pandas() -> Any:
    try:
        import pandas
    except ImportError as e:
        raise ImportError(PANDAS_HINT) from e
    return pandas


class RunRefused(ValueError):
    """The run cannot start with these arguments (checked before the first step)."""


class RunFailed(RuntimeError):
    """A process of the swarm failed; its log, under the run folder's ``logs/``, says why."""


class MapsNotKept(LookupError):
    """The run folder has no maps of the asked step."""


def scenario_of(source: ScenarioLike = None, overrides: tuple[str, ...] = (), seed: int | None = None) -> Scenario:
    """The resolved scenario: the default (``source`` None), a file's path, a
    TOML text (a string with a newline, ``=`` or ``[`` that names no file), a
    dict (as a file holds) merged over the default, or a Scenario; then the
    ``KEY=VALUE`` overrides (as ``--set`` takes them), then the seed."""
    items = [*overrides, *([f"seed={seed}"] if seed is not None else [])]
    if source is None:
        return scn.load(None, items)
    if isinstance(source, Scenario):
        return scn.with_overrides(source, *items)
    if isinstance(source, Mapping):
        return scn.load_table(dict(source), items)
    text = os.fspath(source)
    if isinstance(source, str) and not os.path.exists(text) and any(c in text for c in "\n=["):
        import tomllib

        try:
            table = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ScenarioError("", f"the scenario text is not valid TOML: {e}") from None
        return scn.load_table(table, items)
    return scn.load(text, items)


def run(scenario_or_path: ScenarioLike = None, *overrides: str, runner: Runner = "inproc", mode: TimeMode = "lockstep",
        seed: int | None = None, out: str | os.PathLike[str] | None = None, **kw: Any) -> RunResult:
    """Run a mission as ``swarm run`` would and return its result (see the module).

    ``overrides``: ``"KEY=VALUE"`` strings, as ``--set`` takes them; ``runner``:
    ``"inproc"`` (this process) or ``"zenoh"`` (a swarm of processes; from a
    notebook too); ``kw``: ``zenoh_config``, ``agents_per_process``, ``secure``.
    Raises ScenarioError (a bad scenario), RunRefused (the run cannot start),
    RunFailed (a process failed); an interrupted run returns, with
    ``summary["interrupted"]`` true."""
    from swarm.drivers.mission import refusal, run_mission
    from swarm.outputs.run_folder import default_run_dir

    _pandas()  # before the mission, not after it
    unknown = sorted(set(kw) - set(RUN_OPTIONS))
    if unknown:
        raise TypeError(f"run() got unexpected options {unknown}; it takes {list(RUN_OPTIONS)}")
    sc = scenario_of(scenario_or_path, overrides, seed)
    folder = Path(out) if out is not None else default_run_dir(sc)
    refused = refusal(sc, folder, runner, mode, **kw)
    if refused is not None:
        raise RunRefused(refused)
    if run_mission(sc, folder, runner, mode, **kw) is None:
        raise RunFailed(f"a process of the swarm failed; the logs are in {folder / 'logs'}")
    return load_run(folder)


def load_run(folder: str | os.PathLike[str]) -> RunResult:
    """The result of the run whose folder is ``folder`` (written by ``swarm run``,
    :func:`run`, or a sweep over Zenoh: ``runs/<key>/``)."""
    _pandas()
    return RunResult(Path(folder))


def load_sweep(folder: str | os.PathLike[str]) -> SweepResult:
    """The tables of the sweep whose folder is ``folder`` (``swarm sweep``'s)."""
    _pandas()
    return SweepResult(Path(folder))


class RunResult:
    """A run folder's results; the tables are read when first asked for."""

    def __init__(self, folder: Path) -> None:
        if not (folder / SUMMARY).is_file():
            raise FileNotFoundError(f"{folder} is not a run folder: it has no {SUMMARY}")
        self.dir = folder
        self.summary: dict[str, Any] = json.loads((folder / SUMMARY).read_text(encoding="utf-8"))

    def __repr__(self) -> str:
        s = self.summary
        return f"<RunResult {self.dir}: {s['scenario']} seed {s['seed']}, {s['steps']} steps, runner {s['runner']}>"

    @functools.cached_property
    def timeline(self) -> pd.DataFrame:
        """A row per step and UAV (see the module)."""
        path = self.dir / TIMELINE
        rows = [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line]
        table = [r for row in rows for r in _uav_rows(row)]
        return _pandas().DataFrame(table, columns=None if table else ["step", "t_s", "uav"])

    @functools.cached_property
    def comm(self) -> pd.DataFrame:
        """A row per directed radio link (see the module)."""
        links = self.summary.get("comm", {}).get("links", {})
        rows = []
        for name, counts in links.items():
            sender, _, receiver = name.partition("->")
            rows.append({"sender": sender, "receiver": receiver, **flatten(counts)})
        return _pandas().DataFrame(rows, columns=None if rows else ["sender", "receiver"])

    @functools.cached_property
    def _maps(self) -> dict[int, dict[str, np.ndarray]]:
        from swarm.outputs.snapshots import read_snapshot_maps

        path = self.dir / SNAPSHOT_MAPS
        return read_snapshot_maps(path) if path.is_file() else {}

    @property
    def map_steps(self) -> list[int]:
        """The steps whose maps the run folder keeps: its snapshots' (the first
        detection, mode switches, the end), in increasing order."""
        return list(self._maps)

    def maps(self, step: int | None = None) -> dict[str, np.ndarray]:
        """Each UAV's probability map at ``step`` (default: the last kept, the
        end), by id; only the :attr:`map_steps` are kept."""
        kept = self._maps
        if step is None and kept:
            step = max(kept)
        if step not in kept:
            where = f"steps {', '.join(map(str, kept))}" if kept else f"no step (no {SNAPSHOT_MAPS})"
            raise MapsNotKept(f"no maps of step {step} in {self.dir}: it keeps those of {where}")
        return dict(kept[step])


class SweepResult:
    """A sweep folder's tables: ``results`` (a row per run), ``aggregate`` (per
    point and measure: mean and 95 % interval), ``info`` (``sweep.json``)."""

    def __init__(self, folder: Path) -> None:
        from swarm.sweep.results import AGGREGATE, RESULTS, SWEEP

        missing = [name for name in (RESULTS, AGGREGATE, SWEEP) if not (folder / name).is_file()]
        if missing:
            raise FileNotFoundError(f"{folder} is not a finished sweep's folder: it has no {', '.join(missing)}")
        pandas = _pandas()
        self.dir = folder
        self.info: dict[str, Any] = json.loads((folder / SWEEP).read_text(encoding="utf-8"))
        self.results: pd.DataFrame = pandas.read_csv(folder / RESULTS)
        self.aggregate: pd.DataFrame = pandas.read_csv(folder / AGGREGATE)

    def __repr__(self) -> str:
        return f"<SweepResult {self.dir}: {self.info['name']}, {len(self.results)} runs, {self.info['points']} points>"


def _uav_rows(row: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The timeline rows of one step (a ``timeline.jsonl`` line), a row per UAV."""
    out = []
    for uid, pose in row["uavs"].items():
        report = dict(row["agents"].get(uid, {}))
        tracks = report.pop("tracks", None)
        out.append({
            "step": row["step"], "t_s": row["t_s"], "uav": uid,
            "x_m": pose[0], "y_m": pose[1], "heading_rad": pose[2],
            "detected": row["detected"].get(uid, []),
            "mode": report.pop("mode", None),
            "n_tracks": None if tracks is None else len(tracks), "tracks": tracks,
            **flatten(report),
        })
    return out
