"""A mission function for ``swarm sweep --execute sweep_faults:fail_one`` in the
sweep tests: the real in-process mission, except that the one run named by the
environment variable ``SWARM_TEST_FAIL`` ("SEED:DURATION_S") raises. The
variable reaches the spawned workers (they inherit the environment), and this
module reaches them through ``sys.path`` (spawn passes the parent's)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from swarm.config.types import Scenario
from swarm.sweep.runner import execute_inproc


def fail_one(sc: Scenario, run_dir: Path | None) -> dict[str, Any]:
    if os.environ.get("SWARM_TEST_FAIL") == f"{sc.seed}:{sc.mission.duration_s:g}":
        raise RuntimeError(f"injected failure: seed {sc.seed}, {sc.mission.duration_s:g} s")
    return execute_inproc(sc, run_dir)
