"""The bus ring: bytes on keys, subscriptions with bounded queues, liveliness.

``base`` is the interface, ``memory`` the in-process implementation,
``zenoh_bus`` the one over Eclipse Zenoh. It knows nothing of the messages
it carries (``swarm.protocol``) or of who sends them.
"""
