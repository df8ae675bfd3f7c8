"""The config ring, a leaf: the scenario's vocabulary, values, schema and loader.

``vocab`` (the names keys may take), ``links`` (the radio link's
parameters, declared once), ``types`` (the scenario as frozen values),
``field`` and ``schema`` (key paths, types, bounds), ``check`` (the
checks), ``loader`` (the default TOML, files, overrides). It imports no
other part of the project (``tests/test_layout.py``).
"""
