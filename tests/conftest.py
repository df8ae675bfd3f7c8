"""Shared test configuration. The swarm fixtures (zenoh_router,
zenoh_bus_factory, swarm_factory) come from the ``uav_swarm`` pytest plugin
(swarm/testing.py, a pytest11 entry point); ``pytester`` runs inner pytest
sessions to check that plugin's teardown."""

pytest_plugins = ["pytester"]
