"""The world ring (pure): targets, airframes and cameras, and what a run records.

``model`` (the simulated world), ``targets`` (the explicit targets and those
drawn from the seed), ``side`` (the world's part of a step, the same under
both drivers), ``truth`` (what the world knew at a step), ``recorder`` (the
timeline and the summary), ``snapshots`` (the strip of Figs. 14.6-14.8).
"""
