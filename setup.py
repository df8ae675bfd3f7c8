"""The optional C parts: the map's kernels (swarm/core/_kernels.c) and the
radio decoder's passes (swarm/protocol/_wirec.c); everything else is in
pyproject.toml.

``optional=True``: without a C compiler the install goes on and the numpy or
Python versions run (the same values, slower; see swarm.core.kernels and
swarm.protocol.wire)."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "swarm.core._kernels",
            ["swarm/core/_kernels.c"],
            # numpy's baseline CPU; no fused multiply-add: numpy's bits
            extra_compile_args=["-O3", "-march=x86-64-v2", "-ffp-contract=off"],
            optional=True,
        ),
        Extension("swarm.protocol._wirec", ["swarm/protocol/_wirec.c"], extra_compile_args=["-O2"], optional=True),
    ]
)
