"""The optional C kernels (swarm/core/_kernels.c); everything else is in pyproject.toml.

``optional=True``: without a C compiler the install goes on and the numpy
versions of the kernels run (the same bits, slower; see swarm.core.kernels)."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "swarm.core._kernels",
            ["swarm/core/_kernels.c"],
            # numpy's baseline CPU; no fused multiply-add: numpy's bits
            extra_compile_args=["-O3", "-march=x86-64-v2", "-ffp-contract=off"],
            optional=True,
        )
    ]
)
