"""The study we ship is what the code computes: runs of it, done again, give
the committed rows of ``experiments/results`` byte for byte."""

from __future__ import annotations

import csv
from pathlib import Path

from swarm.sweep import Options, run_sweep

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"


def _rows(path: Path) -> dict[tuple[str, str, str], dict[str, str]]:
    with path.open(newline="") as f:
        return {(r["network.loss"], r["fusion.strategy"], r["seed"]): r for r in csv.DictReader(f)}


def test_runs_of_the_loss_study_reproduce_its_committed_rows(tmp_path: Path) -> None:
    sweep = tmp_path / "loss.toml"
    sweep.write_text(
        f'name = "loss"\nbase = "{(EXPERIMENTS / "base.toml").as_posix()}"\nseeds = [1]\n'
        '[grid]\n"network.loss" = [0.3]\n"fusion.strategy" = ["broadcast", "replay"]\n'
    )
    outcome = run_sweep(sweep, Options(out=str(tmp_path / "out"), jobs=2, plots=False))
    assert outcome.ok == 2
    committed = _rows(EXPERIMENTS / "results" / "loss" / "results.csv")
    again = _rows(tmp_path / "out" / "results.csv")
    assert set(again) == {("0.3", "broadcast", "1"), ("0.3", "replay", "1")}
    for key, row in again.items():
        assert row == committed[key], key


def _search_rows(path: Path) -> dict[tuple[str, str, str, str], dict[str, str]]:
    with path.open(newline="") as f:
        return {(r["tracking.switch"], r["tracking.min_searchers"], r["guidance.search"], r["seed"]): r
                for r in csv.DictReader(f)}


def test_runs_of_the_search_benchmark_reproduce_its_committed_rows(tmp_path: Path) -> None:
    """Two points of ``experiments/search/whole.toml`` (the chapter's rule;
    the default strategy in a pure search), seed 3, run again: the committed
    rows, byte for byte."""
    text = (EXPERIMENTS / "search" / "whole.toml").read_text(encoding="utf-8")
    head = text[: text.index("[[points]]")].replace("seeds = 100", "seeds = [3]")
    assert "seeds = [3]" in head
    points = (
        '[[points]]\n"tracking.switch" = "on_detection"\n"tracking.min_searchers" = 0\n"guidance.search" = "chapter"\n'
        '[[points]]\n"tracking.switch" = "by_assignment"\n"tracking.min_searchers" = 2\n"guidance.search" = "coverage"\n'
    )
    sweep = tmp_path / "whole.toml"
    sweep.write_text(head + points, encoding="utf-8")
    outcome = run_sweep(sweep, Options(out=str(tmp_path / "out"), jobs=2, plots=False))
    assert outcome.ok == 2
    committed = _search_rows(EXPERIMENTS / "results" / "search-whole" / "results.csv")
    again = _search_rows(tmp_path / "out" / "results.csv")
    assert set(again) == {("on_detection", "0", "chapter", "3"), ("by_assignment", "2", "coverage", "3")}
    for key, row in again.items():
        assert row == committed[key], key
