"""The ``consensus`` fusion strategy (agents/fusion/consensus.py).

Three UAVs fly straight parallel lines with the gimbal down over the default
mission's map (seeded synthetic records, two static targets), then fly out
of the map for a few "quiet" steps (empty footprints, no detections) so
that the last bundles are delivered and averaged. A small fake channel
delivers the bundles of step k at k + 1 (perfect, range-limited, or lossy),
in the brain's canonical order (sender, then step).
"""

from __future__ import annotations

import ast
import dataclasses
import itertools
import logging
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from agents.belief import Belief, BeliefModel
from agents.fusion.base import Broadcast, OwnOnly
from agents.fusion.consensus import Consensus, log_odds, probability
from swarm.config import loader as scenario
from swarm.core import probmap
from swarm.protocol.records import Gimbal, MapCells, ObsRecord, Pose, RadioBundle

log = logging.getLogger(__name__)

IDS = ("uav-1", "uav-2", "uav-3")
LANE_Y = {"uav-1": 400.0, "uav-2": 700.0, "uav-3": 1000.0}
ALT = {"uav-1": 150.0, "uav-2": 180.0, "uav-3": 150.0}
TARGETS = np.array([[500.0, 400.0], [480.0, 1000.0]])
N_OBS, N_QUIET = 40, 20
DOWN = Gimbal(0.0, 0.0)
MODE = "global_search"

Links = Callable[[str, str, int], bool]  # (sender, receiver, step sent) -> delivered at step + 1


def perfect(a: str, b: str, k: int) -> bool:
    return True


def chain(a: str, b: str, k: int) -> bool:
    """uav-1 and uav-3 are out of range of each other; uav-2 hears both."""
    return {a, b} != {"uav-1", "uav-3"}


def lossy(p: float, seed: int) -> Links:
    rng = np.random.default_rng(seed)
    drop = {(a, b, k): bool(rng.random() < p) for k in range(N_OBS + N_QUIET) for a in IDS for b in IDS}
    return lambda a, b, k: not drop[(a, b, k)]


def make_model(overrides: tuple[str, ...] = ()) -> BeliefModel:
    m = BeliefModel.from_scenario(scenario.load(None, overrides))
    return dataclasses.replace(m, cameras={**m.cameras, "uav-3": m.cameras["uav-1"]})


@pytest.fixture(scope="module")
def model() -> BeliefModel:
    return make_model()


