"""Values that pass between the world and the UAVs, and between UAVs.

Frozen and plain, so that the in-process driver and the wire
(:mod:`swarm.protocol.wire`) carry exactly the same things. Angles in radians; positions in metres in the map
frame (origin at the lower-left corner).
"""

from __future__ import annotations

import functools
import operator
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from swarm.config.vocab import UavMode


@dataclass(frozen=True)
class Pose:
    x_m: float
    y_m: float
    h_m: float
    heading_rad: float

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])


@dataclass(frozen=True)
class Gimbal:
    pan_rad: float  # relative to the heading
    tilt_rad: float  # from nadir


@dataclass(frozen=True, eq=False)
class ObsRecord:
    """One UAV's observation of one step: what its camera saw.

    The footprint is not stored: it is recomputed from pose and gimbal, so a
    record is small and every receiver derives the same cells.
    ``detections`` has shape (N, 2) and carries no target identity.
    """

    origin: str
    seq: int
    step: int
    pose: Pose
    gimbal: Gimbal
    detections: np.ndarray


@dataclass(frozen=True, eq=False)
class MapCells:
    """Cells of a map in log-odds: flat indices (int64) and values (float64)."""

    shape: tuple[int, int]
    index: np.ndarray
    log_odds: np.ndarray
    degree: int = -1  # consensus: the neighbours the sender averaged with at this step (-1: unknown)


@dataclass(frozen=True, eq=False)
class Digest:
    """What a UAV holds, as anti-entropy states it: for each origin, the
    highest seq n such that every record 0..n of it is held (-1: seq 0 is
    missing). ``origins`` strictly increasing; ``seqs`` (int64, read-only)
    aligned with them, so a receiver merges a digest with one array
    operation. Iterates as (origin, n) pairs; equal to a digest or a tuple
    of the same pairs."""

    origins: tuple[str, ...] = ()
    seqs: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def __post_init__(self) -> None:
        seqs = np.asarray(self.seqs, dtype=np.int64)
        if seqs.shape != (len(self.origins),):
            raise ValueError(f"digest: {len(self.origins)} origins but seqs of shape {seqs.shape}")
        if len(set(self.origins)) < len(self.origins) or list(self.origins) != sorted(self.origins):  # C-level passes
            raise ValueError("digest: origins not strictly increasing")
        if len(seqs) and int(seqs.min()) < -1:
            raise ValueError("digest: a seq below -1")
        if seqs is self.seqs and seqs.flags.writeable:
            seqs = seqs.copy()
        seqs.setflags(write=False)
        object.__setattr__(self, "seqs", seqs)

    @classmethod
    def checked(cls, origins: tuple[str, ...], seqs: np.ndarray, top: int | None = None) -> "Digest":
        """A digest of what its caller has checked as ``__post_init__`` would:
        origins strictly increasing, seqs a read-only int64 array of as many,
        none below -1, ``top`` their highest if known (the wire's decoder)."""
        digest = object.__new__(cls)
        object.__setattr__(digest, "origins", origins)
        object.__setattr__(digest, "seqs", seqs)
        if top is not None:
            digest.__dict__["top"] = top  # what the cached property gives
        return digest

    @functools.cached_property
    def top(self) -> int:
        """The highest seq (-1 when empty): a receiver checks it against the bundle's step."""
        return int(self.seqs.max()) if len(self.seqs) else -1

    @classmethod
    def of(cls, pairs: "Iterable[tuple[str, int]] | Digest") -> "Digest":
        if isinstance(pairs, Digest):
            return pairs
        items = tuple(pairs)
        return cls(tuple(o for o, _ in items), np.array([n for _, n in items], dtype=np.int64))

    def __iter__(self) -> Iterator[tuple[str, int]]:
        return iter(zip(self.origins, self.seqs.tolist()))

    def __len__(self) -> int:
        return len(self.origins)

    def __bool__(self) -> bool:
        return bool(self.origins)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Digest):
            return self.origins == other.origins and bool(np.array_equal(self.seqs, other.seqs))
        if isinstance(other, tuple):
            return tuple(self) == other
        return NotImplemented

    def __hash__(self) -> int:
        return hash(tuple(self))

    def __repr__(self) -> str:
        return f"Digest({tuple(self)!r})"


EMPTY_DIGEST = Digest()


@dataclass(frozen=True, eq=False)
class RadioBundle:
    """The one radio message a UAV sends each step (DESIGN.md section 2).

    What it carries depends on the fusion strategy: observation ``records``
    (its own, or relayed), a ``digest`` of the records it holds (per origin,
    the highest contiguous sequence number), and ``cells`` of its map.
    """

    sender: str
    step: int
    pose: Pose
    mode: UavMode
    records: tuple[ObsRecord, ...]
    digest: Digest = EMPTY_DIGEST
    cells: MapCells | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.digest, Digest):  # (origin, n) pairs
            object.__setattr__(self, "digest", Digest.of(self.digest))

    @property
    def own(self) -> ObsRecord | None:
        """The sender's own record of the bundle's step, if it carries it."""
        return sender_record(self.sender, self.step, self.records)

    @property
    def carries_pose(self) -> bool:
        """Its own record is at its pose: the wire leaves the pose out."""
        own = self.own
        return own is not None and own.pose == self.pose


CANONICAL_ORDER = operator.attrgetter("sender", "step")  # the bundles' canonical order (a sort key, in C)


def sender_record(sender: str, step: int, records: tuple[ObsRecord, ...]) -> ObsRecord | None:
    """Among ``records``, the one ``sender`` made at ``step`` (None if absent)."""
    return next((r for r in records if r.origin == sender and r.step == step), None)


@dataclass(frozen=True)
class Command:
    """A UAV's command to its autopilot and gimbal for one step."""

    uav: str
    step: int
    heading_rad: float  # desired; the airframe turns toward it at its limit
    pan_rad: float
    tilt_rad: float


def own_record(
    uav_id: str, step: int, pose: Pose, gimbal: Gimbal, detections: np.ndarray, seq: int | None = None
) -> ObsRecord:
    """A UAV's record of one step: one a step, numbered by the world (``seq``:
    how many records of this UAV came before it; the step itself when the UAV
    never sat a fault out, and the default).

    CHOICE: its numbers are rounded to float32 (at most 0.25 mm at 2.5 km,
    1e-7 rad), so the wire carries them in half the bytes and every holder,
    the UAV itself included, folds exactly the same values."""
    head = (pose.x_m, pose.y_m, pose.h_m, pose.heading_rad, gimbal.pan_rad, gimbal.tilt_rad)
    try:  # struct's float32 packing rounds to nearest, as numpy's cast does
        r = list(struct.unpack("<6f", struct.pack("<6f", *head)))
    except OverflowError:  # beyond float32's range: numpy's cast (to inf)
        r = [float(v) for v in np.array(head).astype(np.float32)]
    dets = np.asarray(detections, dtype=float).reshape(-1, 2)
    if len(dets):
        dets = dets.astype(np.float32).astype(float)
    return ObsRecord(uav_id, step if seq is None else seq, step, Pose(*r[:4]), Gimbal(r[4], r[5]), dets)
