"""Faults on a schedule (``[[faults]]``, swarm/config/faults.py): checked
before the run, applied the same way by both runners (over Zenoh a crash is
a real SIGKILL and a restart a real new process), bit for bit in lockstep."""

from __future__ import annotations

import json
import math
import signal
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pytest
from test_runtime import _comparable, _timeline

from agents.brain import AgentBrain
from agents.byzantine import OFFSET_M, Liar
from agents.fusion.replay import Replay, fold
from agents.fusion.store import Key
from swarm.cli import main
from swarm.config import loader as scn
from swarm.config.faults import FaultPlan
from swarm.config.schema import ScenarioError
from swarm.config.types import Scenario
from swarm.drivers.lockstep import RunResult, run_inproc
from swarm.drivers.runtime.launcher import open_swarm
from swarm.protocol.records import Gimbal, ObsRecord, Pose, RadioBundle, own_record
from swarm.testing import at_step

FAULTS = ('faults=[{at_s=3, kind="crash", uav="uav-2"}, {at_s=6, kind="restart", uav="uav-2"}, '
          '{at_s=9, kind="freeze", uav="uav-1", for_s=2}, {at_s=1.5, kind="byzantine", uav="uav-1", what="false_detections"}]')
SHORT = [FAULTS, "mission.duration_s=20", "network.loss=0.2"]


@pytest.mark.parametrize("entry, path, words", [
    ('{at_s=3, kind="restart", uav="uav-2"}', "faults[0].kind", "when it is live"),
    ('{at_s=3, kind="freeze", uav="uav-2"}', "faults[0].for_s", "missing key"),
    ('{at_s=3, kind="crash", uav="uav-9"}', "faults[0].uav", "no UAV 'uav-9'"),
    ('{at_s=900, kind="crash", uav="uav-2"}', "faults[0].at_s", "past the mission's end"),
    ('{at_s=3, kind="crash", uav="uav-2", what="wrong_pose"}', "faults[0].what", "not allowed"),
    ('{at_s=3, kind="byzantine", uav="uav-2", what="lies"}', "faults[0].what", "one of"),
])
def test_a_bad_fault_entry_names_its_key(entry: str, path: str, words: str) -> None:
    with pytest.raises(ScenarioError) as e:
        scn.load(None, [f"faults=[{entry}]"])
    assert e.value.path == path and words in e.value.message


def test_the_plan_turns_seconds_into_steps() -> None:
    plan = FaultPlan(scn.load(None, SHORT))
    assert [(e.step, e.uav, e.event) for e in plan.events] == [
        (5, "uav-1", "byzantine"), (10, "uav-2", "crash"), (20, "uav-2", "restart"), (30, "uav-1", "freeze"),
        (37, "uav-1", "thaw")]
    assert [k for k in range(40) if plan.away("uav-2", k)] == list(range(10, 20))
    assert [k for k in range(40) if plan.away("uav-1", k)] == list(range(30, 37))
    assert plan.lie("uav-1", 4) is None and plan.lie("uav-1", 5) == "false_detections"


def test_in_process_the_schedule_takes_uavs_out_and_back() -> None:
    sc = scn.load(None, SHORT)
    result = run_inproc(sc)
    present = {row["step"]: sorted(row["agents"]) for row in result.recorder.rows}
    assert all(present[k] == ["uav-1"] for k in range(10, 20))
    assert all(present[k] == ["uav-2"] for k in range(30, 37))
    assert present[20] == present[40] == ["uav-1", "uav-2"]
    summary = result.summary()
    assert [(f["step"], f["uav"], f["event"]) for f in summary["faults"]] == [
        (5, "uav-1", "byzantine"), (10, "uav-2", "crash"), (20, "uav-2", "restart"), (30, "uav-1", "freeze"),
        (37, "uav-1", "thaw")]
    assert summary["died"] == [{"id": "uav-2", "step": 10}]
    # the restarted brain started empty at step 20: it holds no own record of before its crash
    # that it did not get back by anti-entropy, and its map is the fold of what it holds
    restarted = result.brains["uav-2"].fusion
    assert isinstance(restarted, Replay)
    held = list(restarted.store.records.values())
    assert min(r.step for r in held if r.origin == "uav-2") == 20
    last = result.recorder.steps - 1
    np.testing.assert_array_equal(restarted.belief.q, fold(restarted.model, held, last).q)