def make_records(m: BeliefModel, seed: int = 1) -> list[list[ObsRecord]]:
    """records[k] = the three UAVs' records of step k."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(N_OBS + N_QUIET):
        row = []
        for u in IDS:
            x = 300.0 + 6.0 * k if k < N_OBS else -5000.0  # 20 m/s for 0.3 s; then out of the map
            pose = Pose(x, LANE_Y[u], ALT[u], 0.0)
            seen = set(m.footprint(ObsRecord(u, k, k, pose, DOWN, np.empty((0, 2)))).tolist())
            inside = [t for t in TARGETS if int(t[1] // 20) * m.grid.nx + int(t[0] // 20) in seen]
            det = [t + rng.normal(0.0, 3.0, 2) for t in inside]
            row.append(ObsRecord(u, k, k, pose, DOWN, np.array(det, dtype=np.float64).reshape(-1, 2)))
        out.append(row)
    return out


@pytest.fixture(scope="module")
def records(model: BeliefModel) -> list[list[ObsRecord]]:
    return make_records(model)


@dataclasses.dataclass
class Run:
    fusions: dict[str, object]
    maps: list[list[np.ndarray]]  # maps[k][i]: UAV IDS[i]'s map after step k
    sent: dict[tuple[str, int], np.ndarray]  # (sender, step) -> its log-odds map when it sent

    def disagreement(self, k: int) -> float:
        """Mean over pairs of UAVs of the mean absolute difference of their maps."""
        return float(np.mean([np.abs(a - b).mean() for a, b in itertools.combinations(self.maps[k], 2)]))


def drive(
    make: Callable[[str], object],
    records: list[list[ObsRecord]],
    links: Links = perfect,
    route: Callable[[RadioBundle, str], list[int]] | None = None,
    after_ingest: Callable[[int, Run], None] | None = None,
) -> Run:
    """Step the strategies. ``links`` decides delivery (at step + 1); ``route``
    (bundle, receiver) -> the steps it is delivered at (a list: late,
    duplicated, or none) overrides it."""
    fs = {u: make(u) for u in IDS}
    inbox: dict[tuple[str, int], list[RadioBundle]] = {}
    run = Run(fs, [], {})
    for k, row in enumerate(records):
        for u in IDS:
            for b in sorted(inbox.pop((u, k), []), key=lambda b: (b.sender, b.step)):
                fs[u].ingest(b)
        if after_ingest is not None:
            after_ingest(k, run)
        for rec in row:
            f = fs[rec.origin]
            f.observe(k, rec)
            bundle = f.outgoing(k, rec.pose, MODE)
            run.sent[(rec.origin, k)] = log_odds(f.belief.q)
            for r in IDS:
                if r == rec.origin:
                    continue
                steps = route(bundle, r) if route is not None else ([k + 1] if links(rec.origin, r, k) else [])
                for s in steps:
                    inbox.setdefault((r, s), []).append(bundle)
        run.maps.append([fs[u].belief.q.copy() for u in IDS])
    return run


def oracle_maps(m: BeliefModel, records: list[list[ObsRecord]]) -> list[np.ndarray]:
    """The fold of ALL records in canonical order: per step, advance, then
    every record of the step sorted by origin."""
    b, out = Belief.initial(m), []
    for k, row in enumerate(records):
        b.advance(m, k)
        for rec in sorted(row, key=lambda r: r.origin):
            b.apply(m, rec)
        out.append(b.q.copy())
    return out


def consensus(m: BeliefModel, **kw: object) -> Callable[[str], Consensus]:
    return lambda u: Consensus(m, u, IDS, **kw)


# ------------------------------------------------------------------ agreement
@pytest.mark.parametrize("links, ratio", [(perfect, 0.2), (chain, 0.3)], ids=["all-in-range", "chain"])
def test_maps_agree_far_more_than_independent_maps(model, records, links, ratio) -> None:
    cons = drive(consensus(model), records, links)
    alone = drive(lambda u: OwnOnly(model, u), records, links)
    obs = range(1, N_OBS)
    d_cons = np.mean([cons.disagreement(k) for k in obs])
    d_alone = np.mean([alone.disagreement(k) for k in obs])
    log.info("[%s] disagreement while observing: consensus %.6f, none %.6f", links.__name__, d_cons, d_alone)
    assert d_cons < ratio * d_alone
    # once nobody observes, the exchange steps shrink the disagreement to ~0
    quiet = [cons.disagreement(k) for k in range(N_OBS, N_OBS + N_QUIET)]
    assert all(b <= a + 1e-12 for a, b in zip(quiet[1:], quiet[2:]))
    assert quiet[-1] < 1e-6 < 1e-3 * alone.disagreement(N_OBS + N_QUIET - 1)
    assert quiet[-1] < 0.01 * quiet[0]


def test_all_in_range_on_perfect_links_gives_bit_identical_log_odds(model, records) -> None:
    """Same neighbours, same weights, same canonical sum: the same bits."""
    run = drive(consensus(model), records)
    for k in range(N_OBS + 2, N_OBS + N_QUIET):
        ls = [log_odds(q) for q in run.maps[k]]
        assert all(np.array_equal(ls[0], x) for x in ls[1:])


def test_lossy_links_still_agree(model, records) -> None:
    cons = drive(consensus(model), records, lossy(0.3, seed=7))
    alone = drive(lambda u: OwnOnly(model, u), records)
    d_cons = np.mean([cons.disagreement(k) for k in range(1, N_OBS)])
    d_alone = np.mean([alone.disagreement(k) for k in range(1, N_OBS)])
    assert d_cons < 0.35 * d_alone


# ------------------------------------------------------------------- oracle
@pytest.mark.parametrize("sensor", [(), ("sensor.alpha=0.6", "sensor.beta=0.1")], ids=["default", "alpha0.6-beta0.1"])
def test_consensus_stays_away_from_the_oracle(sensor) -> None:
    """With perfect links and every record delivered and averaged, the
    consensus maps agree with each other but not with the oracle (evidence
    seen by one UAV is diluted by the weights), while broadcast, which
    applied every record, holds the oracle's map exactly."""
    m = make_model(sensor)
    recs = make_records(m)
    oracle = oracle_maps(m, recs)
    cons = drive(consensus(m), recs)
    bcast = drive(lambda u: Broadcast(m, u), recs)
    k = N_OBS + 1  # the last records were delivered at N_OBS and averaged in observe(N_OBS + 1)
    evidence = oracle[k] != probmap.UNKNOWN
    assert evidence.sum() > 100
    for q in bcast.maps[k]:
        assert np.array_equal(q, oracle[k])
    assert np.array_equal(oracle[k], oracle[k])  # the oracle's own distance is 0
    q_gap = [float(np.abs(q - oracle[k])[evidence].mean()) for q in cons.maps[k]]
    l_gap = [float(np.abs(log_odds(q) - log_odds(oracle[k]))[evidence].mean()) for q in cons.maps[k]]
    whole = [float(np.abs(q - oracle[k]).mean()) for q in cons.maps[k]]
    log.info("[%s] consensus vs oracle on %d cells with evidence: mean |dq| %s, mean |dL| %s; whole map %s",
             "/".join(sensor) or "default", evidence.sum(), np.round(q_gap, 4), np.round(l_gap, 3), np.round(whole, 5))
    assert cons.disagreement(k) < 1e-4  # they agree with each other...
    assert min(l_gap) > 0.1  # ...but not with the oracle
    if sensor:
        assert min(q_gap) > 0.05 and min(whole) > 0.001
    else:
        assert min(q_gap) > 5e-4  # alpha = 1, beta = 0 saturates the log-odds: a small gap in q


