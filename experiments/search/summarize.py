"""The search benchmark's table, from a sweep's results.csv (standard library only).

Usage: python experiments/search/summarize.py experiments/results/search-whole/results.csv

Per (switch rule, strategy): the chapter's search time and the time to find
all targets, a case not done within the mission's 600 s counted as 600 s
(mean and a 95 % Student t interval over the cases), and the share of the
cases where all targets were found within 600 s (a 95 % Wilson interval).
"""

from __future__ import annotations

import csv
import math
import statistics
import sys
from collections import defaultdict

HORIZON_S = 600.0
T975 = {99: 1.984, 49: 2.010, 19: 2.093, 9: 2.262}  # Student t, 97.5 % quantile, by degrees of freedom


def _t(df: int) -> float:
    return T975.get(df, 1.96 if df > 99 else 2.1)


def mean_ci(xs: list[float]) -> tuple[float, float, float]:
    m = statistics.mean(xs)
    half = _t(len(xs) - 1) * statistics.stdev(xs) / math.sqrt(len(xs)) if len(xs) > 1 else 0.0
    return m, m - half, m + half


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float, float]:
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return p, centre - half, centre + half


def capped(row: dict[str, str], key: str) -> float:
    return float(row[key]) if row[key] else HORIZON_S


def main(path: str) -> None:
    groups: dict[tuple[str, str], list[dict[str, str]]] = defaultdict(list)
    with open(path, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            if row["status"] == "ok":
                groups[(row["tracking.switch"], row["guidance.search"])].append(row)
    print("| switch | strategy | cases | search time s (mean, 95 % CI) | time to find all s | all found within 600 s |")
    print("|---|---|---|---|---|---|")
    for (switch, search), rows in sorted(groups.items()):
        st = mean_ci([capped(r, "search_time_s") for r in rows])
        tf = mean_ci([capped(r, "time_to_find_all_s") for r in rows])
        found = wilson(sum(r["all_found"] == "true" for r in rows), len(rows))
        print(f"| {switch} | {search} | {len(rows)} | {st[0]:.1f} ({st[1]:.1f}-{st[2]:.1f}) | "
              f"{tf[0]:.1f} ({tf[1]:.1f}-{tf[2]:.1f}) | {100 * found[0]:.0f} % ({100 * found[1]:.0f}-{100 * found[2]:.0f}) |")


if __name__ == "__main__":
    main(sys.argv[1])
