"""The strip of snapshots (the chapter's Figs. 14.6-14.8): ``snapshots.png``,
and the maps it shows: ``snapshots.npz``.

One column per snapshot the recorder kept (``swarm.world.snapshots``: the
first detection of any target, each mode switch, the end). Top: the mission
(areas, UAV trails so far, footprints, true targets); below, one row per
UAV: its probability map in a gray colormap (0 black, 0.5 gray, 1 white).
matplotlib is imported only when the strip is drawn.

``snapshots.npz`` holds every UAV's map at each snapshot's step (float64, as
the UAV held it), one array per (step, UAV) named ``<step>.<uav id>``; a step
with two snapshots (an event's and the end's) keeps the later one's, the
end's final maps. :func:`read_snapshot_maps` reads it back.
"""

from __future__ import annotations

import os
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from swarm.config.ids import natural_sorted
from swarm.config.types import Scenario

PANEL_W_IN = 3.3  # one panel's width; its height follows the map's aspect
DPI = 100
EVENT_LINES = 3  # event lines in a column's title, then "+ n more"
DROPPED_SHOWN = 4  # dropped events named in the figure's title
TITLE_LINE_IN, LEGEND_IN, CHARS_PER_IN = 0.2, 0.3, 13  # the header: title lines, then the legend
AXIS_IN, MISSION_EXTRA_IN, MAP_EXTRA_IN = 0.6, 1.0, 0.45  # a panel's axis labels and title lines


class SnapshotView(Protocol):
    """What the strip needs of a snapshot (``swarm.world.snapshots.Snapshot``)."""

    @property
    def step(self) -> int: ...
    @property
    def t_s(self) -> float: ...
    @property
    def events(self) -> tuple[str, ...]: ...
    @property
    def end(self) -> bool: ...
    @property
    def target_xy(self) -> np.ndarray: ...
    @property
    def uavs(self) -> Mapping[str, tuple[float, float, float]]: ...
    @property
    def footprints(self) -> Mapping[str, np.ndarray]: ...
    @property
    def maps(self) -> Mapping[str, np.ndarray]: ...
    @property
    def modes(self) -> Mapping[str, str]: ...


def write_snapshot_maps(path: Path, snapshots: Sequence[SnapshotView]) -> None:
    """Every snapshot's maps to ``path`` (npz, compressed; atomically: a temporary file, then rename)."""
    arrays = {f"{snap.step}.{uid}": np.asarray(q) for snap in snapshots for uid, q in snap.maps.items()}
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)  # type: ignore[arg-type]
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_snapshot_maps(path: Path) -> dict[int, dict[str, np.ndarray]]:
    """Step -> UAV id -> its map, from a file of :func:`write_snapshot_maps`; steps
    in increasing order, ids in natural order."""
    by_step: dict[int, dict[str, np.ndarray]] = {}
    with np.load(path) as npz:
        for name in npz.files:
            step, _, uid = name.partition(".")
            by_step.setdefault(int(step), {})[uid] = npz[name]
    return {k: {u: by_step[k][u] for u in natural_sorted(by_step[k])} for k in sorted(by_step)}


def draw_snapshots(
    path: str, sc: Scenario, rows: list[dict[str, Any]], snapshots: Sequence[SnapshotView], dropped: Sequence[str] = ()
) -> None:
    """Write the strip to ``path`` (atomically: a temporary file, then rename)."""
    import matplotlib.pyplot as plt
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    from swarm.outputs.figures import shown_maps, uav_colours

    every = natural_sorted({u for s in snapshots for u in (*s.maps, *s.uavs)})
    colours = uav_colours(every)
    ids = shown_maps(every)
    ncols, nrows = max(1, len(snapshots)), 1 + len(ids)
    bx, by = sc.mission.size_m
    map_h_in = (PANEL_W_IN - AXIS_IN) * by / bx
    width_in = PANEL_W_IN * ncols + 1.0
    title = _title(sc, dropped, width_in, f" Maps of {len(ids)} of the {len(every)} UAVs." if len(ids) < len(every) else "")
    heights_in = [map_h_in + MISSION_EXTRA_IN] + [map_h_in + MAP_EXTRA_IN] * len(ids)
    header_in = TITLE_LINE_IN * (title.count("\n") + 1) + LEGEND_IN
    fig, axes = plt.subplots(nrows, ncols, figsize=(width_in, sum(heights_in) + header_in), squeeze=False,
                             layout="constrained", gridspec_kw={"height_ratios": heights_in})
    for col, snap in enumerate(snapshots):
        _draw_mission(axes[0][col], sc, rows, snap, colours)
        for row, uid in enumerate(ids, start=1):
            _draw_map(axes[row][col], sc, uid, snap)
    for ax in axes[:, 1:].flat:
        ax.set_ylabel("")
        ax.tick_params(labelleft=False)
    fig.get_layout_engine().set(h_pad=0.1, hspace=0.04)  # type: ignore[union-attr, call-arg]
    fig.suptitle(title, fontsize=10)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=8, frameon=False)
    if ids:
        gray = ScalarMappable(norm=Normalize(0.0, 1.0), cmap="gray")
        fig.colorbar(gray, ax=axes[1:, :], shrink=0.9, fraction=0.02, pad=0.01,
                     label="P(target in cell): 0 black, 0.5 gray, 1 white")
    tmp = f"{path}.tmp.png"
    fig.savefig(tmp, dpi=DPI)
    plt.close(fig)
    os.replace(tmp, path)