# ------------------------------------------------------- the cells encoding
def test_reconstruction_equals_the_senders_map_on_perfect_links(model, records) -> None:
    checked = 0

    def check(k: int, run: Run) -> None:
        nonlocal checked
        for r, s in itertools.permutations(IDS, 2):
            if k >= 1:
                assert np.array_equal(run.fusions[r].reconstruction(s), run.sent[(s, k - 1)].reshape(model.grid.shape))
                checked += 1

    drive(consensus(model), records, after_ingest=check)
    assert checked == 6 * (N_OBS + N_QUIET - 1)


def test_full_and_changed_cells_give_the_same_maps_on_perfect_links(model, records) -> None:
    a = drive(consensus(model, cells="changed"), records)
    b = drive(consensus(model, cells="full"), records)
    for qa, qb in zip(a.maps, b.maps):
        assert all(np.array_equal(x, y) for x, y in zip(qa, qb))


def _exactness(model, records, route, full_every: int) -> list[bool]:
    """Per step k >= 1: does uav-2's reconstruction of uav-1 equal uav-1's
    map as sent at k - 1 (after the ingest of step k)?"""
    exact: list[bool] = []

    def check(k: int, run: Run) -> None:
        if k >= 1:
            sent = run.sent[("uav-1", k - 1)].reshape(model.grid.shape)
            exact.append(bool(np.array_equal(run.fusions["uav-2"].reconstruction("uav-1"), sent)))
            assert np.array_equal(run.fusions["uav-3"].reconstruction("uav-1"), sent)  # that link lost nothing

    drive(consensus(model, full_every=full_every), records, route=route, after_ingest=check)
    return exact


