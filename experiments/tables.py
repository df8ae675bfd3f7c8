"""The communication study's tables (REPORT.md), from the sweeps' aggregate.csv.

Usage: python experiments/tables.py    (from the project's root; standard library only)

One table per sweep: per swept value, the mean of each measure for each
fusion strategy (the intervals are in aggregate.csv beside the means).
"""

from __future__ import annotations

import csv
import logging
from collections import defaultdict
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
SWEEPS = {"loss": "network.loss", "range": "network.range_m", "bursty": "network.burst_enter"}
STRATEGIES = ("none", "broadcast", "consensus", "replay")
MEASURES = (  # (metric, heading, scale, format)
    ("map_oracle_error_mean", "map error x 1e-3", 1e3, "{:.3g}"),
    ("ospa_mean_m", "OSPA m", 1.0, "{:.1f}"),
    ("bytes_per_uav_step_median", "bytes", 1.0, "{:.0f}"),
    ("all_found", "all found (of 10)", 10.0, "{:.0f}"),
    ("time_to_find_all_s", "time to find all s", 1.0, "{:.0f}"),
)


def table(name: str, key: str) -> list[str]:
    means: dict[tuple[str, str, str], float] = {}
    values: dict[str, None] = {}
    with (RESULTS / name / "aggregate.csv").open(newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            values.setdefault(row[key])
            if row["mean"]:
                means[(row[key], row["fusion.strategy"], row["metric"])] = float(row["mean"])
    cols = defaultdict(list)
    head = [key] + [f"{label}: {' / '.join(STRATEGIES)}" for _, label, _, _ in MEASURES]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for v in values:
        cells = [v]
        for metric, _, scale, fmt in MEASURES:
            got = [means.get((v, s, metric)) for s in STRATEGIES]
            cells.append(" / ".join("-" if g is None else fmt.format(g * scale) for g in got))
            cols[metric].append(got)
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for name, key in SWEEPS.items():
        logging.info("\n## %s\n\n%s", name, "\n".join(table(name, key)))


if __name__ == "__main__":
    main()
