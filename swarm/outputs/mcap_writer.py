"""Writes ``mission.mcap`` with the Foxglove SDK (``foxglove-sdk``).

The SDK's MCAP sink, in its own :class:`foxglove.Context` (so two recordings
in one process share nothing and number their channels alike), single-
threaded zstd (multi-threaded output may depend on the machine's cores) and
no wall-clock field: the file's bytes are a function of the frames. The
channels and what each frame puts on them are :mod:`swarm.outputs.channels`
(the live view shows the same). It is written to a hidden temporary file in
the run folder and renamed into place by :meth:`McapWriter.close`, as every
file of the run folder is.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from foxglove import Context, open_mcap
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from swarm.config import loader as scn
from swarm.config.types import Scenario
from swarm.outputs import recording as names
from swarm.outputs.channels import FrameChannels
from swarm.outputs.recording import RecordLevel
from swarm.protocol.frame import Frame


def _options() -> MCAPWriteOptions:
    return MCAPWriteOptions(compression=MCAPCompression.Zstd, compression_threads=0, compression_level=1)


class McapWriter:
    """A run's recording being written: :meth:`frame` each step, then :meth:`close`."""

    def __init__(self, path: Path, sc: Scenario, level: RecordLevel) -> None:
        self.path, self.level, self.sc = path, level, sc
        self.tmp = path.with_name(f".{path.name}.tmp")
        self.ctx = Context()
        self.writer = open_mcap(str(self.tmp), allow_overwrite=True, context=self.ctx, writer_options=_options())
        self.channels = FrameChannels(self.ctx, sc, "both" if level == "full" else "none")
        self.channels.log_areas()
        self.writer.attach(log_time=0, create_time=0, name=names.SCENARIO_ATTACHMENT, media_type="application/toml",
                           data=scn.to_toml(sc).encode())

    def frame(self, f: Frame) -> None:
        self.channels.frame(f)

    def close(self, links: Mapping[str, Any] | None = None) -> None:
        """Finish the file (``links``: the run's per-link counters, the summary's ``comm``) and move it into place."""
        if links is not None:
            self.channels.log_links(links)
        self.writer.close()
        with open(self.tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(self.tmp, self.path)