def test_a_lost_bundle_leaves_the_reconstruction_wrong_until_the_next_full_map(model, records) -> None:
    def route(b: RadioBundle, r: str) -> list[int]:
        return [] if (b.sender, r, b.step) == ("uav-1", "uav-2", 10) else [b.step + 1]

    exact = _exactness(model, records, route, full_every=20)  # exact[i] is about the bundle of step i
    assert all(exact[:10])
    assert not any(exact[10:20])  # bundle 10 lost: wrong through the bundle of step 19
    assert all(exact[20:])  # step 20 sends the full map: exact again


def test_late_and_duplicated_bundles_never_roll_a_cell_back(model, records) -> None:
    def route(b: RadioBundle, r: str) -> list[int]:
        if (b.sender, r, b.step) == ("uav-1", "uav-2", 10):
            return [14, 14, 15]  # after the bundles of steps 11 and 12, twice, then again
        return [b.step + 1]

    exact = _exactness(model, records, route, full_every=50)
    assert all(exact[:10])
    assert not any(exact[10:13])  # bundle 10 missing while 11 and 12 are in
    assert all(exact[13:])  # bundle 10 filled the gap without undoing 11 and 12


def test_changed_cells_are_a_small_fraction_of_the_full_map(model, records) -> None:
    mean = {}
    for cells in ("changed", "full"):
        run = drive(consensus(model, cells=cells), records)
        fs = run.fusions.values()
        mean[cells] = np.mean([f.cells_sent / f.bundles_sent for f in fs])
    size = model.grid.shape[0] * model.grid.shape[1]
    log.info("cells sent per step: changed %.1f, full %.1f (x16 bytes: %.0f B vs %.0f B)",
             mean["changed"], mean["full"], 16 * mean["changed"], 16 * mean["full"])
    assert mean["full"] == size
    assert mean["changed"] < mean["full"] / 5


def test_bundles_carry_the_own_record_and_sorted_log_odds_cells(model, records) -> None:
    f = Consensus(model, "uav-1", IDS)
    f.observe(0, records[0][0])
    b0 = f.outgoing(0, records[0][0].pose, MODE)
    assert b0.records == (records[0][0],)
    assert b0.cells.shape == model.grid.shape and b0.cells.index.size == model.grid.shape[0] * model.grid.shape[1]
    f.observe(1, records[1][0])
    assert f.outgoing(1, records[1][0].pose, MODE).cells.index.size == 0  # nothing changed
    f.observe(10, records[10][0])  # the footprint moved 60 m; the old one eroded
    b1 = f.outgoing(10, records[10][0].pose, MODE)
    idx = b1.cells.index
    assert idx.dtype == np.int64 and b1.cells.log_odds.dtype == np.float64
    assert np.all(np.diff(idx) > 0) and 0 < idx.size < 1000
    assert np.array_equal(b1.cells.log_odds, log_odds(f.belief.q).reshape(-1)[idx])
    again = f.outgoing(10, records[10][0].pose, MODE)  # idempotent within a step
    assert np.array_equal(again.cells.index, idx) and f.bundles_sent == 3


# ------------------------------------------------- values, snapping, tracks
def test_values_stay_in_0_1_and_near_half_means_exactly_half(model, records) -> None:
    for links in (perfect, chain, lossy(0.3, seed=3)):
        run = drive(consensus(model), records, links)
        q = np.array(run.maps)
        assert q.min() >= 0.0 and q.max() <= 1.0
        assert not np.any((q != 0.5) & (np.abs(q - 0.5) <= 1e-9))


def _cells_bundle(m: BeliefModel, sender: str, step: int, index: list[int], values: list[float], cls=MapCells, **kw):
    cells = cls(m.grid.shape, np.array(index, dtype=np.int64), np.array(values, dtype=np.float64), **kw)
    return RadioBundle(sender, step, Pose(0.0, 0.0, 150.0, 0.0), MODE, (), cells=cells)


def _quiet(uav: str, k: int) -> ObsRecord:
    return ObsRecord(uav, k, k, Pose(-5000.0, 0.0, 150.0, 0.0), DOWN, np.empty((0, 2)))