def test_a_frozen_uav_holds_its_place_and_keeps_its_brain() -> None:
    sc = scn.load(None, SHORT)
    rows = {row["step"]: row for row in run_inproc(sc).recorder.rows}
    assert rows[29]["agents"]["uav-1"]["mode"] and "uav-1" not in rows[33]["agents"]
    moved = [math.dist(rows[k]["uavs"]["uav-1"][:2], rows[k + 1]["uavs"]["uav-1"][:2]) for k in (28, 37)]
    assert all(d > 1.0 for d in moved)  # it flies before and after the freeze
    step_m = sc.uavs[0].speed_mps * sc.mission.dt_s
    held = math.dist(rows[29]["uavs"]["uav-1"][:2], rows[37]["uavs"]["uav-1"][:2])
    assert held <= step_m * 1.01  # steps 30-36 away: one step's flight (29 to 30), not eight


def test_a_liar_tells_the_same_lie_every_time() -> None:
    sc = scn.load(None, ['faults=[{at_s=0, kind="byzantine", uav="uav-1", what="wrong_pose"}]'])
    liar = Liar(sc, "uav-1")
    rec = own_record("uav-1", 7, Pose(500.0, 400.0, 200.0, 0.0), Gimbal(0.0, 0.0), np.array([[510.0, 420.0]]))
    bundle = RadioBundle("uav-1", 7, rec.pose, "global_search", (rec,))
    a, b = liar.lie(7, bundle), liar.lie(7, bundle)
    shift = np.array([a.pose.x_m - 500.0, a.pose.y_m - 400.0])
    assert OFFSET_M[0] <= float(np.hypot(*shift)) <= OFFSET_M[1]
    np.testing.assert_allclose(a.records[0].detections, rec.detections + shift, atol=1e-3)
    assert a.records[0].pose == b.records[0].pose and a.records[0].seq == rec.seq


def test_a_phantom_target_becomes_a_track_of_the_others() -> None:
    """``false_detections``: the liar's peer confirms a track where the ghost is;
    the liar itself, folding its true observations, has none there."""
    sc = scn.load(None, ['faults=[{at_s=0, kind="byzantine", uav="uav-1", what="false_detections"}]',
                         "mission.duration_s=30"])
    result = run_inproc(sc)
    k = result.recorder.steps - 1
    ghost = Liar(sc, "uav-1").ghost(k)
    near = lambda uid: [t for t in result.brains[uid].confirmed_tracks() if math.dist(t.x[:2], ghost) < 50]  # noqa: E731
    assert near("uav-2") and not near("uav-1")
    clean = run_inproc(scn.load(None, ["mission.duration_s=30"]))
    assert not [t for t in clean.brains["uav-2"].confirmed_tracks() if math.dist(t.x[:2], ghost) < 50]


def test_faults_need_a_process_per_uav(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["run", "--agents-per-process", "2", "--set", FAULTS, "--out", str(tmp_path / "run")])
    assert code == 2
    assert "--agents-per-process" in capsys.readouterr().err
    assert not (tmp_path / "run" / "summary.json").exists()


async def test_over_zenoh_the_faults_are_real_and_give_the_inproc_bits(tmp_path: Path) -> None:
    sc = scn.load(None, SHORT)
    ref = run_inproc(sc)
    async with open_swarm(sc, tmp_path, "lockstep") as live:
        first = live.procs["uav-2"].pid
        await live.wait_finished(240)
        summary = live.summary()
        assert live.procs["uav-2"].pid != first  # a new process
        assert [p.returncode for p in live.ended] == [-9]  # the crashed one, killed by SIGKILL
    assert _comparable(summary) == _comparable(json.loads(json.dumps(ref.summary())))
    got = _timeline(tmp_path)
    theirs = json.loads(json.dumps(ref.recorder.rows))
    assert len(got) == len(theirs) == sc.mission.steps
    for mine, ref_row in zip(got, theirs):
        assert mine == ref_row, f"step {mine['step']} differs"
    assert summary["bad_input"] == {}
    assert (tmp_path / "logs" / "uav-2.2.log").exists()


