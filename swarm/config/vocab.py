"""The scenario's vocabulary: every name a key may take, declared once.

Each is a ``Literal`` (for the type checker) and a tuple of its values (for
the schema and the CLI). The implementations keep their own tables (the
fusion strategies in ``agents.fusion``, the link profiles in
``netem.profiles``); ``tests/test_vocab.py`` checks that each table names
exactly these values, so adding one is a change in two places that a test
ties together.
"""

from __future__ import annotations

from typing import Literal, get_args

Strategy = Literal["none", "broadcast", "consensus", "replay"]
Profile = Literal["ideal", "lossy", "contested"]
Jitter = Literal["uniform", "exponential", "normal"]
Cause = Literal["partition", "range", "burst", "loss", "bandwidth"]  # why netem dropped a message
UavMode = Literal["fly_to_search_area", "global_search", "target_tracking"]  # the chapter's modes
TimeMode = Literal["lockstep", "realtime"]  # DESIGN.md section 2
Runner = Literal["inproc", "zenoh"]  # the two drivers of the one core
Stop = Literal["duration", "search_done", "all_found"]
Motion = Literal["random_walk", "constant_velocity"]
AreaKind = Literal["circle", "rect"]
ConsensusCells = Literal["changed", "full"]
DrawWithin = Literal["flying_zone", "search_areas"]  # target_draw.within: where drawn targets start
Search = Literal["chapter", "lawnmower", "random", "coverage"]  # guidance.search: how a UAV searches
Switch = Literal["by_assignment", "on_detection"]  # tracking.switch: when a UAV turns to tracking
Layout = Literal["origin", "line", "grid", "circle", "random"]  # fleet.layout: where a fleet starts
FaultKind = Literal["crash", "restart", "freeze", "byzantine"]  # [[faults]] kind: swarm/config/faults.py
Lie = Literal["false_detections", "wrong_pose"]  # [[faults]] what: how a byzantine UAV lies

STRATEGIES: tuple[Strategy, ...] = get_args(Strategy)
PROFILES: tuple[Profile, ...] = get_args(Profile)
JITTERS: tuple[Jitter, ...] = get_args(Jitter)
CAUSES: tuple[Cause, ...] = get_args(Cause)
MODES: tuple[UavMode, ...] = get_args(UavMode)
TIME_MODES: tuple[TimeMode, ...] = get_args(TimeMode)
RUNNERS: tuple[Runner, ...] = get_args(Runner)
STOPS: tuple[Stop, ...] = get_args(Stop)
MOTIONS: tuple[Motion, ...] = get_args(Motion)
AREA_KINDS: tuple[AreaKind, ...] = get_args(AreaKind)
CONSENSUS_CELLS: tuple[ConsensusCells, ...] = get_args(ConsensusCells)
DRAW_WITHIN: tuple[DrawWithin, ...] = get_args(DrawWithin)
SEARCHES: tuple[Search, ...] = get_args(Search)
SWITCHES: tuple[Switch, ...] = get_args(Switch)
LAYOUTS: tuple[Layout, ...] = get_args(Layout)
FAULT_KINDS: tuple[FaultKind, ...] = get_args(FaultKind)
LIES: tuple[Lie, ...] = get_args(Lie)
