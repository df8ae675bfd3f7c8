"""Search quality for ``swarm bench``, on a fixed subset of the search benchmark.

The cases (``CASE``): the default scenario with one search area over the
flying zone, no fixed targets and three constant-velocity targets drawn
from the seed (uniform in the flying zone, speeds uniform in [0, 6] m/s,
uniform headings: the chapter's Table 14.2 kind), 600 s, stopping once all
are found; seeds 1..20, the same every time. Missions run through
``swarm sweep``'s local pool on every core. A case not done within 600 s
counts as 600 s.

- ``search_time_chapter_mean_s``: the chapter's measure (PAPER.md section 9:
  until all targets are found or every UAV tracks) with the chapter's
  strategy and its switch rule (``guidance.search=chapter``,
  ``tracking.switch=on_detection``); ``search_time_chapter_max_s`` and
  ``search_time_chapter_done`` (the share done within 600 s) beside it;
- ``time_to_find_all_mean_s``: per strategy (``guidance.search``), until
  every target was seen, in a pure search (``tracking.min_searchers=2``:
  both UAVs keep searching, so the figure is the strategy's alone, not the
  trade between searching and tracking); ``found_all_within_600_s``: per
  strategy, the share of cases.
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
from pathlib import Path
from typing import Any

from swarm.config import loader as scn
from swarm.config.vocab import SEARCHES
from swarm.sweep.driver import run_jobs
from swarm.sweep.jobs import Job, make_job

HORIZON_S = 600.0
SEEDS = range(1, 21)
CASE = (
    'search_areas=[{kind="rect", min_m=[100, 100], max_m=[2460, 1420]}]',
    "targets=[]",
    "target_draw.count=3",
    'target_draw.motion="constant_velocity"',
    "target_draw.speed_mps=[0, 6]",
    'target_draw.within="flying_zone"',
    "mission.stop=all_found",
)
PURE_SEARCH = "tracking.min_searchers=2"  # the case's two UAVs keep searching


def _summaries(variants: dict[str, list[str]], seeds: range, horizon_s: float, workers: int) -> dict[str, list[dict[str, Any]]]:
    """Each variant's summaries over ``seeds``, run on the sweep pool."""
    jobs: list[Job] = []
    owners: dict[str, list[str]] = {}  # two variants that resolve to one scenario share its run
    for name, overrides in variants.items():
        for seed in seeds:
            sets = [*CASE, f"mission.duration_s={horizon_s:g}", *overrides, f"seed={seed}"]
            job = make_job(scn.load(None, sets), 0, {}, "inproc", None)
            jobs.append(job)
            owners.setdefault(job.key, []).append(name)
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp) / "runs"
        run_jobs("bench-search", jobs, runs, workers)
        out: dict[str, list[dict[str, Any]]] = {name: [] for name in variants}
        for key, names in owners.items():
            record = json.loads((runs / f"{key}.json").read_text(encoding="utf-8"))
            if record.get("status") != "ok":
                raise RuntimeError(f"a search bench mission failed: {record.get('error')}")
            for name in names:
                out[name].append(record["summary"])
    return out


def _times(summaries: list[dict[str, Any]], key: str, horizon_s: float) -> list[float]:
    return [horizon_s if s[key] is None else float(s[key]) for s in summaries]


def search_quality(workers: int | None = None, seeds: range = SEEDS, horizon_s: float = HORIZON_S) -> dict[str, Any]:
    """The figures of the module's docstring (``found_all_within_600_s``: within ``horizon_s``)."""
    variants = {"chapter-rule": ["guidance.search=chapter", "tracking.switch=on_detection"]}
    variants.update({name: [f"guidance.search={name}", PURE_SEARCH] for name in SEARCHES})
    got = _summaries(variants, seeds, horizon_s, workers or os.cpu_count() or 1)
    chapter = _times(got["chapter-rule"], "search_time_s", horizon_s)
    n = len(seeds)
    return {
        "search_time_chapter_mean_s": statistics.mean(chapter),
        "search_time_chapter_max_s": max(chapter),
        "search_time_chapter_done": sum(s["search_time_s"] is not None for s in got["chapter-rule"]) / n,
        "time_to_find_all_mean_s": {m: statistics.mean(_times(got[m], "time_to_find_all_s", horizon_s)) for m in SEARCHES},
        "found_all_within_600_s": {m: sum(s["all_found"] for s in got[m]) / n for m in SEARCHES},
    }
