"""The run folder: resolved scenario, summary, timeline and figures.

Every file is written atomically (a temporary file in the same folder, then
``os.replace``), so a reader never sees half a file and an interrupted run
leaves complete files or none.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

import numpy as np

from swarm.config import loader as scn
from swarm.config.types import Scenario
from swarm.outputs.provenance import provenance

if TYPE_CHECKING:
    from swarm.outputs.snapshots import SnapshotView

SUMMARY = "summary.json"
TIMELINE = "timeline.jsonl"
SCENARIO = "scenario.toml"
FIGURE = "mission.png"
SNAPSHOTS = "snapshots.png"
SNAPSHOT_MAPS = "snapshots.npz"


def default_run_dir(sc: Scenario, root: str = "runs") -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{stamp}-{sc.name}-s{sc.seed}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f"{base.name}-{n}")
    return path


def write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_json_atomic(path: Path, obj: Any) -> None:
    write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def write_lines_atomic(path: Path, rows: Iterable[Mapping[str, Any]]) -> None:
    write_text_atomic(path, "".join(json.dumps(r, separators=(",", ":")) + "\n" for r in rows))


def write_run(
    out: Path,
    sc: Scenario,
    summary: Mapping[str, Any],
    rows: list[dict[str, Any]],
    maps: Mapping[str, np.ndarray],
    footprints: Mapping[str, np.ndarray],
    snapshots: Sequence[SnapshotView] = (),
    dropped_events: Sequence[str] = (),
) -> None:
    """Write the run folder; ``snapshots`` (the recorder's, ending with the
    end) and the events it dropped make ``snapshots.png``, and their maps
    ``snapshots.npz``. Both runners write here, so this is where the summary
    gains the software's ``version`` and ``commit`` (:mod:`swarm.outputs.provenance`)."""
    from swarm.outputs.figures import (
        draw_mission,  # matplotlib: imported only when a figure is drawn
    )
    from swarm.outputs.snapshots import draw_snapshots, write_snapshot_maps

    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / SCENARIO, scn.to_toml(sc))
    write_lines_atomic(out / TIMELINE, rows)
    draw_mission(str(out / FIGURE), sc, rows, maps, footprints)
    if snapshots:
        draw_snapshots(str(out / SNAPSHOTS), sc, rows, snapshots, dropped_events)
        write_snapshot_maps(out / SNAPSHOT_MAPS, snapshots)
    write_json_atomic(out / SUMMARY, {**summary, **provenance()})


LISTED_UP_TO = 8  # UAVs named one by one in the paragraph; a bigger swarm is counted by mode


def _final_modes(agents: list[dict[str, Any]]) -> str:
    """Each UAV's final mode and tracks; for more than ``LISTED_UP_TO``, the
    count in each mode (the trackers named when few) and the tracks in all."""
    if len(agents) <= LISTED_UP_TO:
        return ", ".join(f"{a['id']} {a['final_mode']} ({a['tracks']} tracks)" for a in agents)
    by_mode: dict[str, list[str]] = {}
    for a in agents:  # in the summary's (natural) order
        by_mode.setdefault(a["final_mode"], []).append(a["id"])
    counted = []
    for mode, ids in sorted(by_mode.items(), key=lambda item: (-len(item[1]), item[0])):
        named = f" ({', '.join(ids)})" if mode == "target_tracking" and len(ids) <= LISTED_UP_TO else ""
        counted.append(f"{len(ids)} {mode}{named}")
    return f"{len(agents)} UAVs, {', '.join(counted)}; {sum(a['tracks'] for a in agents)} tracks held in all"


def result_paragraph(summary: Mapping[str, Any]) -> str:
    """The one-paragraph result the CLI prints."""
    parts = []
    st = summary["search_time_s"]
    parts.append(f"Search done at {st:.1f} s." if st is not None else "Search not done.")
    n = len(summary["targets"])
    if summary["all_found"]:
        parts.append(f"All {n} targets found by {summary['time_to_find_all_s']:.1f} s.")
    else:
        found = sum(t["first_detected_s"] is not None for t in summary["targets"])
        parts.append(f"{found} of {n} targets found.")
    seen = sorted(t["first_detected_s"] for t in summary["targets"] if t["first_detected_s"] is not None)
    if n > LISTED_UP_TO:  # a swarm's worth of targets: the first and the last seen
        if seen:
            parts.append(f"The first seen at {seen[0]:.1f} s, the last at {seen[-1]:.1f} s.")
    else:
        for t in summary["targets"]:
            if t["first_detected_s"] is not None:
                parts.append(f"{t['id']} first seen at {t['first_detected_s']:.1f} s by {t['first_detected_by']}.")
            else:
                parts.append(f"{t['id']} never seen.")
    parts.append(f"At the end: {_final_modes(summary['agents'])}.")
    wall = summary["wall_time_s"]
    factor = summary["sim_time_s"] / wall if wall > 0 else float("inf")
    speed = f"{factor:.0f}" if factor >= 10 else f"{factor:.2g}"  # 0.48x, not 0x
    parts.append(
        f"{summary['steps']} steps, {summary['sim_time_s']:.1f} s simulated in {wall:.2f} s of wall time "
        f"({speed}x real time, runner {summary['runner']})."
    )
    if summary.get("interrupted"):
        parts.append("INTERRUPTED: the run stopped early.")
    return " ".join(parts)
