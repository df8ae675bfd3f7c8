"""swarm.api, the notebooks' facade: the README's example as written, the
scenario's forms, the maps kept, a sweep's tables, and pandas as an extra."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from swarm import api
from swarm.cli import main
from swarm.config import loader as scn
from swarm.core.digests import map_sha256

README = Path(__file__).resolve().parents[1] / "README.md"
SHORT = "mission.duration_s=6"  # 20 steps of 0.3 s


def readme_example() -> str:
    """The first python block of the README's "Python API" section."""
    section = README.read_text().split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert blocks, "the README's Python API section has no python block"
    return str(blocks[0])


def test_the_readme_example_runs_as_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    code = readme_example()
    assert "mission.duration_s=30" in code  # a short mission, in the README itself
    exec(compile(code, str(README), "exec"), {"__name__": "readme"})
    out = tmp_path / "runs" / "api-example"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 100 and summary["seed"] == 4
    assert "maps kept at steps" in capsys.readouterr().out


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> api.RunResult:
    return api.run(None, SHORT, "network.loss=0.5", seed=3, out=tmp_path_factory.mktemp("api") / "run")


def test_a_run_gives_its_summary_and_tables(short_run: api.RunResult) -> None:
    r = short_run
    assert r.summary == json.loads((r.dir / "summary.json").read_text())
    assert r.summary["seed"] == 3 and r.summary["runner"] == "inproc"
    t = r.timeline
    assert len(t) == 20 * 2 and sorted(set(t["uav"])) == ["uav-1", "uav-2"]
    assert list(t["step"][:4]) == [0, 0, 1, 1] and {"x_m", "y_m", "heading_rad", "mode", "map_crc32"} <= set(t.columns)
    comm = r.comm.set_index(["sender", "receiver"])
    links = r.summary["comm"]["links"]
    assert comm.loc[("uav-1", "uav-2"), "sent"] == links["uav-1->uav-2"]["sent"] == 20
    assert comm["delivered"].sum() + comm["dropped.loss"].sum() == comm["sent"].sum()  # loss the only cause


def test_the_maps_are_those_of_the_kept_steps_and_another_step_is_refused(short_run: api.RunResult) -> None:
    r = short_run
    steps = r.map_steps
    assert steps and steps[-1] == 19  # the end is kept
    end = r.maps(19)
    assert sorted(end) == ["uav-1", "uav-2"] and end["uav-1"].shape == (76, 128)
    assert all(np.array_equal(a, b) for a, b in zip(r.maps().values(), end.values()))  # the default: the end
    sha = {a["id"]: a["map_sha256"] for a in r.summary["agents"]}
    assert map_sha256(end["uav-2"]) == sha["uav-2"]  # the final map, to the bit
    missing = next(k for k in range(20) if k not in steps)
    with pytest.raises(api.MapsNotKept, match=f"no maps of step {missing} .* steps {', '.join(map(str, steps))}$"):
        r.maps(missing)


def test_a_scenario_is_the_same_given_as_a_path_a_text_a_dict_or_a_scenario(tmp_path: Path) -> None:
    text = '[mission]\nduration_s = 9\n[network]\nloss = 0.2\n'
    path = tmp_path / "s.toml"
    path.write_text(text)
    want = scn.load(str(path), ["seed=7"])
    forms = [str(path), path, text, {"mission": {"duration_s": 9}, "network": {"loss": 0.2}},
             scn.load(str(path))]
    assert all(api.scenario_of(f, seed=7) == want for f in forms)
    assert api.scenario_of(None, ("mission.duration_s=9", "network.loss=0.2"), 7) == want
    with pytest.raises(scn.ScenarioError, match="cannot read"):
        api.scenario_of(str(tmp_path / "nope.toml"))


def test_a_bad_run_is_refused_before_it_starts(tmp_path: Path) -> None:
    with pytest.raises(api.RunRefused, match="lockstep only"):
        api.run(None, SHORT, mode="realtime", out=tmp_path / "r")
    with pytest.raises(TypeError, match="unexpected options"):
        api.run(None, SHORT, out=tmp_path / "r", jobs=2)
    with pytest.raises(FileNotFoundError, match="not a run folder"):
        api.load_run(tmp_path)


def test_a_sweep_loads_as_its_two_tables(tmp_path: Path) -> None:
    file = tmp_path / "tiny.toml"
    file.write_text('seeds = 2\n[set]\n"mission.duration_s" = 6\n[grid]\n"network.loss" = [0.0, 0.5]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(file), "--out", str(out), "--jobs", "1"]) == 0
    s = api.load_sweep(out)
    assert list(s.results["network.loss"]) == [0.0, 0.0, 0.5, 0.5] and list(s.results["seed"]) == [1, 2, 1, 2]
    assert set(s.results["status"]) == {"ok"} and s.info["runs"]["ok"] == 4
    found = s.aggregate[s.aggregate["metric"] == "steps"]
    assert list(found["mean"]) == [20.0, 20.0] and list(found["n"]) == [2, 2]


def test_without_pandas_the_error_names_the_extra(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    with pytest.raises(ImportError, match=re.escape("pip install -e '.[analysis]'")):
        api.run(None, SHORT, out=tmp_path / "r")
    assert not (tmp_path / "r").exists()  # refused before the mission
    with pytest.raises(ImportError, match="analysis"):
        api.load_run(tmp_path)


async def test_a_zenoh_run_from_a_running_event_loop_as_in_a_notebook(tmp_path: Path) -> None:
    z = api.run(None, "mission.duration_s=3", runner="zenoh", seed=2, out=tmp_path / "z")  # blocks this loop, as Jupyter's
    ref = api.run(None, "mission.duration_s=3", seed=2, out=tmp_path / "i")
    assert z.summary["runner"] == "zenoh" and z.summary["steps"] == 10
    assert z.timeline.equals(ref.timeline)  # the same bits, step by step
    assert [a["map_sha256"] for a in z.summary["agents"]] == [a["map_sha256"] for a in ref.summary["agents"]]
