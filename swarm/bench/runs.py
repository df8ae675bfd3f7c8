"""The bench's in-process runs. ``run_inproc`` takes Ctrl-C as the end of
its mission and returns the run so far (``interrupted``); a figure from it
would be wrong, so here it stops the bench (``swarm bench`` exits 130)."""

from __future__ import annotations

from typing import Any

from swarm.config.types import Scenario
from swarm.drivers.lockstep import RunResult, run_inproc


def run_whole(scenario: Scenario, **options: Any) -> RunResult:
    """``run_inproc``, raising KeyboardInterrupt if the run was interrupted."""
    result = run_inproc(scenario, **options)
    if result.interrupted:
        raise KeyboardInterrupt
    return result
