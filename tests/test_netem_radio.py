"""netem in the drivers: the scenario's [network], the radio, the summary's comm."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.brain import AgentBrain
from netem.profiles import PROFILES, netem_config
from swarm.config import loader as scn
from swarm.drivers.lockstep import run_inproc
from swarm.drivers.radio import NetemRadio
from swarm.protocol.records import Gimbal, ObsRecord, Pose, RadioBundle


def _comm(*overrides: str) -> dict:
    return run_inproc(scn.load(None, ["mission.duration_s=60", *overrides])).summary()["comm"]


def test_ideal_links_deliver_everything_at_the_next_step() -> None:
    c = _comm()
    assert c["sent"] == 2 * 200 and c["delivered"] == 400
    assert all(n == 0 for n in c["dropped"].values())
    assert set(c["links"]) == {"uav-1->uav-2", "uav-2->uav-1"}
    assert c["latency_s"]["max"] == 0.0


def test_independent_loss_rate_within_a_binomial_interval() -> None:
    c = _comm("network.loss=0.3", "mission.duration_s=300")
    n = c["sent"]
    assert n == 2000
    sd = math.sqrt(n * 0.3 * 0.7)
    assert abs(c["dropped"]["loss"] - 0.3 * n) < 4 * sd  # 4 sd: fails for loss 0.25 or 0.35
    assert c["delivered"] + c["dropped"]["loss"] == n


def test_the_range_cut_off_drops_only_beyond_range() -> None:
    near = _comm("network.range_m=100000")
    assert near["dropped"]["range"] == 0
    far = _comm("network.range_m=300", "mission.duration_s=120")
    assert far["dropped"]["range"] > 0 and far["delivered"] > 0  # close at home, apart later


def test_a_partition_drops_exactly_the_messages_of_its_window() -> None:
    c = _comm('network.partitions=[{start_s=30.0, end_s=45.0, a=["uav-1"], b=["uav-2"]}]')
    assert c["dropped"]["partition"] == 2 * 50  # steps 100..149, both directions
    assert c["delivered"] == 400 - 100


def test_an_outage_silences_one_uav_both_ways() -> None:
    c = _comm('network.outages=[{start_s=0.0, end_s=15.0, uav="uav-2"}]')
    assert c["links"]["uav-1->uav-2"]["dropped"]["partition"] == 50
    assert c["links"]["uav-2->uav-1"]["dropped"]["partition"] == 50


def test_a_per_link_override_applies_to_that_pair() -> None:
    sc = scn.load(None, ["network.loss=0.0", 'network.links=[{a="uav-2", b="uav-1", loss=0.5}]'])
    cfg = netem_config(sc)
    assert cfg.params("uav-1", "uav-2").loss == 0.5 and cfg.default.loss == 0.0


def test_profiles_are_picked_with_one_key_and_keys_override_them() -> None:
    cfg = netem_config(scn.load(None, ["network.profile=contested", "network.loss=0.2"]))
    assert cfg.default.loss == 0.2
    assert cfg.default.range_m == PROFILES["contested"].range_m
    assert netem_config(scn.load(None)).ideal


def test_delays_become_whole_steps_in_lockstep() -> None:
    sc = scn.load(None, ["network.delay_s=0.5"])  # 0.5 s at 0.3 s steps: 2 steps
    radio = NetemRadio(netem_config(sc), sc.mission.dt_s)
    bundle = RadioBundle("uav-1", 0, Pose(0.0, 0.0, 150.0, 0.0), "global_search", ())
    radio.send(0, bundle, {"uav-1": (0.0, 0.0), "uav-2": (10.0, 0.0)})
    assert radio.deliver(1, "uav-2") == []
    assert radio.deliver(2, "uav-2") == [bundle]
    assert radio.deliver(3, "uav-2") == []


def test_a_duplicated_bundle_arrives_twice_and_is_applied_once() -> None:
    sc = scn.load(None, ["network.duplicate=1.0", "network.jitter_s=0.6"])
    radio = NetemRadio(netem_config(sc), sc.mission.dt_s)
    rec = ObsRecord("uav-2", 0, 0, Pose(900.0, 700.0, 180.0, 0.0), Gimbal(0.0, 0.0), np.zeros((0, 2)))
    bundle = RadioBundle("uav-2", 0, rec.pose, "global_search", (rec,))
    radio.send(0, bundle, {"uav-1": (850.0, 700.0)})
    arrivals = [k for k in range(1, 10) for _ in radio.deliver(k, "uav-1")]
    assert len(arrivals) == 2
    once, twice = AgentBrain(sc, "uav-1"), AgentBrain(sc, "uav-1")
    pose, down, none = Pose(0.0, 0.0, 150.0, 0.7), Gimbal(0.0, 0.0), np.zeros((0, 2))
    once.step(0, pose, down, none, [])
    twice.step(0, pose, down, none, [])
    once.step(1, pose, down, none, [bundle])
    twice.step(1, pose, down, none, [bundle, bundle])
    assert np.array_equal(once.belief.q, twice.belief.q)


@pytest.mark.parametrize("profile", ["lossy", "contested"])
def test_lossy_runs_are_reproducible_to_the_bit(profile: str) -> None:
    sc = scn.load(None, ["mission.duration_s=90", f"network.profile={profile}"])
    a, b = run_inproc(sc), run_inproc(sc)
    assert a.recorder.rows == b.recorder.rows
    assert a.summary()["comm"] == b.summary()["comm"]
    assert a.summary()["comm"]["delivered"] < a.summary()["comm"]["sent"]
