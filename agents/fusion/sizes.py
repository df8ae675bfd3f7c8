"""The size of a ``replay`` radio bundle on the wire, estimated without
encoding it (the bundle is filled up to a byte budget record by record).

The estimate follows :func:`swarm.protocol.wire.encode_radio` (msgpack, records as
[origin, seq, step, float32 block]) and is exact but for integers, counted
at 5 bytes (msgpack writes steps and seqs under 2**32 in 1 to 5), and the
list and bin headers, counted at 3. So it is an upper bound (a realtime
bundle adds its 11-byte send time; a record whose numbers are not
float32-exact, which the brain never makes, doubles its block).
``tests/test_wire.py`` holds it to the real encoding.
"""

from __future__ import annotations

from collections import OrderedDict

from swarm.config.vocab import MODES, UavMode
from swarm.core.memo import keep
from swarm.protocol.records import Digest, ObsRecord, RadioBundle

INT_BYTES = 5
RECORD_BYTES = 1 + 2 * INT_BYTES + 3 + 6 * 4  # 38 + origin + detections
DETECTION_BYTES = 2 * 4  # x, y as float32
# the map header, "v", "k", "u" (+ sender), "s", "m" (+ mode), "r" (+ records): 28
BUNDLE_BYTES = 1 + 3 + 8 + 2 + (2 + INT_BYTES) + 2 + (2 + 3)
POSE_BYTES = 2 + 2 + 4 * 4  # "p" (float32), sent only without the sender's own record of the step
DIGEST_BYTES = 3  # the "dg" key; + its list header + the entries
DIGEST_ENTRY_BYTES = 1 + INT_BYTES  # [origin, seq]; + the origin


def _str_bytes(text: str) -> int:
    n = len(text.encode())
    return n + (1 if n < 32 else 2 if n < 256 else 3)


def _array_bytes(n: int) -> int:
    return 1 if n < 16 else 3


def record_size(rec: ObsRecord) -> int:
    """Estimated bytes of one record on the wire (deterministic, an upper bound)."""
    n = len(rec.detections)
    return RECORD_BYTES + _str_bytes(rec.origin) + DETECTION_BYTES * n


def header_size(sender: str, mode: UavMode, digest: Digest, pose: bool = False) -> int:
    """Estimated bytes of a bundle without its records (``pose``: it carries
    no own record of its step, so its pose travels)."""
    size = BUNDLE_BYTES + _str_bytes(sender) + (1 if mode in MODES else _str_bytes(mode)) + (POSE_BYTES if pose else 0)
    if digest:
        size += _digest_bytes(digest.origins)
    return size


_DIGESTS: OrderedDict[tuple[str, ...], int] = OrderedDict()
DIGEST_SIZES = 64  # origin tuples whose digest size is kept (a swarm's digests share a few)


def _digest_bytes(origins: tuple[str, ...]) -> int:
    """A digest's bytes: its key, list header and entries (memoised: every
    bundle of a swarm's step has one of a few origin tuples, of up to
    hundreds of names)."""
    got = _DIGESTS.get(origins)
    if got is None:
        got = DIGEST_BYTES + _array_bytes(len(origins)) + sum(DIGEST_ENTRY_BYTES + _str_bytes(o) for o in origins)
        keep(_DIGESTS, origins, got, DIGEST_SIZES)
    return got


def bundle_size(bundle: RadioBundle) -> int:
    """Estimated bytes of a radio bundle on the wire (no map cells)."""
    head = header_size(bundle.sender, bundle.mode, bundle.digest, pose=not bundle.carries_pose)
    return head + sum(record_size(r) for r in bundle.records)
