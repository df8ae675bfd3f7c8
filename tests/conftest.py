"""Shared test configuration. The swarm fixtures (zenoh_router,
zenoh_bus_factory, swarm_factory) come from the ``uav_swarm`` pytest plugin
(swarm/testing.py, a pytest11 entry point); ``pytester`` runs inner pytest
sessions to check that plugin's teardown."""

pytest_plugins = ["pytester"]

# The suite runs on two workers (pytest-xdist, ``-n 2 --dist loadfile``: a file's tests on one worker, its
# module fixtures set up once). So a test must not depend on which tests ran before it in its process.
