"""The radio decoder's cost, for ``swarm bench``.

At 64 UAVs over Zenoh every agent decodes 63 bundles a step. The bundle
here is a swarm's usual one at ``UAVS`` UAVs (its sender's own record, no
detection, a digest naming every UAV, the realtime send time), decoded
``BATCH`` times in a row, the median of ``REPEATS`` batches:

- ``radio_decode_us``: ``wire.decode``, the compiled pass first
  (``_wirec.radio_fields``; the Python path when built without it);
- ``radio_decode_python_us``: the Python path alone;
- ``radio_decode_python_vs_compiled``: their ratio, measured in turn.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from swarm.protocol import wire
from swarm.protocol.records import Digest, Gimbal, Pose, RadioBundle, own_record

UAVS = 64
BATCH = 2000
REPEATS = 7


def _bundle(n: int) -> bytes:
    ids = [f"uav-{i:02d}" for i in range(1, n + 1)]
    own = own_record(ids[0], 300, Pose(1234.5, 678.9, 239.0, 1.25), Gimbal(0.0, 0.0), np.zeros((0, 2)), 300)
    digest = Digest(tuple(ids), np.array([300] + [299] * (n - 1), dtype=np.int64))
    return wire.encode_radio(RadioBundle(ids[0], 300, own.pose, "global_search", (own,), digest), 1.798e9)


def _python(payload: bytes) -> Any:
    return wire.schema_checked(wire._dradio_or_hello, wire.unpack(payload, wire.MAX_BYTES, wire.KINDS_ON_KEY["radio"]))


def _batch_us(fn: Callable[[bytes], Any], payload: bytes) -> float:
    t0 = time.perf_counter()
    for _ in range(BATCH):
        fn(payload)
    return 1e6 * (time.perf_counter() - t0) / BATCH


def decode_figures(repeats: int = REPEATS) -> dict[str, float]:
    payload = _bundle(UAVS)
    fast: list[float] = []
    slow: list[float] = []
    for _ in range(repeats):  # in turn: the machine's speed drifts alike for both
        fast.append(_batch_us(lambda p: wire.decode("radio", p), payload))
        slow.append(_batch_us(_python, payload))
    f, s = statistics.median(fast), statistics.median(slow)
    return {"radio_decode_us": f, "radio_decode_python_us": s, "radio_decode_python_vs_compiled": s / f}
