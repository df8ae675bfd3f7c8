"""The outputs: the run folder (written atomically) and its figures."""
