"""Whole-mission digests of seven scenarios, in process: sha256 of the
timeline and of the summary (less its wall-clock fields and the software's
version and commit). Run before and
after a change that must keep every bit:  .venv/bin/python tests/mission_digests.py
(the ids name the cases; one or more may be given)."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import sys
import tempfile
from pathlib import Path

CASES: dict[str, list[str]] = {
    "default": [],
    "broadcast": ["fusion.strategy=broadcast"],
    "consensus": ["fusion.strategy=consensus"],
    "none": ["fusion.strategy=none"],
    "lossy": ["network.profile=lossy"],
    "contested": ["network.profile=contested", "seed=3"],
    "range-burst": ["network.range_m=800", "network.burst_enter=0.1", "network.burst_leave=0.3",
                    "fusion.strategy=consensus", "fusion.consensus_cells=full", "seed=7"],
    "fleet-32": ["fleet.count=32", 'fleet.layout="line"', "network.loss=0.3", "network.range_m=600",
                 "mission.duration_s=60"],
}
WALL = {"wall_time_s", "runtime", "version", "commit"}  # not the mission's bits: the clock's, the software's


def digest(case: list[str], root: Path) -> tuple[str, str]:
    from swarm.cli import main

    logging.getLogger().setLevel(logging.WARNING)
    out = root / "run"
    args = ["run", "--runner", "inproc", "--out", str(out)]
    for item in case:
        args += ["--set", item]
    with contextlib.redirect_stdout(io.StringIO()):  # the CLI's result paragraph
        code = main(args)
    if code != 0:
        raise SystemExit(f"run failed: {case}")
    summary = json.loads((out / "summary.json").read_text())
    for key in WALL:
        summary.pop(key, None)
    timeline = hashlib.sha256((out / "timeline.jsonl").read_bytes()).hexdigest()[:16]
    return timeline, hashlib.sha256(json.dumps(summary, sort_keys=True).encode()).hexdigest()[:16]


def main() -> None:
    names = sys.argv[1:] or list(CASES)
    for name in names:
        with tempfile.TemporaryDirectory() as tmp:
            t, s = digest(CASES[name], Path(tmp))
        sys.stdout.write(f"{name:12s} timeline {t} summary {s}\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
