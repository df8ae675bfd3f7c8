"""``linear_sum_assignment`` (scipy's), without importing ``scipy.optimize``.

The assignment solver is one compiled module of scipy's
(``scipy/optimize/_lsap``), and ``scipy.optimize.linear_sum_assignment`` is
that module's function itself. Importing ``scipy.optimize`` runs the whole
package's initialisation, about half a second of a process's start-up; a
swarm of agent processes pays it once each, on two cores. So the module is
loaded alone from scipy's folder: the same function, the same bits. If it
cannot be found there (another scipy layout), the package is imported as
usual.
"""

from __future__ import annotations

import importlib.util
import logging
from pathlib import Path
from typing import Any, Callable

log = logging.getLogger(__name__)


def _load() -> Callable[..., Any]:
    try:
        import scipy

        path = next((Path(scipy.__file__).parent / "optimize").glob("_lsap.*"))
        spec = importlib.util.spec_from_file_location("scipy.optimize._lsap", path)
        if spec is None or spec.loader is None:
            raise ImportError(f"no loader for {path}")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module.linear_sum_assignment  # type: ignore[no-any-return]
    except (StopIteration, ImportError, AttributeError, OSError) as e:
        log.debug("scipy's _lsap not loaded alone (%s): importing scipy.optimize", e)
        from scipy.optimize import linear_sum_assignment

        return linear_sum_assignment  # type: ignore[no-any-return]


linear_sum_assignment = _load()
