"""The cost of a swarm's size, for ``swarm bench`` (the in-process part).

A fleet of n UAVs (``[fleet]``, a line along the flying zone's lower edge,
the default mission otherwise) runs ``STEPS`` steps in process, for n in
``SIZES``. Per n:

- ``scale_inproc_step_ms``: wall time per step (the fleet's start-up, the
  first step, left out);
- ``scale_inproc_realtime_factor``: the mission's step (``mission.dt_s``)
  over that;
- ``scale_cpu_per_agent_step_ms``: the process's CPU time per step and UAV,
  and ``scale_cpu_per_agent_step_64_vs_4`` its ratio between 64 and 4 UAVs
  (``RATIO``; other sizes: between the largest and the smallest).

The same fleets as processes over Zenoh, start-up, memory and the realtime
mode's latencies are :mod:`swarm.bench.scale_zenoh`.
"""

from __future__ import annotations

import time
from typing import Any

from swarm.bench.runs import run_whole
from swarm.config import loader

SIZES = (4, 16, 64, 128)
RATIO = (4, 64)  # the sizes of the CPU ratio's key, when measured
STEPS = 100  # 30 s of mission: the replay store grows over a mission, so a few steps would flatter it


def _one(n: int, steps: int) -> tuple[float, float]:
    """(wall s, CPU s) per step of a fleet of ``n``, the first step left out."""
    fleet = loader.load(None, [f"fleet.count={n}", 'fleet.layout="line"', "fleet.altitudes_m=[239, 234]"])
    dt_s = fleet.mission.dt_s
    short = loader.with_overrides(fleet, f"mission.duration_s={dt_s:.17g}")
    full = loader.with_overrides(fleet, f"mission.duration_s={steps * dt_s:.17g}")
    w0, c0 = time.perf_counter(), time.process_time()
    run_whole(short, timeline=False)
    w1, c1 = time.perf_counter(), time.process_time()
    run_whole(full, timeline=False)
    w2, c2 = time.perf_counter(), time.process_time()
    wall = (w2 - w1) - (w1 - w0)  # the longer run less the one-step run: start-up cancels
    cpu = (c2 - c1) - (c1 - c0)
    return wall / (steps - 1), cpu / (steps - 1)


def scale_figures(sizes: tuple[int, ...] = SIZES, steps: int = STEPS) -> dict[str, Any]:
    """The figures of the module's docstring."""
    dt_s = loader.load(None).mission.dt_s
    step_ms: dict[str, float] = {}
    cpu_ms: dict[str, float] = {}
    for n in sizes:
        wall, cpu = _one(n, steps)
        step_ms[str(n)], cpu_ms[str(n)] = 1e3 * wall, 1e3 * cpu / n
    lo, hi = (str(n) for n in (RATIO if set(RATIO) <= set(sizes) else (min(sizes), max(sizes))))
    return {
        "scale_inproc_step_ms": step_ms,
        "scale_inproc_realtime_factor": {n: dt_s * 1e3 / ms for n, ms in step_ms.items()},
        "scale_cpu_per_agent_step_ms": cpu_ms,
        f"scale_cpu_per_agent_step_{hi}_vs_{lo}": cpu_ms[hi] / cpu_ms[lo],
    }
