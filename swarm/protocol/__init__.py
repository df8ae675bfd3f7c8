"""The protocol ring (pure): what crosses between the world and the UAVs.

``records`` (poses, observation records, radio bundles, commands),
``messages`` (the world's and the agents' messages), ``wire`` (their
msgpack codec, validated on decode), ``keys`` (every Zenoh key expression).
"""