def test_averaging_snaps_near_half_to_exactly_half(model) -> None:
    """A cell averaged to within 1e-9 of 0.5 is exactly 0.5, so the
    propagation law (which tests == 0.5) spreads the unknown from it."""
    nx = model.grid.nx
    look = ObsRecord("uav-1", 0, 0, Pose(500.0, 400.0, 150.0, 0.0), DOWN, np.empty((0, 2)))
    c, c2 = 20 * nx + 25, 18 * nx + 23  # inside the footprint, with two rings of neighbours

    def cross(i: int) -> list[int]:
        return [i - 1, i + 1, i - nx, i + nx]

    def ring2(i: int) -> set[int]:
        return {j for n in cross(i) for j in cross(n)}

    assert ring2(c) | ring2(c2) <= set(model.footprint(look).tolist()) and c not in ring2(c2)
    f = Consensus(model, "uav-1", ("uav-1", "uav-2"))  # w = 1/2 each
    f.observe(0, look)
    a = float(log_odds(np.array(0.0)))  # the seen cells: q = 0, L = ln(1e-6 / (1 - 1e-6))
    f.ingest(_cells_bundle(model, "uav-2", 0, [c2, c], [-a + 1e-3, -a + 3e-9]))
    f.observe(1, _quiet("uav-1", 1))
    q = f.belief.q.reshape(-1)
    assert q[c] == 0.5  # 1 / (1 + exp(-1.5e-9)) = 0.5 + 3.75e-10: snapped
    # the other seen cells were averaged with the peer's 0.5 (L = 0) to L = a / 2
    half = float(probability(np.array(0.5 * a)))
    assert all(q[i] == pytest.approx(half + model.propagation.p_unit, rel=1e-12) for i in cross(c))  # toward a true 0.5
    assert q[c2] == pytest.approx(float(probability(np.array(5e-4))), rel=1e-9) and q[c2] != 0.5
    assert all(q[i] == half for i in cross(c2))  # 0.500125 is not unknown: nothing spreads from it
    assert np.count_nonzero(f.belief.q == 0.5) == model.grid.shape[0] * nx - model.footprint(look).size + 1


def test_a_heard_record_feeds_the_tracker_but_not_the_map(model) -> None:
    pose = Pose(500.0, 400.0, 180.0, 0.0)
    heard = [RadioBundle("uav-2", k, pose, MODE, (ObsRecord("uav-2", k, k, pose, DOWN, np.array([[500.0, 400.0]])),))
             for k in (0, 1)]  # two hits: the track is confirmed and imprinted
    c, b = Consensus(model, "uav-1", IDS), Broadcast(model, "uav-1")
    for f in (c, b):
        for k in (0, 1):
            f.observe(k, _quiet("uav-1", k))
            f.ingest(heard[k])
            f.ingest(heard[k])  # a duplicate is used once
    assert len(c.belief.tracks.tracks) == len(b.belief.tracks.tracks) == 1
    assert c.belief.tracks.tracks[0].confirmed and b.belief.tracks.tracks[0].confirmed
    assert np.array_equal(c.belief.tracks.tracks[0].x, b.belief.tracks.tracks[0].x)
    assert c.belief.q.min() == 0.5 and c.belief.q.max() > 0.75  # the imprint only, no footprint
    assert b.belief.q.min() == 0.0  # broadcast applied the footprint
    imprinted = c.belief.q != 0.5
    assert np.array_equal(c.belief.q[imprinted], b.belief.q[imprinted])
    assert c.poses()["uav-2"] == (1, pose)


# ------------------------------------------------------------------ weights
class DegreeCells(MapCells):
    """A MapCells that carries the sender's degree (the proposed field)."""

    def __init__(self, shape, index, log_odds, degree: int) -> None:
        super().__init__(shape, index, log_odds)
        object.__setattr__(self, "degree", degree)


