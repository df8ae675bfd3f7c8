"""What a run needs from the machine and the wire, checked before its first step.

The scenario's own checks (:mod:`swarm.config.check`) know nothing of the
machine or the wire: the config ring imports no implementation. These do,
and ``swarm run`` (either runner) and ``swarm sweep`` (every run, before the
first starts) call them, so that such a run stops at once with one line
naming what is wrong (exit status 2) instead of a traceback, or a timeout,
after minutes:

- the map's memory: every UAV holds its probability map and copies of it
  (its fusion's working copies and checkpoints, its reports), the driver
  the oracle's. :func:`floor_bytes` counts ``MAPS_PER_UAV`` maps per UAV
  and ``SHARED_MAPS`` more: a floor, measured (at 4 M cells, 2 and 4 UAVs:
  4.1 maps a UAV under ``fusion.strategy = "none"``, 6 to 7 under
  ``replay``; ``consensus`` holds two more per peer it hears), so a run is
  refused only when even the floor exceeds the machine's available memory
  (``MemAvailable``); a run that passes may still run short;
- the wire: over Zenoh every agent's map crosses the wire (its reports on
  metric steps, its final map), and a map of more than
  :data:`swarm.protocol.wire.MAX_CELLS` cells does not decode, so the zenoh
  runner refuses such a grid before any process starts. In process no map
  crosses a wire: the same grid runs there if memory allows;
- the output folder: created (with its parents) and proved writable with a
  probe file, removed again (:func:`ensure_writable`); over Zenoh, the
  ``--zenoh-config`` file, loaded as every process of the run will;
- the live view's port (``--live``), free on its address.

Grid problems raise :class:`~swarm.config.schema.ScenarioError` at
``mission.cell_m`` (the CLI reports it as every scenario error); a folder
that cannot be written raises :class:`InputError`.
"""

from __future__ import annotations

import logging
import os
import socket
from pathlib import Path
from typing import TYPE_CHECKING

from swarm.config.schema import ScenarioError
from swarm.config.types import Scenario
from swarm.config.vocab import Runner
from swarm.core.grid import Grid
from swarm.core.probmap import MAP_DTYPE
from swarm.protocol.wire import MAX_CELLS

if TYPE_CHECKING:
    from swarm.drivers.live import LiveSpec

log = logging.getLogger(__name__)
MAPS_PER_UAV = 4  # the measured floor (see above)
SHARED_MAPS = 1  # the oracle's fold, held by the driver (the world process over Zenoh)
MEMINFO = Path("/proc/meminfo")
GRID_KEY = "mission.cell_m"  # the key a grid problem is reported at
ERROR_CHARS = 300  # of Zenoh's message on a bad config file (it may quote the whole file)


class InputError(ValueError):
    """Bad input that is not the scenario's: ``what`` names it (``--out DIR``)."""

    def __init__(self, what: str, message: str) -> None:
        self.what, self.message = what, message
        super().__init__(f"{what}: {message}")

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        return (type(self), (self.what, self.message))


def bytes_text(n: float) -> str:
    """``n`` bytes for a person, to three figures: 7.28 TiB, 23.0 GiB, 684 KiB, 512 B."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1000 or unit == "PiB":
            decimals = 0 if unit == "B" or abs(n) >= 100 else 1 if abs(n) >= 10 else 2
            return f"{n:.{decimals}f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")


def map_shape(sc: Scenario) -> tuple[int, int]:
    """The map's (ny, nx); a ScenarioError if there are too many cells to count."""
    try:
        return Grid(sc.mission.size_m, sc.mission.cell_m).shape
    except OverflowError:
        bx, by = sc.mission.size_m
        raise ScenarioError(GRID_KEY, f"{sc.mission.cell_m:g} m cells over {bx:g} x {by:g} m "
                            "are too many to count") from None


def map_text(sc: Scenario) -> str:
    """The map's size in cells and metres, for a message."""
    (ny, nx), (bx, by) = map_shape(sc), sc.mission.size_m
    return f"the map of {nx} x {ny} cells ({bx:g} x {by:g} m in cells of {sc.mission.cell_m:g} m)"


def map_bytes(sc: Scenario) -> int:
    """The memory of one of ``sc``'s maps."""
    ny, nx = map_shape(sc)
    return ny * nx * MAP_DTYPE.itemsize


def maps_held(sc: Scenario) -> int:
    """The fewest maps a run of ``sc`` holds (see the module's docstring)."""
    return MAPS_PER_UAV * len(sc.uavs) + SHARED_MAPS


