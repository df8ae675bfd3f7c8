"""``swarm run -v`` over Zenoh: the level reaches the world (a fresh
interpreter) and the agents (forked by the fork server), scoped to our
loggers; and the Zenoh runner's summary names the software too."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

from swarm.outputs import provenance

DEBUG_LINE = re.compile(r"^\S+ \S+ DEBUG (\S+): ", re.M)
OURS = ("swarm.", "agents.", "netem.")


def test_v_after_the_verb_reaches_every_process_of_the_swarm(tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "swarm.cli", "run", "-v", "--set", "mission.duration_s=3",
                        "--out", str(out)], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    logs = {p.stem: p.read_text(errors="replace") for p in (out / "logs").glob("*.log")}
    assert {"world", "uav-1", "uav-2"} <= set(logs)
    for name in ("world", "uav-1", "uav-2"):  # the world spawned, the agents forked by the fork server
        debug = DEBUG_LINE.findall(logs[name])
        assert "swarm.drivers.runtime.child" in debug, f"{name}: no DEBUG line of ours"
        assert all(d.startswith(OURS) for d in debug), f"{name}: a third party's DEBUG: {set(debug)}"
    launcher = DEBUG_LINE.findall(r.stderr)
    assert launcher and all(d.startswith(OURS) for d in launcher)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runner"] == "zenoh"
    assert summary["version"] == provenance.version() and summary["commit"] == provenance.commit()


def test_q_after_the_verb_keeps_the_info_lines_out_of_every_log(tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "swarm.cli", "run", "-q", "--set", "mission.duration_s=3",
                        "--out", str(out)], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    logs = {p.stem: p.read_text(errors="replace") for p in (out / "logs").glob("*.log")}
    assert {"world", "uav-1", "uav-2"} <= set(logs)
    assert " INFO " not in r.stderr and "Run folder" in r.stdout
    assert not [name for name, text in logs.items() if " INFO " in text]  # without -q: "session open" in each