def test_weights_metropolis_max_degree_and_the_unknown_degree_bound(model) -> None:
    ids = ("a", "b", "c", "d")
    f = Consensus(model, "b", ids)
    f.ingest(_cells_bundle(model, "a", 0, [1], [1.0]))
    f.ingest(_cells_bundle(model, "c", 0, [1], [1.0]))
    # d_j unknown: bounded by N - 1 = 3, so w = 1 / 4 (the max-degree weight)
    assert f.weights() == {"a": Fraction(1, 4), "c": Fraction(1, 4), "b": Fraction(1, 2)}
    f = Consensus(model, "b", ids)
    f.ingest(_cells_bundle(model, "a", 0, [1], [1.0], DegreeCells, degree=1))
    f.ingest(_cells_bundle(model, "c", 0, [1], [1.0], DegreeCells, degree=3))
    assert f.weights() == {"a": Fraction(1, 3), "c": Fraction(1, 4), "b": Fraction(5, 12)}
    f = Consensus(model, "b", ids, weight="max_degree")
    f.ingest(_cells_bundle(model, "a", 0, [1], [1.0], DegreeCells, degree=1))
    assert f.weights() == {"a": Fraction(1, 4), "b": Fraction(3, 4)}
    # a bundle without cells, its own, or from a stranger is not a neighbour for the map
    f = Consensus(model, "b", ids)
    f.ingest(RadioBundle("a", 0, Pose(0.0, 0.0, 150.0, 0.0), MODE, ()))
    f.ingest(_cells_bundle(model, "b", 0, [1], [1.0]))
    f.ingest(_cells_bundle(model, "zz", 0, [1], [1.0]))
    assert f.weights() == {"b": Fraction(1)}


def test_malformed_cells_are_rejected_not_applied(model) -> None:
    f = Consensus(model, "uav-1", IDS)
    n = model.grid.shape[0] * model.grid.shape[1]
    bad = [
        RadioBundle("uav-2", 0, Pose(0.0, 0.0, 150.0, 0.0), MODE, (),
                    cells=MapCells((3, 3), np.array([0]), np.array([1.0]))),
        _cells_bundle(model, "uav-2", 0, [n], [1.0]),
        _cells_bundle(model, "uav-2", 0, [-1], [1.0]),
        _cells_bundle(model, "uav-2", 0, [1], [float("nan")]),
    ]
    for b in bad:
        f.ingest(b)
    assert f.rejected == 4 and f.weights() == {"uav-1": Fraction(1)}
    assert not np.any(f.reconstruction("uav-2"))


def test_bad_arguments() -> None:
    m = make_model()
    with pytest.raises(ValueError, match=r"cells must be one of \(.*\), got 'some'"):
        Consensus(m, "uav-1", IDS, cells="some")
    with pytest.raises(ValueError, match=r"weight must be one of \(.*\), got 'uniform'"):
        Consensus(m, "uav-1", IDS, weight="uniform")
    with pytest.raises(ValueError, match=r"full_every must be >= 1, got 0"):
        Consensus(m, "uav-1", IDS, full_every=0)


# ------------------------------------------------------ determinism, purity
def test_deterministic_whatever_the_order_of_the_ids(model, records) -> None:
    links = lossy(0.3, seed=11)
    a = drive(consensus(model), records, links)
    b = drive(lambda u: Consensus(model, u, tuple(reversed(IDS))), records, links)
    c = drive(consensus(model), records, links)
    for x, y, z in zip(a.maps, b.maps, c.maps):
        for qx, qy, qz in zip(x, y, z):
            assert np.array_equal(qx, qy) and np.array_equal(qx, qz)


def test_the_module_is_pure() -> None:
    path = Path(__file__).resolve().parents[1] / "agents" / "fusion" / "consensus.py"
    tree = ast.parse(path.read_text())
    mods = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    mods |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not mods & {"asyncio", "zenoh", "time", "random", "socket", "threading", "subprocess", "datetime"}
    calls = {n.func.id for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
    assert not calls & {"open", "print", "input"}
    assert "np.random" not in path.read_text()