def floor_bytes(sc: Scenario) -> int:
    """The least memory a run of ``sc`` holds in maps."""
    return map_bytes(sc) * maps_held(sc)


def available_bytes() -> int | None:
    """The machine's available memory (``MemAvailable``; else the free pages); None if unknown."""
    try:
        for line in MEMINFO.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024  # kB
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return None


def memory_problem(sc: Scenario, available: int | None, runs_at_once: int = 1) -> str | None:
    """Why ``runs_at_once`` runs of ``sc`` cannot fit in ``available`` bytes; None if they may."""
    need = floor_bytes(sc) * runs_at_once
    if available is None or need <= available:
        return None
    maps, uavs = maps_held(sc), len(sc.uavs)
    if runs_at_once == 1:
        held = f"a run of {uavs} UAVs holds at least {maps} maps ({bytes_text(need)})"
    else:
        held = f"{runs_at_once} runs at once of {uavs} UAVs, at least {maps} maps each, hold {bytes_text(need)}"
    return (f"{map_text(sc)} takes {bytes_text(map_bytes(sc))}; {held}, but this machine "
            f"has {bytes_text(available)} available; use a larger {GRID_KEY} or a smaller mission.size_m")


def wire_problem(sc: Scenario) -> str | None:
    """Why the zenoh runner cannot carry ``sc``'s map; None if it can."""
    ny, nx = map_shape(sc)
    if ny * nx <= MAX_CELLS:
        return None
    return (f"{map_text(sc)} has {ny * nx} cells, more than the {MAX_CELLS} a map may have on the wire: "
            f"the zenoh runner cannot carry it; use a larger {GRID_KEY}, or --runner inproc")


def check_grid(sc: Scenario, runner: Runner, available: int | None, runs_at_once: int = 1) -> None:
    """Raise ScenarioError if ``runs_at_once`` runs of ``sc`` cannot fit in
    ``available`` bytes (None: not checked, e.g. runs on a cluster), else if its map
    cannot cross the wire (``runner`` zenoh)."""
    log.debug("%d run(s) hold at least %d bytes in maps; %s available", runs_at_once,
              floor_bytes(sc) * runs_at_once, available)
    problem = memory_problem(sc, available, runs_at_once)
    if problem is None and runner == "zenoh":
        problem = wire_problem(sc)
    if problem is not None:
        raise ScenarioError(GRID_KEY, problem)


def _is_file(path: Path) -> bool:
    """Whether something other than a folder is at ``path`` (False if it cannot be told)."""
    try:
        return path.exists() and not path.is_dir()
    except OSError:
        return False


def _reason(folder: Path, exc: OSError) -> str:
    if _is_file(folder):
        return "a file is in the way (not a folder)"
    blocking = next((p for p in folder.parents if _is_file(p)), None)
    if blocking is not None:
        return f"{blocking} is a file, not a folder"
    where = f" ({exc.filename})" if exc.filename and Path(exc.filename) != folder else ""
    return f"cannot create or write it: {exc.strerror or exc}{where}"


def ensure_writable(folder: Path, what: str = "--out") -> None:
    """Create ``folder`` and its parents if need be and prove it writable with a
    probe file (removed again); raise InputError naming ``what`` and the cause."""
    probe = folder / f".probe-{os.getpid()}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"{what} {folder}", _reason(folder, exc)) from None


def check_zenoh_config(path: str) -> None:
    """Raise InputError if Zenoh cannot load the config file at ``path``."""
    from swarm.bus.zenoh_bus import SessionError, make_config

    try:
        make_config(config_file=path)
    except SessionError as exc:  # zenoh's one error type: a missing file, or not a config
        raise InputError(f"--zenoh-config {path}", str(exc).split(" at /")[0][:ERROR_CHARS]) from None


def check_live(live: LiveSpec, secure: bool) -> None:
    """Raise InputError if the live view cannot serve where it is asked to
    (the port taken, an address not this machine's), or on a secured bus
    (the viewer would need credentials of its own, which the kit does not make)."""
    if secure:
        raise InputError("--live", "the secured bus has no credentials for a viewer: run without --secure")
    if live.port == 0:
        return  # any free port: nothing to check
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds: a port in TIME_WAIT is free
        try:
            s.bind((live.host, live.port))
        except OSError as exc:
            raise InputError(f"--live {live.port}", f"cannot listen on {live.host}:{live.port}: "
                             f"{exc.strerror or exc}") from None


def check_run(sc: Scenario, runner: Runner, out: Path) -> None:
    """Everything one run of ``sc`` here needs, checked: its grid, then its folder ``out``."""
    check_grid(sc, runner, available_bytes())
    ensure_writable(out)
