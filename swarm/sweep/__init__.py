"""Parameter sweeps: many missions over a grid of scenario values and seeds.

A sweep file (TOML)::

    name = "loss"                 # optional; default: the file's stem (letters, digits, _ - .)
    base = "scenario.toml"        # optional; relative to the sweep file; default: the built-in default
    seeds = 10                    # required: n means seeds 1..n; or a list such as [1, 5, 9]
    [set]                         # optional: fixed overrides, applied to every run
    "mission.duration_s" = 150
    [grid]                        # the cartesian product of these lists (the last key varies fastest)
    "network.loss" = [0.0, 0.3, 0.6]
    "fusion.strategy" = ["none", "broadcast", "consensus", "replay"]

or, instead of ``[grid]``, a list of points, each setting the same keys::

    [[points]]
    "network.loss" = 0.0
    "fusion.strategy" = "none"
    [[points]]
    "network.loss" = 0.3
    "fusion.strategy" = "replay"

Keys are scenario key paths as ``--set`` takes them (``"uavs[1].altitude_m"``),
quoted, or as nested TOML tables; values are TOML values. Each run's scenario
is the base (the default, with the ``base`` file merged over it), then
``[set]``, then the point's values, then the seed. Everything is checked
before the first run (:mod:`swarm.sweep.spec`, :mod:`swarm.sweep.jobs`,
:mod:`swarm.drivers.preflight`): the file's keys, its lists and seeds, every
run's scenario through ``from_dict`` and its grid (memory, wire), then the
folder; a problem raises :class:`SweepError` naming the file and key.

``swarm sweep SWEEP.toml [--out DIR] [--jobs N] [--runner inproc|zenoh]
[--scheduler ADDRESS]`` writes, in ``DIR`` (default ``sweeps/<name>``):

- ``runs/<key>.json``: one file per finished run (key: a hash of the resolved
  scenario and the runner), written at once: point, seed, runner, status
  ``ok``/``failed``, the error (message and traceback) or the summary, the
  resolved scenario; with ``--runner zenoh`` also the run folder ``runs/<key>/``;
- ``results.csv``, ``aggregate.csv``, ``sweep.json`` (:mod:`swarm.sweep.results`);
- ``plots/<metric>__vs__<key>.png`` (:mod:`swarm.sweep.plot`).

Running the same command again skips the runs that are done (status ok),
runs again the failed and missing ones, and rewrites the tables from the run
files (:mod:`swarm.sweep.driver`). Runs go to a local pool of spawned
processes (``--jobs``, default all cores in process, 1 over Zenoh; they die
with the sweep, :mod:`swarm.sweep.lifeline`) or, with ``--scheduler``, to a
Dask distributed cluster (:mod:`swarm.sweep.backends`).

``--execute MODULE:FUNCTION`` runs ``FUNCTION(scenario, run_dir)`` (returning
a summary dict) instead of the runner's mission: for custom experiments, and
for the tests, which make exactly one run fail this way. It changes the runs'
keys. The module must be importable by the workers.
"""

from swarm.sweep.driver import Options, Outcome, run_sweep
from swarm.sweep.jobs import Job, build_jobs
from swarm.sweep.runner import run_one
from swarm.sweep.spec import Sweep, SweepError, load_sweep

__all__ = ["Job", "Options", "Outcome", "Sweep", "SweepError", "build_jobs", "load_sweep", "run_one", "run_sweep"]
