"""The mission figure (the chapter's Figs. 14.6-14.8 view).

Left: the mission area, flying zone and search areas, UAV trails, current
footprints, true targets and their estimates with 3-sigma circles. Right:
every UAV's probability map in a gray colormap (0 black, 0.5 gray, 1 white),
titled with its id and mode; of a swarm of more than ``MAPS_SHOWN``, the
maps of ``MAPS_SHOWN`` UAVs spread over it in natural order (each map panel
costs about 0.15 s to draw: 64 of them took half a minute a run).
"""

from __future__ import annotations

import os
from typing import Any, Iterable, Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon, Rectangle  # noqa: E402

from swarm.config.ids import natural_sorted  # noqa: E402
from swarm.config.types import Scenario  # noqa: E402

UAV_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")
MAPS_SHOWN = 8


def shown_maps(ids: Iterable[str]) -> list[str]:
    """The UAVs whose maps a figure draws: all, or ``MAPS_SHOWN`` evenly
    spread over the natural order, the first and the last among them."""
    ordered = natural_sorted(ids)
    if len(ordered) <= MAPS_SHOWN:
        return ordered
    picks = np.linspace(0, len(ordered) - 1, MAPS_SHOWN).round().astype(int)
    return [ordered[i] for i in picks]


def draw_mission(
    path: str,
    scenario: Scenario,
    rows: list[dict[str, Any]],
    maps: Mapping[str, np.ndarray],
    footprints: Mapping[str, np.ndarray],
) -> None:
    """Write the figure to ``path`` (atomically: a temporary file, then rename)."""
    ids = shown_maps(maps)
    n_maps = len(ids)
    ncols = 1 + min(n_maps, 2)
    nrows = max(1, int(np.ceil(n_maps / 2)))
    fig = plt.figure(figsize=(6.5 * ncols, 4.2 * nrows))
    ax = fig.add_subplot(nrows, ncols, 1)
    draw_area(ax, scenario)
    colours = uav_colours(rows[-1]["uavs"] if rows else ids)
    _draw_trails(ax, rows, colours, footprints)
    _draw_targets(ax, rows)
    last: Mapping[str, Any] = rows[-1] if rows else {"t_s": 0.0, "agents": {}}
    some = f" (maps of {n_maps} of {len(maps)} UAVs)" if n_maps < len(maps) else ""
    ax.set_title(f"{scenario.name}: t = {last['t_s']:.1f} s{some}")
    for i, uid in enumerate(ids):
        col = 1 + i % 2 + (i // 2) * ncols
        _draw_map(fig.add_subplot(nrows, ncols, col + 1), scenario, uid, maps[uid], last["agents"].get(uid, {}))
    fig.tight_layout()
    tmp = f"{path}.tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def uav_colours(ids: Iterable[str]) -> dict[str, str]:
    """Each UAV's colour, in natural id order (the legend's order)."""
    return {uid: UAV_COLOURS[i % len(UAV_COLOURS)] for i, uid in enumerate(natural_sorted(ids))}


def draw_area(ax: Any, sc: Scenario) -> None:
    """The map's edge, the flying zone (dashed) and the search areas (khaki)."""
    bx, by = sc.mission.size_m
    ax.add_patch(Rectangle((0, 0), bx, by, fill=False, lw=1.5, ec="black"))
    zmin, zmax = sc.mission.flying_zone_min_m, sc.mission.flying_zone_max_m
    ax.add_patch(Rectangle(zmin, zmax[0] - zmin[0], zmax[1] - zmin[1], fill=False, ls="--", ec="gray", label="flying zone"))
    for area in sc.search_areas:
        if area.kind == "circle":
            cx, cy, r = area.circle()
            ax.add_patch(Circle((cx, cy), r, fc="khaki", alpha=0.35, ec="olive"))
        else:
            (x0, y0), (x1, y1) = area.rect()
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fc="khaki", alpha=0.35, ec="olive"))
    ax.set_xlim(-50, bx + 50)
    ax.set_ylim(-50, by + 50)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _draw_trails(ax: Any, rows: list[dict[str, Any]], colours: dict[str, str], footprints: Mapping[str, np.ndarray]) -> None:
    for uid, colour in colours.items():
        trail = np.array([r["uavs"][uid][:2] for r in rows if uid in r["uavs"]]).reshape(-1, 2)
        if len(trail):
            ax.plot(trail[:, 0], trail[:, 1], color=colour, lw=1.0, label=uid if len(colours) <= MAPS_SHOWN else None)
            ax.plot(*trail[-1], marker="^", color=colour, ms=8)
        poly = footprints.get(uid)
        if poly is not None and len(poly) >= 3:
            ax.add_patch(Polygon(poly, closed=True, fill=False, ec=colour, lw=1.2))


def _draw_targets(ax: Any, rows: list[dict[str, Any]]) -> None:
    if not rows:
        return
    paths = np.array([r["targets"] for r in rows], dtype=float)  # (steps, T, 2)
    for t in range(paths.shape[1]):
        ax.plot(paths[:, t, 0], paths[:, t, 1], color="red", lw=0.6, alpha=0.6)
        ax.plot(*paths[-1, t], marker="*", color="red", ms=10, label="target" if t == 0 else None)
    for agent in rows[-1]["agents"].values():
        for _, x, y, sigma in agent["tracks"]:
            ax.plot(x, y, marker="x", color="black", ms=7)
            ax.add_patch(Circle((x, y), 3 * sigma, fill=False, ec="black", lw=0.8))
    ax.legend(loc="upper right", fontsize=7)


def _draw_map(ax: Any, sc: Scenario, uid: str, q: np.ndarray, agent: dict[str, Any]) -> None:
    bx, by = sc.mission.size_m
    ax.imshow(q, cmap="gray", vmin=0.0, vmax=1.0, origin="lower", extent=(0, bx, 0, by), interpolation="nearest")
    ax.set_title(f"{uid}: {agent.get('mode', '?')}")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
