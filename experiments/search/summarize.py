"""The search benchmark's table, from a sweep's results.csv (standard library only).

Usage: python experiments/search/summarize.py experiments/results/search-whole/results.csv [figure.png]

Per (rule, strategy), the rule being the switch rule and
``tracking.min_searchers`` ("pure search" where every UAV keeps searching): the chapter's search time and the time to find
all targets, a case not done within the mission's 600 s counted as 600 s
(mean and a 95 % Student t interval over the cases), and the share of the
cases where all targets were found within 600 s (a 95 % Wilson interval).
With a second argument it also draws the figure (matplotlib): the two
times per rule and strategy with their intervals, and the share of cases
with every target found against time, per strategy, in the pure search.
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


def rule(row: dict[str, str]) -> str:
    """The switch rule; "pure search" when as many UAVs keep searching as there are (two)."""
    if row["tracking.switch"] == "by_assignment" and int(row["tracking.min_searchers"]) >= 2:
        return "pure search"
    return row["tracking.switch"]


def read(path: str) -> dict[tuple[str, str], list[dict[str, str]]]:
    groups: dict[tuple[str, str], list[dict[str, str]]] = defaultdict(list)
    with open(path, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            if row["status"] == "ok":
                groups[(rule(row), row["guidance.search"])].append(row)
    return groups


def figure(groups: dict[tuple[str, str], list[dict[str, str]]], out: str, title: str) -> None:
    """The report's figure, written atomically to ``out``."""
    import os

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rules = sorted({r for r, _ in groups})
    searches = sorted({s for _, s in groups})
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.6))
    width = 0.8 / len(searches)
    for ax, key, label in ((axes[0], "search_time_s", "the chapter's search time, s"),
                           (axes[1], "time_to_find_all_s", "time to find all, s")):
        for j, search in enumerate(searches):
            stats = [mean_ci([capped(r, key) for r in groups[(rule_, search)]]) for rule_ in rules]
            xs = [i + (j - (len(searches) - 1) / 2) * width for i in range(len(rules))]
            ax.bar(xs, [m for m, _, _ in stats], width, label=search,
                   yerr=[[m - lo for m, lo, _ in stats], [hi - m for m, _, hi in stats]], capsize=3)
        ax.set_xticks(range(len(rules)), rules)
        ax.set_ylabel(label + " (600 if not done)")
        ax.set_ylim(0, HORIZON_S)
    axes[0].axhline(81.6, color="k", ls="--", lw=1, label="the chapter: 81.6 s")
    axes[0].legend(fontsize=8)
    ax = axes[2]
    for search in searches:
        rows = groups.get(("pure search", search), [])
        times = sorted(float(r["time_to_find_all_s"]) for r in rows if r["time_to_find_all_s"])
        if rows:
            ax.step([0.0, *times, HORIZON_S], [0.0, *[(i + 1) / len(rows) for i in range(len(times))],
                    len(times) / len(rows)], where="post", label=search)
    ax.axhline(0.95, color="k", ls="--", lw=1)
    ax.set_xlabel("time, s")
    ax.set_ylabel("share of cases with all found (pure search)")
    ax.set_xlim(0, HORIZON_S)
    ax.set_ylim(0, 1)
    ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    tmp = out + ".tmp.png"
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    os.replace(tmp, out)


def main(path: str, out: str | None = None) -> None:
    groups = read(path)
    if out:
        figure(groups, out, path.split("/")[-2] if "/" in path else path)
    print("| rule | strategy | cases | search time s (mean, 95 % CI) | time to find all s | all found within 600 s |")
    print("|---|---|---|---|---|---|")
    for (switch, search), rows in sorted(groups.items()):
        st = mean_ci([capped(r, "search_time_s") for r in rows])
        tf = mean_ci([capped(r, "time_to_find_all_s") for r in rows])
        found = wilson(sum(r["all_found"] == "true" for r in rows), len(rows))
        print(f"| {switch} | {search} | {len(rows)} | {st[0]:.1f} ({st[1]:.1f}-{st[2]:.1f}) | "
              f"{tf[0]:.1f} ({tf[1]:.1f}-{tf[2]:.1f}) | {100 * found[0]:.0f} % ({100 * found[1]:.0f}-{100 * found[2]:.0f}) |")
    paired(groups)


def paired(groups: dict[tuple[str, str], list[dict[str, str]]], base: str = "lawnmower") -> None:
    """In the pure search, each strategy against ``base`` on the same seeds:
    the ratio of the mean times to find all, and the mean paired difference."""
    ref = {r["seed"]: capped(r, "time_to_find_all_s") for r in groups.get(("pure search", base), [])}
    if not ref:
        return
    print(f"\n| pure search, against {base} | ratio of means | paired difference s (mean, 95 % CI) |")
    print("|---|---|---|")
    for (rule_, search), rows in sorted(groups.items()):
        if rule_ != "pure search" or search == base:
            continue
        mine = {r["seed"]: capped(r, "time_to_find_all_s") for r in rows}
        seeds = sorted(set(mine) & set(ref))
        d = mean_ci([mine[k] - ref[k] for k in seeds])
        ratio = statistics.mean(mine[k] for k in seeds) / statistics.mean(ref[k] for k in seeds)
        print(f"| {search} | {ratio:.3f} | {d[0]:+.1f} ({d[1]:+.1f} to {d[2]:+.1f}) |")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)
