"""``swarm bench`` stops at Ctrl-C or SIGTERM: exit status 130, no figures
printed (half a bench is not a bench: an interrupted in-process mission
used to be timed as if whole, and the bench went on), and nothing of its
process group left running."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

STOP_WITHIN_S = 60.0  # generous: a loaded machine


def _started(log: Path, proc: subprocess.Popen[bytes]) -> None:
    """Wait until the bench logs its first scenario (it is measuring)."""
    deadline = time.monotonic() + STOP_WITHIN_S
    while b"scenario 'chapter-default'" not in log.read_bytes():
        assert proc.poll() is None and time.monotonic() < deadline, log.read_text()[-2000:]
        time.sleep(0.1)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_bench_exits_130_and_prints_nothing(sig: signal.Signals, tmp_path: Path) -> None:
    log = tmp_path / "stderr.log"
    with log.open("wb") as err_file:
        proc = subprocess.Popen(
            [sys.executable, "-m", "swarm.cli", "bench", "--quick", "-v"],
            stdout=subprocess.PIPE, stderr=err_file, start_new_session=True,
        )
        try:
            _started(log, proc)
            time.sleep(1.0)  # into its first in-process missions
            proc.send_signal(sig)
            out, _ = proc.communicate(timeout=STOP_WITHIN_S)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    err = log.read_bytes()
    assert proc.returncode == 130, err.decode()[-2000:]
    assert out == b""
    assert b"interrupted" in err
    with pytest.raises(ProcessLookupError):  # its group is gone with it: no process left behind
        os.killpg(proc.pid, 0)
