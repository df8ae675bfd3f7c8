"""Shared test configuration. The swarm fixtures (zenoh_router,
zenoh_bus_factory, swarm_factory) come from the ``uav_swarm`` pytest plugin
(swarm/testing.py, a pytest11 entry point); ``pytester`` runs inner pytest
sessions to check that plugin's teardown."""

pytest_plugins = ["pytester"]

# The suite runs on two workers (pytest-xdist, ``-n 2 --dist loadfile``: a file's tests on one worker, its module
# fixtures set up once), which take the files in collection order: the longest files go first, so that no
# minute-long file starts last while the other worker idles. Only the order changes; a file not listed keeps its place.
LONG_FIRST = (
    "test_chaos.py", "test_runtime.py", "test_runtime_swarm.py", "test_faults.py", "test_anti_entropy_scale.py",
    "test_long_mission.py", "test_nonsense_input.py", "test_bench_scale.py", "test_flood.py", "test_bad_input.py",
    "test_live_view.py", "test_run_check.py", "test_kernels.py",
)


def pytest_collection_modifyitems(items: list) -> None:  # type: ignore[type-arg]
    rank = {name: i for i, name in enumerate(LONG_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each file's own order kept