async def test_an_agent_killed_and_started_again_by_hand_rejoins(tmp_path: Path) -> None:
    """Not on the schedule: a SIGKILL, then the same agent started again (same
    id, same run): the world takes it back at the next step it begins, and
    the summary lists the death and the rejoin with their steps."""
    sc = scn.load(None, ["mission.duration_s=300"])
    async with open_swarm(sc, tmp_path, "lockstep") as live:
        await live.wait_until(at_step(100), 120)
        live.kill("uav-2")
        await live.procs["uav-2"].wait()
        assert live.start_agent is not None
        live.procs["uav-2"] = await live.start_agent("uav-2")
        await live.wait_finished(240)
        summary = live.summary()
    events = [(f["uav"], f["event"]) for f in summary["faults"]]
    assert events == [("uav-2", "died"), ("uav-2", "rejoined")]
    died, back = (f["step"] for f in summary["faults"])
    assert 100 <= died < back < sc.mission.steps
    assert summary["steps"] == sc.mission.steps and summary["bad_input"] == {}
    rows = {json.loads(line)["step"]: json.loads(line) for line in (tmp_path / "timeline.jsonl").read_text().splitlines()}
    assert "uav-2" not in rows[died]["agents"] and "uav-2" in rows[back]["agents"]
    assert "uav-2" in {a for a in summary["runtime"]["agent_busy_s"]}  # the new process's final map arrived


RESTART = 'faults=[{at_s=30, kind="crash", uav="uav-2"}, {at_s=60, kind="restart", uav="uav-2"}]'


def _records_and_snapshots(sc: Scenario, every: int, since: int) -> tuple[RunResult, dict[Key, ObsRecord], dict[int, Any]]:
    records: dict[Key, ObsRecord] = {}
    snaps: dict[int, Any] = {}

    def watch(k: int, brains: Mapping[str, AgentBrain]) -> None:
        for b in brains.values():
            own = b.fusion._own  # type: ignore[attr-defined]
            records[(own.origin, own.seq)] = own
        if k >= since and k % every == 0 and "uav-2" in brains:
            f = brains["uav-2"].fusion
            assert isinstance(f, Replay)
            snaps[k] = (f.belief.q.copy(), f.holdings(), f.store_size())

    return run_inproc(sc, watch=watch), records, snaps


def test_a_restarted_uav_re_converges_and_blocks_no_compaction() -> None:
    """After its restart at step 200 the restarted UAV's map equals, bit for
    bit, the oracle's fold of every record it counts as held (those below its
    floor included, which it never had) within 100 steps (30 s: the refill
    forgets them), and stays equal; no store grows (the dead UAV's silence
    and the restarted one's floor block nobody's compaction for long)."""
    sc = scn.load(None, [RESTART, "mission.duration_s=300"])
    result, records, snaps = _records_and_snapshots(sc, 25, 200)
    model = result.brains["uav-2"].fusion.model
    differing = {}
    for k, (q, held, _) in sorted(snaps.items()):
        oracle = fold(model, [r for key, r in records.items() if key in held], k)
        differing[k] = int((q != oracle.q).sum())
    after = [k for k in differing if k > 200 and differing[k] == 0]
    assert after and after[0] - 200 <= 100, differing  # measured: equal from step 300 (snapshots every 25)
    assert all(differing[k] == 0 for k in differing if k >= after[0]), differing
    survivor = result.brains["uav-1"].fusion
    assert isinstance(survivor, Replay)
    bound = survivor.book.gone_after + 2 * survivor.checkpoint_every  # records kept while a UAV may come back
    assert max(n for k, (_, _, (n, _)) in snaps.items() if k >= 300) < bound  # records stored: compacted
    assert survivor.store_size()[0] < bound


