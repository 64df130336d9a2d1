"""Where per-frame work runs: the backends' names and rough start-up costs (no imports,
so the command line can offer them before it loads anything)."""

BACKENDS = ("loky", "threading", "sequential", "dask")
"""loky: worker processes (default); threading; sequential: in-process; dask: a cluster."""

STARTUP_SECONDS = {"loky": 1.0, "dask": 2.0}
"""Rough start-up cost of the process backends: with ``adaptive`` runs, frames go to
worker processes only when the time saved (estimated from a first frame) exceeds it."""
