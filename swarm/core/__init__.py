"""The pure core: decisions without I/O.

Nothing under this package reads a clock, draws from global random state, or
imports asyncio or zenoh (``tests/test_purity.py`` enforces it). Time is an
argument; random generators are passed in, derived with :func:`rng.rng_for`.
"""
