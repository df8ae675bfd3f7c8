"""``swarm bench``: the speed figures, measured in one run (``main``), with
the sweep's throughput (``sweep``), the lockstep's messaging floor over Zenoh
(``floor``) and the cell-by-cell transcription the vectorised map step is
measured against (``transcription``, also the tests' oracle)."""
