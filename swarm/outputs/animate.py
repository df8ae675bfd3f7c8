"""A run's recording drawn: one step as the mission figure, or the whole
mission as an animation (the chapter's Figs. 14.6-14.8 in motion).

:func:`draw_step` hands a recorded step to the mission figure
(:func:`swarm.outputs.figures.draw_mission`). :func:`animate` draws the same
view once and moves it: the area, trails, footprints, targets and tracks on
the left, each UAV's map (the latest recorded at or before the frame's
step) beside it, titled with its mode; a frame every ``every`` steps, by
default every metric step (``metrics.every_steps``: the maps change only
then). ``.gif`` is written by matplotlib's Pillow writer, ``.mp4`` by ffmpeg
(H.264), the binary that ``imageio-ffmpeg`` ships. The file appears whole:
written under a temporary name, then renamed.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from swarm.core.grid import Grid  # noqa: E402
from swarm.outputs.figures import draw_area, draw_mission, shown_maps, uav_colours  # noqa: E402
from swarm.outputs.replay import Replay, footprints, timeline_rows  # noqa: E402

log = logging.getLogger(__name__)
DPI = 100
PANEL_IN = (6.4, 4.2)  # a panel's size in inches: at DPI, even pixel counts (H.264 needs them)


def draw_step(rep: Replay, step: int, out: Path) -> None:
    """The mission figure of one recorded step (PNG)."""
    st = rep.state(step)
    _, maps = rep.maps_at(st["step"])
    draw_mission(str(out), rep.scenario, timeline_rows(rep, st["step"]), maps, footprints(rep.scenario, st))


def frame_steps(rep: Replay, every: int | None) -> list[int]:
    """The steps drawn: every ``every``-th recorded one, and the last."""
    stride = every or rep.scenario.metrics.every_steps
    steps = rep.steps
    picked = steps[::stride]
    return picked if picked[-1] == steps[-1] else [*picked, steps[-1]]


def _writer(out: Path, fps: int) -> animation.AbstractMovieWriter:
    if out.suffix.lower() == ".gif":
        return animation.PillowWriter(fps=fps)
    if out.suffix.lower() == ".mp4":
        import imageio_ffmpeg

        matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
        return animation.FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    raise ValueError(f"{out}: an animation is a .mp4 or a .gif")


def animate(rep: Replay, out: Path, every: int | None = None, fps: int = 10) -> int:
    """Write the animation to ``out`` (.mp4 or .gif); the number of frames."""
    writer = _writer(out, fps)
    steps = frame_steps(rep, every)
    view = _View(rep)
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix}")
    try:
        with writer.saving(view.fig, str(tmp), DPI):
            for k in steps:
                view.show(k)
                writer.grab_frame()
        os.replace(tmp, out)
    finally:
        plt.close(view.fig)
        tmp.unlink(missing_ok=True)
    log.info("%d frames written: %s", len(steps), out)
    return len(steps)


class _View:
    """The figure, drawn once; :meth:`show` moves it to a step."""

    def __init__(self, rep: Replay) -> None:
        self.rep = rep
        uavs = [u.id for u in rep.scenario.uavs]
        self.ids = shown_maps(uavs) if rep.maps else []
        ncols, nrows = 1 + min(len(self.ids), 2), max(1, int(np.ceil(len(self.ids) / 2)))
        self.fig = plt.figure(figsize=(PANEL_IN[0] * ncols, PANEL_IN[1] * nrows))
        self.ax = self.fig.add_subplot(nrows, ncols, 1)
        self.index = {s["step"]: i for i, s in enumerate(rep.states)}
        self._scene(uavs)
        self.images, self.map_axes = self._maps(nrows, ncols)
        self.fig.tight_layout()

    def _scene(self, uavs: list[str]) -> None:
        """The area and the artists that move: trails, UAVs, footprints, targets."""
        draw_area(self.ax, self.rep.scenario)
        colours = uav_colours(uavs)
        states = self.rep.states
        nan = [np.nan, np.nan]
        self.track_xy = {u: np.array([[s["uavs"][u]["x_m"], s["uavs"][u]["y_m"]] if u in s["uavs"] else nan
                                      for s in states]) for u in uavs}
        self.trails = {u: self.ax.plot([], [], color=c, lw=1.0, label=u if len(uavs) <= 8 else None)[0]
                       for u, c in colours.items()}
        self.heads = {u: self.ax.plot([], [], marker="^", color=c, ms=8)[0] for u, c in colours.items()}
        self.feet = {u: Polygon(np.zeros((3, 2)), closed=True, fill=False, ec=c, lw=1.2) for u, c in colours.items()}
        for patch in self.feet.values():
            self.ax.add_patch(patch)
        self.targets = self.ax.plot([], [], ls="", marker="*", color="red", ms=10, label="target")[0]
        self.ax.legend(loc="upper right", fontsize=7)
        self.track_patches: list[Any] = []

    def _maps(self, nrows: int, ncols: int) -> tuple[dict[str, Any], dict[str, Any]]:
        """A gray map panel per shown UAV (0 black, 0.5 gray, 1 white), as the mission figure's."""
        sc = self.rep.scenario
        bx, by = sc.mission.size_m
        blank = np.full(Grid((bx, by), sc.mission.cell_m).shape, 0.5)
        images, axes = {}, {}
        for i, uid in enumerate(self.ids):
            ax = self.fig.add_subplot(nrows, ncols, 2 + i % 2 + (i // 2) * ncols)
            images[uid] = ax.imshow(blank, cmap="gray", vmin=0.0, vmax=1.0, origin="lower", extent=(0, bx, 0, by),
                                    interpolation="nearest")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            axes[uid] = ax
        return images, axes

    def show(self, step: int) -> None:
        st = self.rep.state(step)
        self._uavs(st, self.index[st["step"]])
        targets = np.array(st["targets"], dtype=float).reshape(-1, 2)
        self.targets.set_data(targets[:, 0], targets[:, 1])
        self._tracks(st)
        self.ax.set_title(f"{self.rep.scenario.name}: t = {st['t_s']:.1f} s")
        _, maps = self.rep.maps_at(st["step"])
        for uid, image in self.images.items():
            if uid in maps:
                image.set_data(maps[uid])
            self.map_axes[uid].set_title(f"{uid}: {st['uavs'].get(uid, {}).get('mode', '?')}")

    def _uavs(self, st: dict[str, Any], i: int) -> None:
        """Trails up to the step's index ``i``, each UAV where it is, its footprint."""
        for uid, line in self.trails.items():
            xy = self.track_xy[uid][: i + 1]
            line.set_data(xy[:, 0], xy[:, 1])
            here = st["uavs"].get(uid)
            self.heads[uid].set_data([here["x_m"]] if here else [], [here["y_m"]] if here else [])
        feet = footprints(self.rep.scenario, st)
        for uid, patch in self.feet.items():
            poly = feet.get(uid)
            patch.set_visible(poly is not None and len(poly) >= 3)
            if poly is not None and len(poly) >= 3:
                patch.set_xy(poly)

    def _tracks(self, st: dict[str, Any]) -> None:
        for p in self.track_patches:
            p.remove()
        self.track_patches = []
        for u in st["uavs"].values():
            for _, x, y, sigma in u["tracks"]:
                self.track_patches.append(self.ax.add_patch(Circle((x, y), 3 * sigma, fill=False, ec="black", lw=0.8)))
                self.track_patches += self.ax.plot([x], [y], marker="x", color="black", ms=7)