def _title(sc: Scenario, dropped: Sequence[str], width_in: float, some: str = "") -> str:
    every = sc.metrics.every_steps
    lines = [f"{sc.name} (seed {sc.seed}): snapshots at the first detection of a target, at each mode switch "
             f"of a UAV, and at the end.{some}",
             f"The maps reach the recorder every {every} steps ({every * sc.mission.dt_s:g} s): an event's "
             f"column is at the first such step at or after it."]
    if dropped:
        named = "; ".join(dropped[:DROPPED_SHOWN]) + ("; ..." if len(dropped) > DROPPED_SHOWN else ".")
        lines.append(f"{len(dropped)} later event(s) not shown: {named}")
    chars = max(40, int(width_in * CHARS_PER_IN))
    return "\n".join(textwrap.fill(line, chars) for line in lines)


def _column_title(snap: SnapshotView) -> str:
    head = f"end: t = {snap.t_s:.1f} s" if snap.end else f"t = {snap.t_s:.1f} s"
    events = [e for e in snap.events if e != "end"]
    lines = [f"({e})" for e in events[:EVENT_LINES]]
    if len(events) > EVENT_LINES:
        lines.append(f"(+ {len(events) - EVENT_LINES} more)")
    return "\n".join([head, *lines])


def _draw_mission(ax: Any, sc: Scenario, rows: list[dict[str, Any]], snap: SnapshotView, colours: dict[str, str]) -> None:
    from matplotlib.patches import Polygon

    from swarm.outputs.figures import MAPS_SHOWN, draw_area

    draw_area(ax, sc)
    upto = [r for r in rows if r["step"] <= snap.step]
    for uid, colour in colours.items():
        trail = np.array([r["uavs"][uid][:2] for r in upto if uid in r["uavs"]]).reshape(-1, 2)
        if len(trail):
            ax.plot(trail[:, 0], trail[:, 1], color=colour, lw=0.9, label=uid if len(colours) <= MAPS_SHOWN else None)
        if uid in snap.uavs:
            ax.plot(*snap.uavs[uid][:2], marker="^", color=colour, ms=6)
        poly = snap.footprints.get(uid)
        if poly is not None and len(poly) >= 3:
            ax.add_patch(Polygon(poly, closed=True, fill=False, ec=colour, lw=1.0))
    xy = np.asarray(snap.target_xy, dtype=float).reshape(-1, 2)
    ax.plot(xy[:, 0], xy[:, 1], ls="none", marker="*", color="red", ms=8, label="target" if len(xy) else None)
    ax.set_title(_column_title(snap), fontsize=8, loc="left")
    ax.tick_params(labelsize=7)
    ax.xaxis.label.set_size(7)
    ax.yaxis.label.set_size(7)


def _draw_map(ax: Any, sc: Scenario, uid: str, snap: SnapshotView) -> None:
    bx, by = sc.mission.size_m
    q = snap.maps.get(uid)
    ax.set_aspect("equal")
    ax.set_xlim(0, bx)  # no margin: white around a map would read as probability 1
    ax.set_ylim(0, by)
    if q is not None:
        ax.imshow(q, cmap="gray", vmin=0.0, vmax=1.0, origin="lower", extent=(0, bx, 0, by),
                          interpolation="nearest")
    ax.set_title(f"{uid}: {snap.modes.get(uid, 'no map' if q is None else '?')}", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=7)
    ax.tick_params(labelsize=7)
