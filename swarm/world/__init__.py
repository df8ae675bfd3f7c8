"""The world ring (pure): targets, airframes and cameras, and what a run records.

``model`` (the simulated world), ``side`` (the world's part of a step, the
same under both drivers), ``recorder`` (the timeline and the summary).
"""
