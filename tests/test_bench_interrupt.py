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

import pytest

STOP_WITHIN_S = 60.0  # generous: a loaded machine


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_bench_exits_130_and_prints_nothing(sig: signal.Signals) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarm.cli", "bench", "--quick"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
    )
    try:
        time.sleep(4.0)  # into its first in-process missions
        assert proc.poll() is None, "the bench ended before the signal"
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=STOP_WITHIN_S)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err.decode()[-2000:]
    assert out == b""
    assert b"interrupted" in err
    with pytest.raises(ProcessLookupError):  # its group is gone with it: no process left behind
        os.killpg(proc.pid, 0)
