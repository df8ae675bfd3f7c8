"""Which software made a result: the package's version and the git commit in
every summary.json and sweep.json; None, never an error, without git."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from swarm.cli import main
from swarm.outputs import provenance

ROOT = Path(__file__).resolve().parents[1]


def head() -> str:
    return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()


def test_the_inproc_summary_names_the_version_and_the_commit(tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "swarm.cli", "run", "--runner", "inproc", "--set", "mission.duration_s=3",
                        "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["version"] == provenance.version() and summary["version"]
    assert summary["commit"] == head() and len(summary["commit"]) == 40


def test_sweep_json_names_the_version_and_the_commit(tmp_path: Path) -> None:
    file = tmp_path / "one.toml"
    file.write_text('seeds = 1\n[set]\n"mission.duration_s" = 3\n[grid]\n"network.loss" = [0.1]\n')
    assert main(["sweep", str(file), "--out", str(tmp_path / "out"), "--jobs", "1"]) == 0
    info = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert info["version"] == provenance.version() and info["commit"] == head()


def test_no_checkout_no_commit(tmp_path: Path) -> None:
    assert provenance.commit.__wrapped__(tmp_path) is None


def test_a_folder_inside_another_checkout_has_no_commit(tmp_path: Path) -> None:
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    subprocess.run(["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q",
                    "--allow-empty", "-m", "x"], check=True)
    inner = tmp_path / "venv" / "site-packages"
    inner.mkdir(parents=True)
    assert provenance.commit.__wrapped__(tmp_path) is not None  # its top: a commit
    assert provenance.commit.__wrapped__(inner) is None  # not its top: another project's commit, not ours


def test_without_git_the_commit_is_none(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", "/nonexistent")
    assert provenance.commit.__wrapped__(ROOT) is None
    assert provenance.describe().startswith(f"swarm {provenance.version()}")
