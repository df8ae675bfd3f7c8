"""Every Zenoh key expression of a run, spelled in one place.

All keys are scoped by the run id, so two swarms on one router never mix:
``swarm/<run>/obs/<uav>`` (world -> UAV, the onboard link),
``swarm/<run>/cmd/<uav>`` (UAV -> world), ``swarm/<run>/radio/<uav>``
(UAV -> UAVs, the emulated radio), ``swarm/<run>/ctl`` (launcher and world
-> everyone), ``swarm/<run>/progress`` (world -> launcher),
``swarm/<run>/final/<uav>`` (UAV -> world at the end), ``swarm/<run>/view``
(world -> live viewers, while a viewer's liveliness token
``swarm/<run>/viewer/<name>`` is there), and liveliness
tokens ``swarm/<run>/alive/<name>`` and ``swarm/<run>/scenario/<name>/<digest>``
(the scenario each process runs: a process on another host with another
scenario file is refused).
"""

from __future__ import annotations

import re

ROOT = "swarm"
NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")


def _check(name: str) -> str:
    if not NAME_RE.match(name):
        raise ValueError(f"not a valid run or agent name for a key expression: {name!r}")
    return name


def checked_name(name: str) -> str:
    """``name`` if it can be a run id or an agent name in a key, else ValueError."""
    return _check(name)


def obs(run: str, uav: str) -> str:
    return f"{ROOT}/{_check(run)}/obs/{_check(uav)}"


def cmd(run: str, uav: str) -> str:
    return f"{ROOT}/{_check(run)}/cmd/{_check(uav)}"


def radio(run: str, uav: str) -> str:
    return f"{ROOT}/{_check(run)}/radio/{_check(uav)}"


def final(run: str, uav: str) -> str:
    return f"{ROOT}/{_check(run)}/final/{_check(uav)}"


def ctl(run: str) -> str:
    return f"{ROOT}/{_check(run)}/ctl"


def progress(run: str) -> str:
    return f"{ROOT}/{_check(run)}/progress"


def view(run: str) -> str:
    return f"{ROOT}/{_check(run)}/view"


def viewer(run: str, name: str) -> str:
    """A live viewer's liveliness token (apart from the run's members: a viewer is not one)."""
    return f"{ROOT}/{_check(run)}/viewer/{_check(name)}"


def alive(run: str, name: str) -> str:
    return f"{ROOT}/{_check(run)}/alive/{_check(name)}"


def scenario(run: str, name: str, digest: str) -> str:
    return f"{ROOT}/{_check(run)}/scenario/{_check(name)}/{_check(digest)}"


def scenarios(run: str, name: str = "*") -> str:
    """The scenario tokens of ``name`` (of everyone: ``*``)."""
    return f"{ROOT}/{_check(run)}/scenario/{name if name == '*' else _check(name)}/*"


def run_of(key: str) -> str:
    """The run id a key belongs to."""
    return key.split("/")[1]


def scenario_parts(key: str) -> tuple[str, str]:
    """(name, digest) of a scenario token's key."""
    name, digest = key.split("/")[-2:]
    return name, digest


def any_run(kind: str, name: str | None = None) -> str:
    """``swarm/*/<kind>[/<name>]`` (``name`` may be ``*`` or ``**``): a key of
    every run, for access-control rules that hold whatever the run id."""
    if name is None:
        return f"{ROOT}/*/{_check(kind)}"
    return f"{ROOT}/*/{_check(kind)}/{name if name in ('*', '**') else _check(name)}"


def all_of(run: str, kind: str) -> str:
    """``swarm/<run>/<kind>/*``: every agent's key of one kind."""
    return f"{ROOT}/{_check(run)}/{kind}/*"


def last_segment(key: str) -> str:
    """The agent name a per-agent key ends with."""
    return key.rsplit("/", 1)[-1]
