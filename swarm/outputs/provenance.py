"""Which software made a result: the package's version and, when it runs from
a git checkout, the commit (``summary.json``, ``sweep.json``, ``swarm --version``).

The commit is the checkout's that holds this package's source, and only if
that checkout's top is the folder above the package (an installed copy in a
virtual environment that sits inside some other repository has none). No git
on the machine, a source that is not a checkout, a git that hangs: None,
never an error.
"""

from __future__ import annotations

import functools
import logging
import subprocess
from importlib import metadata
from pathlib import Path

log = logging.getLogger(__name__)
DISTRIBUTION = "uav-swarm"  # pyproject.toml's [project] name
GIT_TIMEOUT_S = 2.0
SOURCE_ROOT = Path(__file__).resolve().parents[2]  # the folder that holds swarm/


def version() -> str | None:
    """The installed distribution's version; None if it is not installed (a bare source tree)."""
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return None


@functools.lru_cache(maxsize=1)
def commit(root: Path = SOURCE_ROOT) -> str | None:
    """The full hash of the commit checked out at ``root``; None if ``root`` is not a
    git checkout's top folder, or git is missing or fails."""
    try:
        done = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--show-toplevel", "HEAD"],
            capture_output=True, text=True, timeout=GIT_TIMEOUT_S, check=False,
        )
    except (OSError, subprocess.SubprocessError) as e:
        log.debug("no git commit: %s", e)
        return None
    lines = done.stdout.split()
    if done.returncode != 0 or len(lines) != 2 or Path(lines[0]).resolve() != root.resolve():
        return None
    return lines[1]


def provenance() -> dict[str, str | None]:
    """``{"version": ..., "commit": ...}``, as results record it."""
    return {"version": version(), "commit": commit()}


def describe() -> str:
    """One line for ``swarm --version``: ``swarm 0.1.0 (commit 1234abcd...)``."""
    v, c = version(), commit()
    return f"swarm {v or 'unknown version'}" + (f" (commit {c})" if c else "")
