"""``swarm plot DIR``: a sweep's means against each swept key, from ``aggregate.csv``.

For every measure and every swept key with more than one value, one figure
``plots/<metric>__vs__<key>.png``: the measure's mean against the key, one
line per combination of the other swept keys' values, the 95 % interval as a
shaded band. A key whose values all read as numbers is plotted on a numeric
axis in increasing order; any other key (strings, arrays) is categorical, at
positions 0..n-1 in the sweep's order, labelled with the values. Points with
no value (n = 0) are left out of their line; a measure with no value, or
the same mean at every point (a constant such as ``ospa_cutoff_m``), gets
no figure. Units come from the names'
suffixes (``_s`` seconds, ``_m`` metres, ...). Figures of this kind that were
not drawn this time (a measure that is gone) are removed.
"""

from __future__ import annotations

import csv
import logging
import os
import re
from pathlib import Path

from swarm.sweep.results import AGGREGATE

log = logging.getLogger(__name__)
PLOTS = "plots"
SUFFIX_UNITS = (("_mps", "m/s"), ("_Bps", "B/s"), ("_dps", "deg/s"), ("_deg", "deg"), ("_s", "s"), ("_m", "m"))
UNITS = {  # names whose unit their suffix does not say
    "all_found": "fraction of runs",
    "steps": "steps",
    "bytes_per_uav_step_median": "B",
    "bytes_per_uav_step_header": "B",
    "bytes_per_uav_step_own_records": "B",
    "bytes_per_uav_step_relayed_records": "B",
    "bytes_per_uav_step_digest": "B",
    "bytes_per_uav_step_map_cells": "B",
    "targets_found_fraction": "fraction",
    "tracked_fraction_mean": "fraction",
    "map_entropy_final": "bits per cell",
    "map_disagreement_mean": "probability",
    "map_oracle_error_mean": "probability",
    "map_oracle_error_final": "probability",
}
STYLES = ("-", "--", ":", "-.")


def label(name: str) -> str:
    """An axis label: the name and, where known, its unit."""
    table = name.partition(".")[0]  # a metric that is a table: its keys have its unit
    if name in UNITS or table in UNITS:
        return f"{name} [{UNITS.get(name) or UNITS[table]}]"
    for suffix, unit in SUFFIX_UNITS:
        if name.endswith(suffix):
            return f"{name} [{unit}]"
    return name