def test_a_uav_that_dies_for_good_blocks_no_compaction() -> None:
    """It blocks it for ``forget_after`` steps (it might be cut off, not dead, and
    catch up when heard again), then no more."""
    sc = scn.load(None, ['faults=[{at_s=30, kind="crash", uav="uav-2"}]', "mission.duration_s=400"])
    survivor = run_inproc(sc).brains["uav-1"].fusion
    assert isinstance(survivor, Replay)
    assert 100 + survivor.book.forget_after < sc.mission.steps - 200
    bound = survivor.book.gone_after + 2 * survivor.checkpoint_every  # records kept while a UAV may come back
    assert survivor.store_size()[0] < bound and survivor.stats["compactions"] > 40


def test_the_lost_tail_of_a_dead_life_is_given_up() -> None:
    """Under 30 % loss the records a UAV sent just before its crash, which
    its peer did not get, are lost with the process (its restart does not
    hold them): the peer gives them up after forget_after steps instead of
    waiting for them for ever, and both stores stay compacted after."""
    sc = scn.load(None, [RESTART.replace("60", "45"), "mission.duration_s=400", "network.loss=0.3", "seed=3"])
    result = run_inproc(sc)
    survivor, restarted = result.brains["uav-1"].fusion, result.brains["uav-2"].fusion
    assert isinstance(survivor, Replay) and isinstance(restarted, Replay)
    assert survivor.stats["lost"] > 0
    bound = survivor.book.gone_after + 2 * survivor.checkpoint_every
    assert survivor.store_size()[0] < bound and restarted.store_size()[0] < bound
    clean = run_inproc(scn.load(None, ["mission.duration_s=400", "network.loss=0.3", "seed=3"])).brains["uav-1"].fusion
    assert isinstance(clean, Replay) and clean.stats["lost"] == 0  # nothing is given up where nobody sat out


LEASE_S = 10.0  # Zenoh's default lease: a session silent this long is dropped by the router


@pytest.mark.parametrize(("mode", "pace", "duration_s"), [("realtime", None, 24)])
async def test_a_uav_frozen_past_its_lease_is_declared_dead_and_rejoins(mode: str, pace: float | None, duration_s: int,
                                                                       tmp_path: Path) -> None:
    """SIGSTOP by hand, past the lease: the router drops the frozen process's
    session (its token goes: the world declares it dead and goes on without
    it), SIGCONT brings it back (Zenoh reconnects it and declares its token
    again), and it rejoins, the same process: it steps again, and (realtime,
    where the world checks it) its final map is the fold of the records it
    holds, lacking none that uav-1 got. In lockstep (``("lockstep", 10.0,
    200)``: paced, so that the run outlasts the freeze) it passes too; the
    suite leaves it out for its time."""
    sc = scn.load(None, [f"mission.duration_s={duration_s}"])
    async with open_swarm(sc, tmp_path, mode, pace=pace) as live:
        pid = live.procs["uav-2"].pid
        await live.wait_until(at_step(10), 120)
        live.kill("uav-2", signal.SIGSTOP)
        await live.wait_until(lambda p: "uav-2" not in p["alive"], 4 * LEASE_S)
        live.procs["uav-2"].send_signal(signal.SIGCONT)
        live.killed.discard("uav-2")
        await live.wait_until(lambda p: "uav-2" in p["alive"], 4 * LEASE_S)
        await live.wait_finished(240)
        summary = live.summary()
        assert live.procs["uav-2"].pid == pid and live.procs["uav-2"].returncode == 0  # the same process, ended well
    events = [(f["uav"], f["event"]) for f in summary["faults"]]
    assert events == [("uav-2", "died"), ("uav-2", "rejoined")], events
    died, back = (f["step"] for f in summary["faults"])
    assert 10 <= died < back < sc.mission.steps - 20
    rows = [json.loads(line) for line in (tmp_path / "timeline.jsonl").read_text().splitlines()]
    assert sum(1 for r in rows if r["step"] >= back and "uav-2" in r["agents"]) >= 20
    assert "uav-2" not in rows[died]["agents"] if mode == "lockstep" else True
    assert summary["bad_input"] == {} and summary["steps"] == sc.mission.steps
    assert "back after" in (tmp_path / "logs" / "uav-2.log").read_text()
    if mode == "realtime":
        check = summary["held_check"]
        assert sorted(check) == ["uav-1", "uav-2"]
        for uid, entry in check.items():
            assert entry["equals_fold_of_held"] is True and entry["lacks"] <= 5, (uid, entry)
