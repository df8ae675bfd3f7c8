"""``consensus``: log-odds map averaging with the neighbours in range.

After Hu, Xie, Lum and Xu, "Multiagent information fusion and cooperative
control in target search", IEEE TCST 2013. Each UAV folds only its OWN
observations into its map (Bayes footprint update); the maps then fuse by
averaging alone. What the others saw reaches a map only diluted by the
weights, so the UAVs come to agree, but not on the posterior an oracle that
applied every record would hold (DESIGN.md section 4).

Theory of operation, at step k:

1. ``ingest`` (bundles delivered at k): poses as :class:`Broadcast`; the
   sender's records feed the TRACKER only (association, update, initiation
   and the updated tracks' imprints, as :meth:`Belief.apply` does, without
   the footprint's Bayes update); the bundle's map cells update this UAV's
   reconstruction of the sender's map (log-odds, all 0 = q 0.5 at the
   start). A cell is only overwritten by a bundle of a later step than the
   one that last wrote it, so duplicated and reordered bundles are harmless.
2. ``observe(k, own)``: the neighbours "in range" are exactly the peers
   whose bundle (with cells) was ingested since the last observe. Once per
   step, BEFORE advancing, the map is averaged with their reconstructions in
   log-odds ``L = ln(q / (1 - q))`` (q clamped to [1e-6, 1 - 1e-6]):
   ``L_i <- L_i + sum_j w_ij (L_j - L_i)``. Then the belief advances to k
   and takes the own record of k.
3. ``outgoing(k)``: the own record of k (for the peers' trackers) and map
   cells in log-odds: ``cells="changed"`` sends the cells whose log-odds
   differ from the map this UAV sent last (and the whole map on every step
   that is a multiple of ``full_every``, to resync receivers that lost
   bundles); ``cells="full"`` sends the whole map every step.

Weights. ``"metropolis"``: ``w_ij = 1 / (1 + max(d_i, d_j))``, d = number of
neighbours averaged with at the step. ``d_i`` is known; ``d_j`` is the
sender's own count at the step of its bundle, read from ``cells.degree``
when the bundle carries one (a proposed field of :class:`MapCells`); when it
does not, the bound ``d_j <= N - 1`` (N = the swarm's size) is used, so the
weight is the max-degree weight ``1 / N``: never larger than the true
Metropolis weight, symmetric, and the self weight stays >= 1 / N.
``"max_degree"``: ``w_ij = 1 / N`` always. The update is computed as the
convex combination ``sum_k w_ik L_k`` over {i} and its neighbours in id
order, with exact rational weights rounded once, so UAVs that average the
same maps with the same weights (a fully connected swarm on perfect links)
get bit-identical cells. Only cells where some neighbour differs from L_i
are touched: elsewhere the sum is ``L_i`` (and q keeps its exact value, e.g.
0 from a perfect sensor rather than the clamp's 1e-6).

Snapping. Back in probability, ``q = 1 / (1 + exp(-L))``; an averaged cell
within 1e-9 of 0.5 is set to exactly 0.5, because the propagation laws
(swarm.core.probmap) test "a cell holding exactly 0.5".

Pure: no I/O, no clock, no random state; peers are always taken in sorted
order, so no set or dict order reaches the results.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from typing import cast

import numpy as np

from agents.belief import BeliefModel
from agents.fusion.base import Broadcast
from swarm.config.vocab import UavMode
from swarm.core import probmap
from swarm.protocol.records import MapCells, ObsRecord, Pose, RadioBundle

CELLS = ("changed", "full")
WEIGHTS = ("metropolis", "max_degree")
Q_CLAMP = 1e-6  # q is clamped to [Q_CLAMP, 1 - Q_CLAMP] for the log-odds
SNAP_TOL = 1e-9  # averaged cells this close to 0.5 become exactly 0.5


def log_odds(q: np.ndarray) -> np.ndarray:
    """``ln(q / (1 - q))`` of q clamped to [1e-6, 1 - 1e-6] (a new array).
    0.5 gives exactly 0."""
    c = np.clip(q, Q_CLAMP, 1.0 - Q_CLAMP)
    return cast(np.ndarray, np.log(c / (1.0 - c)))


def probability(log_odds_: np.ndarray) -> np.ndarray:
    """``1 / (1 + exp(-L))`` (a new array); 0 gives exactly 0.5."""
    return cast(np.ndarray, 1.0 / (1.0 + np.exp(-log_odds_)))


class Consensus(Broadcast):
    """Log-odds map averaging with the neighbours heard (see the module doc)."""

    name = "consensus"

    def __init__(
        self,
        model: BeliefModel,
        uav_id: str,
        uav_ids: Sequence[str],
        cells: str = "changed",
        full_every: int = 50,
        weight: str = "metropolis",
    ) -> None:
        if cells not in CELLS:
            raise ValueError(f"cells must be one of {CELLS}, got {cells!r}")
        if weight not in WEIGHTS:
            raise ValueError(f"weight must be one of {WEIGHTS}, got {weight!r}")
        if int(full_every) < 1:
            raise ValueError(f"full_every must be >= 1, got {full_every!r}")
        super().__init__(model, uav_id)
        self.ids = tuple(sorted(set(uav_ids) | {uav_id}))
        self.cells, self.full_every, self.weight = cells, int(full_every), weight
        size = model.grid.shape[0] * model.grid.shape[1]
        self._sent = np.zeros(size)  # log-odds of the map as last sent (what a receiver holds)
        self._recon: dict[str, np.ndarray] = {}  # peer -> its map as reconstructed (flat log-odds)
        self._stamp: dict[str, np.ndarray] = {}  # peer -> step of the bundle that last wrote each cell
        self._fresh: dict[str, tuple[int, int]] = {}  # peers heard since the last observe -> (step, d_j or -1)
        self._out: tuple[int, MapCells] | None = None  # the cells sent at a step (outgoing is idempotent)
        self.degree = 0  # d_i: neighbours averaged with at the last observe
        self.cells_sent = 0  # totals, for the bytes comparison
        self.bundles_sent = 0
        self.rejected = 0  # bundles whose cells were unusable (shape, indices, values)

    # ------------------------------------------------------------- receive
    def ingest(self, bundle: RadioBundle) -> None:
        super().ingest(bundle)  # poses; records -> use() (the tracker only)
        cells = bundle.cells
        if cells is None or bundle.sender == self.id or bundle.sender not in self.ids:
            return
        if not self._usable(cells):
            self.rejected += 1
            return
        recon = self._recon.get(bundle.sender)
        if recon is None:
            recon = self._recon[bundle.sender] = np.zeros_like(self._sent)
            self._stamp[bundle.sender] = np.full(recon.shape, -1, dtype=np.int64)
        stamp = self._stamp[bundle.sender]
        idx = np.asarray(cells.index, dtype=np.int64)
        newer = stamp[idx] < bundle.step  # never overwrite a cell with an older value
        recon[idx[newer]] = np.asarray(cells.log_odds, dtype=np.float64)[newer]
        stamp[idx[newer]] = bundle.step
        degree = int(getattr(cells, "degree", -1))  # d_j, when the bundle carries it
        if bundle.step >= self._fresh.get(bundle.sender, (-1, -1))[0]:
            self._fresh[bundle.sender] = (bundle.step, degree)  # the newest bundle's d_j

    def _usable(self, cells: MapCells) -> bool:
        idx, val = np.asarray(cells.index), np.asarray(cells.log_odds)
        return (
            tuple(cells.shape) == tuple(self.model.grid.shape)
            and idx.ndim == 1
            and idx.shape == val.shape
            and np.issubdtype(idx.dtype, np.integer)
            and (idx.size == 0 or (int(idx.min()) >= 0 and int(idx.max()) < self._sent.size))
            and bool(np.all(np.isfinite(val)))
        )

    def use(self, rec: ObsRecord) -> None:
        """A heard record feeds the tracker only: its footprint never touches
        the map (the map fuses by averaging alone)."""
        self.belief.apply_tracks(self.model, rec)

    # ---------------------------------------------------------------- step
    def observe(self, step: int, own: ObsRecord) -> list[str]:
        self._average()  # once per step, before advancing
        return super().observe(step, own)

    def weights(self) -> dict[str, Fraction]:
        """w_ij of the neighbours heard since the last observe, and w_ii
        under this UAV's own id (exact; they sum to 1)."""
        peers = sorted(self._fresh)
        d_i, n = len(peers), len(self.ids)
        w: dict[str, Fraction] = {}
        for p in peers:
            if self.weight == "max_degree":
                w[p] = Fraction(1, n)
            else:
                d_j = self._fresh[p][1]
                d_j = d_j if 0 <= d_j < n else n - 1  # unknown: the bound d_j <= N - 1
                w[p] = Fraction(1, 1 + max(d_i, d_j))
        w[self.id] = 1 - sum(w.values(), Fraction(0))
        return w

    def _average(self) -> None:
        peers = sorted(self._fresh)
        weights = self.weights()
        self._fresh = {}
        self.degree = len(peers)
        if not peers:
            return
        q = self.belief.q.reshape(-1)  # a view: written in place
        own = log_odds(q)
        maps = {p: self._recon[p] for p in peers}
        maps[self.id] = own
        differ = np.zeros(own.shape, dtype=bool)
        for p in peers:
            differ |= maps[p] != own
        cells = np.flatnonzero(differ)
        if cells.size == 0:
            return
        acc = np.zeros(cells.size)
        for uid in sorted(maps):  # sum_k w_ik L_k, in id order
            acc += float(weights[uid]) * maps[uid][cells]
        new = probability(acc)
        new[np.abs(new - probmap.UNKNOWN) <= SNAP_TOL] = probmap.UNKNOWN  # the laws test == 0.5
        q[cells] = new

    # ---------------------------------------------------------------- send
    def outgoing(self, step: int, pose: Pose, mode: UavMode) -> RadioBundle:
        records = (self._own,) if self._own is not None and self._own.step == step else ()
        if self._out is not None and self._out[0] == step:
            cells = self._out[1]  # asked twice at one step: the same cells
        else:
            cells = self._cells(step)
            self._out = (step, cells)
            self.cells_sent += int(cells.index.size)
            self.bundles_sent += 1
        return RadioBundle(self.id, step, pose, mode, records, cells=cells)

    def _cells(self, step: int) -> MapCells:
        now = log_odds(self.belief.q).reshape(-1)
        if self.cells == "full" or step % self.full_every == 0:
            idx = np.arange(now.size, dtype=np.int64)
        else:
            idx = np.flatnonzero(now != self._sent).astype(np.int64)
        self._sent = now
        values = now[idx]
        idx.setflags(write=False)
        values.setflags(write=False)  # bundles are shared by the receivers in process
        ny, nx = self.model.grid.shape
        return MapCells((ny, nx), idx, values, degree=self.degree)

    # ------------------------------------------------------------ inspect
    def reconstruction(self, peer: str) -> np.ndarray:
        """This UAV's reconstruction of ``peer``'s map, log-odds, grid shape (a copy)."""
        recon = self._recon.get(peer)
        if recon is None:
            return np.zeros(self.model.grid.shape)
        return recon.reshape(self.model.grid.shape).copy()