def _float(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def read_aggregate(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """The swept keys (the columns before ``metric``) and the rows."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        header = reader.fieldnames or []
        if "metric" not in header:
            raise ValueError(f"{path}: not a sweep's aggregate.csv (no metric column)")
        return list(header[: header.index("metric")]), list(reader)


def _axis(rows: list[dict[str, str]], key: str) -> tuple[list[str], dict[str, float], bool]:
    """The key's values in plotting order, their x positions, and whether numeric."""
    values = list(dict.fromkeys(r[key] for r in rows))
    numeric = all(_float(v) is not None for v in values)
    if numeric:
        values.sort(key=float)
        return values, {v: float(v) for v in values}, True
    return values, {v: float(i) for i, v in enumerate(values)}, False


def _lines(rows: list[dict[str, str]], key: str, others: list[str]) -> dict[str, list[dict[str, str]]]:
    lines: dict[str, list[dict[str, str]]] = {}
    for r in rows:
        name = ", ".join(f"{k}={r[k]}" for k in others)
        lines.setdefault(name, []).append(r)
    return lines


def _pyplot():  # noqa: ANN202
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _draw(ax, rows: list[dict[str, str]], metric: str, key: str, others: list[str]) -> None:  # noqa: ANN001
    """One measure's lines and bands against ``key`` on ``ax``."""
    values, xs, numeric = _axis(rows, key)
    for i, (name, line) in enumerate(_lines(rows, key, others).items()):
        pts = sorted(((xs[r[key]], float(r["mean"]), float(r["ci95_low"]), float(r["ci95_high"]))
                      for r in line if r["mean"] != ""))
        if not pts:
            continue
        x, y, lo, hi = zip(*pts)
        (drawn,) = ax.plot(x, y, marker="o", linestyle=STYLES[i % len(STYLES)], label=name or None)
        ax.fill_between(x, lo, hi, color=drawn.get_color(), alpha=0.2, linewidth=0)
    if not numeric:
        ax.set_xticks(range(len(values)), values)
        ax.set_xlim(-0.5, len(values) - 0.5)
    ax.set_xlabel(label(key))
    ax.set_ylabel(label(metric))
    ax.grid(True, alpha=0.3)


def _save(fig, path: Path) -> None:  # noqa: ANN001
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, format="png", dpi=90)
    _pyplot().close(fig)
    os.replace(tmp, path)


def _figure(rows: list[dict[str, str]], metric: str, key: str, others: list[str], path: Path) -> None:
    fig, ax = _pyplot().subplots(figsize=(7, 4.5))
    _draw(ax, rows, metric, key, others)
    ax.set_title(f"{metric} vs {key}\nmean and 95 % interval over seeds", fontsize="medium")
    if others:
        ax.legend(fontsize="small")
    fig.subplots_adjust(left=0.14, right=0.97, bottom=0.13, top=0.88)  # fixed: tight_layout draws twice
    _save(fig, path)


def draw_panel(out: Path, key: str, metrics: list[str], title: str = "") -> Path:
    """Several measures against one swept key, side by side with one legend:
    ``plots/panel__vs__<key>.png``."""
    keys, rows = read_aggregate(out / AGGREGATE)
    if key not in keys:
        raise ValueError(f"{key!r} is not a swept key of {out} (swept: {', '.join(keys)})")
    known = {r["metric"] for r in rows}
    if not metrics or any(m not in known for m in metrics):
        raise ValueError(f"unknown measure in {metrics}; the sweep has: {', '.join(sorted(known))}")
    cols = min(len(metrics), 3)
    n_rows = -(-len(metrics) // cols)
    fig, axes = _pyplot().subplots(n_rows, cols, figsize=(4.6 * cols, 3.6 * n_rows), squeeze=False)
    others = [k for k in keys if k != key]
    for ax, metric in zip(axes.flat, metrics):
        _draw(ax, [r for r in rows if r["metric"] == metric], metric, key, others)
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    handles, names = axes.flat[0].get_legend_handles_labels()
    if names:
        fig.legend(handles, names, loc="lower center", ncol=min(len(names), 4), fontsize="small")
    fig.suptitle(title or f"{out.name}: mean and 95 % interval over seeds", fontsize="medium")
    fig.tight_layout(rect=(0, 0.07 if names else 0, 1, 0.95))
    (out / PLOTS).mkdir(exist_ok=True)
    path = out / PLOTS / f"panel__vs__{_safe(key)}.png"
    _save(fig, path)
    return path


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def draw_plots(out: Path) -> list[Path]:
    """Every figure of the sweep in ``out``; their paths."""
    keys, rows = read_aggregate(out / AGGREGATE)
    plots = out / PLOTS
    plots.mkdir(exist_ok=True)
    drawn: list[Path] = []
    metrics = list(dict.fromkeys(r["metric"] for r in rows))
    for metric in metrics:
        mrows = [r for r in rows if r["metric"] == metric]
        if len({r["mean"] for r in mrows} - {""}) < 2:  # no value, or the same everywhere: nothing to show
            continue
        for key in keys:
            if len({r[key] for r in mrows}) < 2:
                continue
            path = plots / f"{_safe(metric)}__vs__{_safe(key)}.png"
            _figure(mrows, metric, key, [k for k in keys if k != key], path)
            drawn.append(path)
    # figures of an earlier sweep's measures
    for stale in set(plots.glob("*__vs__*.png")) - set(drawn) - set(plots.glob("panel__vs__*.png")):
        stale.unlink()
    log.info("%d plots in %s", len(drawn), plots)
    return drawn

