"""The sweep's tables, made from the run files ``runs/<key>.json`` alone.

They are written (atomically) after the runs, from the files, so they are the
same whether the sweep ran in one pass or was resumed, locally or on Dask.

``results.csv``: one row per run of the sweep whose file exists, in run order
(points in sweep order, then seeds); columns: the swept keys, ``seed``,
``status``, ``search_time_s``, ``time_to_find_all_s``, ``all_found``, ``steps``,
then every key of the summaries' ``metrics`` (sorted; a metric that is a table
gives a column per key, named ``<metric>.<key>``). No wall-clock column
(``wall_time_s`` is in the run files only), so two sweeps of the same file give
the same bytes. Floats are written as Python's shortest round-trip ``repr``,
None as an empty cell, booleans as ``true``/``false``, arrays and tables as
JSON; a failed run's row has empty result cells.

``aggregate.csv``: per point (the swept values) and per measure, over the
point's ok runs: ``runs`` (ok runs), ``n`` (runs where the value is present),
``mean``, ``ci95_low``, ``ci95_high``: the Student t 95 % interval of the
mean, ``mean -/+ t(0.975, n-1) * sd / sqrt(n)`` with the sample sd; for
``n = 1`` the interval is the mean itself, for ``n = 0`` all three are empty.
Missing values (``search_time_s`` and ``time_to_find_all_s`` are None when
the search did not finish; any non-numeric or non-finite value) are skipped,
so ``n`` counts only present values. ``all_found`` counts as 1 or 0: its mean
is the fraction of runs that found every target.

``sweep.json``: the sweep file's content, its name, base, seeds and swept
keys, the number of points and of runs (ok, failed), the command's options,
and the software's ``version`` and ``commit`` (:mod:`swarm.outputs.provenance`).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import math
import statistics
from pathlib import Path
from typing import Any, Sequence

from swarm.outputs.provenance import provenance
from swarm.outputs.run_folder import write_json_atomic, write_text_atomic
from swarm.sweep.jobs import Job
from swarm.sweep.spec import Sweep, flatten

log = logging.getLogger(__name__)
RESULTS, AGGREGATE, SWEEP = "results.csv", "aggregate.csv", "sweep.json"
TOP_FIELDS = ("search_time_s", "time_to_find_all_s", "all_found", "steps")
Pairs = list[tuple[Job, dict[str, Any]]]


def read_records(runs: Path, jobs: Sequence[Job]) -> Pairs:
    """Each job whose run file exists, with its record, in job order."""
    out: Pairs = []
    for job in jobs:
        path = runs / f"{job.key}.json"
        if path.exists():
            out.append((job, json.loads(path.read_text(encoding="utf-8"))))
    return out


def cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int | str):
        return str(value)
    return json.dumps(value, sort_keys=True)


def metrics(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary's metrics, a table of them flattened into dotted names (``by_kind.header``)."""
    return flatten(summary.get("metrics", {}))


def metric_keys(pairs: Pairs) -> list[str]:
    keys = {k for _, rec in pairs if rec["status"] == "ok" for k in metrics(rec["summary"])}
    return sorted(keys)


def measures(pairs: Pairs) -> list[str]:
    """The result columns: the summary's top-level fields, then its metrics."""
    return [*TOP_FIELDS, *metric_keys(pairs)]


def values(summary: dict[str, Any]) -> dict[str, Any]:
    """Every measure of a run by its column name: the top-level fields, then the metrics."""
    return {**{name: summary[name] for name in TOP_FIELDS}, **metrics(summary)}


def _csv(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def results_csv(keys: Sequence[str], pairs: Pairs) -> str:
    names = measures(pairs)
    rows = []
    for job, rec in pairs:
        found = values(rec["summary"]) if rec["status"] == "ok" else {}
        results = [cell(found.get(m)) for m in names]
        rows.append([*(cell(job.point[k]) for k in keys), str(job.seed), rec["status"], *results])
    return _csv([*keys, "seed", "status", *names], rows)


def number(x: Any) -> float | None:
    """``x`` as a float for aggregation; None if missing, not a number or not finite."""
    if isinstance(x, bool):
        return float(x)
    if isinstance(x, int | float) and math.isfinite(x):
        return float(x)
    return None


def ci95(values: Sequence[float]) -> tuple[float | None, float | None, float | None]:
    """Mean and Student t 95 % interval; for one value the mean thrice; for none, Nones."""
    n = len(values)
    if n == 0:
        return None, None, None
    mean = math.fsum(values) / n
    if n == 1:
        return mean, mean, mean
    from scipy import (
        stats,  # here: the workers import this package, and need no scipy.stats
    )

    half = float(stats.t.ppf(0.975, n - 1)) * statistics.stdev(values) / math.sqrt(n)
    return mean, mean - half, mean + half


def aggregate_csv(sweep: Sweep, pairs: Pairs) -> str:
    names = measures(pairs)
    rows = []
    for index, point in enumerate(sweep.points):
        oks = [values(rec["summary"]) for job, rec in pairs if job.index == index and rec["status"] == "ok"]
        for name in names:
            present = [x for x in (number(v.get(name)) for v in oks) if x is not None]
            mean, lo, hi = ci95(present)
            rows.append([*(cell(point[k]) for k in sweep.keys), name, str(len(oks)), str(len(present)),
                         cell(mean), cell(lo), cell(hi)])
    return _csv([*sweep.keys, "metric", "runs", "n", "mean", "ci95_low", "ci95_high"], rows)


def write_results(out: Path, sweep: Sweep, jobs: Sequence[Job], options: dict[str, Any]) -> dict[str, int]:
    """Write the three files from ``out/runs``; the counts of runs: total, ok, failed, missing."""
    pairs = read_records(out / "runs", jobs)
    counts = {
        "total": len(jobs),
        "ok": sum(rec["status"] == "ok" for _, rec in pairs),
        "failed": sum(rec["status"] != "ok" for _, rec in pairs),
        "missing": len(jobs) - len(pairs),
    }
    write_text_atomic(out / RESULTS, results_csv(sweep.keys, pairs))
    write_text_atomic(out / AGGREGATE, aggregate_csv(sweep, pairs))
    write_json_atomic(out / SWEEP, {
        "name": sweep.name,
        "file": sweep.file,
        "base": sweep.base,
        "seeds": list(sweep.seeds),
        "keys": list(sweep.keys),
        "points": len(sweep.points),
        "runs": counts,
        "options": options,
        "spec": json.loads(json.dumps(sweep.spec, default=str)),
        **provenance(),
    })
    log.info("results of %d runs in %s", len(pairs), out)
    return counts
