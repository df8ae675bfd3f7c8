"""The radio link's parameters, declared once (DESIGN.md section 3).

:class:`LinkParams` is the one declaration of every link parameter: its
name, unit, default (the chapter's perfect link) and schema bounds. The
scenario's schema (``[network]`` and ``[[network.links]]``), the scenario's
values (:class:`LinkOverrides`) and netem's link model all derive from it;
the profiles (``netem.profiles``) are instances of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from swarm.config.field import NONNEG, POS, UNIT, Field
from swarm.config.vocab import JITTERS, Jitter


def _param(default: Any, schema: Field, doc: str) -> Any:
    return field(default=default, metadata={"schema": schema, "doc": doc})


@dataclass(frozen=True)
class LinkParams:
    """One link's impairments; all off by default (the chapter's perfect link)."""

    range_m: float = _param(0.0, NONNEG, "hard cut-off distance; 0 = unlimited")
    range_soft_m: float = _param(0.0, NONNEG, "0 < soft < range: delivery 1 up to soft, linearly 0 at range_m")
    loss: float = _param(0.0, UNIT, "independent loss probability")
    burst_enter: float = _param(0.0, UNIT, "Gilbert-Elliott P(good -> bad) per message")
    burst_leave: float = _param(1.0, UNIT, "P(bad -> good) per message")
    burst_loss_good: float = _param(0.0, UNIT, "loss probability in the good state")
    burst_loss_bad: float = _param(1.0, UNIT, "loss probability in the bad state")
    delay_s: float = _param(0.0, NONNEG, "fixed delay")
    jitter_s: float = _param(0.0, NONNEG, "jitter scale")
    jitter: Jitter = _param("uniform", Field("str", choices=JITTERS),
                            "U[0, jitter_s] | exponential mean jitter_s | |N(0, jitter_s)|")
    duplicate: float = _param(0.0, UNIT, "probability that a delivered message comes twice")
    bandwidth_Bps: float = _param(0.0, NONNEG, "sender's token bucket rate, bytes/s; 0 = unlimited")
    queue_bytes: float = _param(65536.0, POS, "sender's queue bound; past it the tail drops")

    def __post_init__(self) -> None:
        probs = (self.loss, self.burst_enter, self.burst_leave, self.burst_loss_good, self.burst_loss_bad, self.duplicate)
        scales = (self.range_m, self.range_soft_m, self.delay_s, self.jitter_s, self.bandwidth_Bps, self.queue_bytes)
        ok = all(0.0 <= x <= 1.0 for x in probs) and all(0.0 <= x < math.inf for x in scales)
        if not ok or self.jitter not in JITTERS:
            raise ValueError(f"probabilities in [0, 1], finite scales >= 0, jitter in {JITTERS}: {self}")

    @property
    def soft_range(self) -> bool:
        return 0.0 < self.range_soft_m < self.range_m

    @property
    def random(self) -> bool:
        """Whether a decision on this link needs random draws."""
        drawn = (self.burst_enter, self.burst_loss_good, self.loss, self.jitter_s, self.duplicate)
        return self.soft_range or any(x > 0 for x in drawn)

    @property
    def ideal(self) -> bool:
        return not (self.random or self.range_m or self.delay_s or self.bandwidth_Bps)


LINK_KEYS: tuple[str, ...] = tuple(f.name for f in fields(LinkParams))
LINK_SCHEMA: dict[str, Field] = {f.name: f.metadata["schema"] for f in fields(LinkParams)}


@dataclass(frozen=True)
class LinkOverrides:
    """The link parameters a scenario table sets (in :data:`LINK_KEYS` order);
    the others come from the profile, or for a pair from ``[network]``."""

    values: tuple[tuple[str, Any], ...] = ()  # (name, value): a float, or the jitter's name

    @classmethod
    def from_table(cls, table: dict[str, Any]) -> LinkOverrides:
        return cls(tuple((k, table[k]) for k in LINK_KEYS if k in table))

    def given(self) -> dict[str, Any]:
        return dict(self.values)

    def over(self, base: LinkParams) -> LinkParams:
        return replace(base, **self.given())


@dataclass(frozen=True)
class PairLink:
    """``[[network.links]]``: overrides for the link between ``a`` and ``b`` (both directions)."""

    a: str
    b: str
    params: LinkOverrides = LinkOverrides()


@dataclass(frozen=True)
class Partition:
    """During ``[start_s, end_s)`` no message passes between a member of ``a`` and one of ``b``."""

    start_s: float
    end_s: float
    a: tuple[str, ...]
    b: tuple[str, ...]

    def separates(self, x: str, y: str) -> bool:
        return (x in self.a and y in self.b) or (x in self.b and y in self.a)


@dataclass(frozen=True)
class Outage:
    """During ``[start_s, end_s)`` the UAV's radio is down: it hears nothing, nobody hears it."""

    start_s: float
    end_s: float
    uav: str
