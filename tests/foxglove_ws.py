"""A small Foxglove WebSocket client for the tests (the protocol's spec:
github.com/foxglove/ws-protocol, docs/spec.md): connect with the
``foxglove.sdk.v1`` subprotocol (the SDK's name for it), read the server's ``advertise``
messages, subscribe to the topics asked for, and collect binary message
data (opcode 1: subscription id u32, log time u64, payload, little-endian),
decoding protobuf payloads with the schema the server advertised."""

from __future__ import annotations

import asyncio
import base64
import json
import struct
from dataclasses import dataclass, field
from typing import Any

import websockets
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory

SUBPROTOCOL = "foxglove.sdk.v1"  # the SDK's server (0.30) speaks this name of the protocol
MESSAGE_DATA = 1


@dataclass
class Received:
    server_info: dict[str, Any] = field(default_factory=dict)
    channels: dict[str, dict[str, Any]] = field(default_factory=dict)  # topic -> its advertisement
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)  # topic -> (log time ns, payload)

    def decoded(self, topic: str) -> list[tuple[int, Any]]:
        """The topic's messages decoded (protobuf by the advertised schema, JSON as a dict)."""
        ch = self.channels[topic]
        if ch["encoding"] == "json":
            return [(t, json.loads(p)) for t, p in self.messages.get(topic, [])]
        schema = Schema(id=1, name=ch["schemaName"], encoding=ch["schemaEncoding"], data=base64.b64decode(ch["schema"]))
        decode = DecoderFactory().decoder_for("protobuf", schema)
        assert decode is not None
        return [(t, decode(p)) for t, p in self.messages.get(topic, [])]


async def _connect(url: str, deadline: float) -> Any:
    loop = asyncio.get_running_loop()
    while True:
        try:
            return await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
        except OSError:
            if loop.time() > deadline:
                raise
            await asyncio.sleep(0.1)


async def collect(url: str, topics: dict[str, int], timeout_s: float) -> Received:
    """Connect (trying until the server listens) and collect at least ``topics[t]``
    messages of each topic ``t``; TimeoutError after ``timeout_s``."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    out = Received()
    ws = await _connect(url, deadline)
    subs: dict[int, str] = {}
    try:
        while any(len(out.messages.get(t, [])) < n for t, n in topics.items()):
            msg = await asyncio.wait_for(ws.recv(), max(0.01, deadline - loop.time()))
            if isinstance(msg, str):
                m = json.loads(msg)
                if m["op"] == "serverInfo":
                    out.server_info = m
                elif m["op"] == "advertise":
                    for ch in m["channels"]:
                        out.channels[ch["topic"]] = ch
                        if ch["topic"] in topics and ch["topic"] not in subs.values():
                            sid = len(subs) + 1
                            subs[sid] = ch["topic"]
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": sid, "channelId": ch["id"]}]}))
            elif msg[0] == MESSAGE_DATA:
                sid, log_time_ns = struct.unpack_from("<IQ", msg, 1)
                out.messages.setdefault(subs[sid], []).append((log_time_ns, bytes(msg[13:])))
    finally:
        await ws.close()
    return out
