"""Where per-frame work runs: the backends' names and rough start-up costs (no imports
but ``sys``, so the command line can offer them before it loads anything).

The default on Linux is ``fork`` (``runner/forks.py``): with ``jobs`` > 1, the main
process computes a node's first frame, which builds its setup state (a factorization:
never pickled; the C solvers' states do not pickle at all), then forks ``jobs - 1``
processes that inherit it and share the frames left. Each has a GIL of its own, so the
sparse solves and the Python between numpy's loops run in parallel too: on 2 cores at
56k faces the per-frame functions run 1.9x faster with 2 processes, where ``threading``
(``jobs`` threads of the main process, sharing the state and one GIL) gives 1.5x and
worker processes started afresh (``loky``) 1.0-1.1x (each imports everything and
builds its own setup state, which a node's frames are too short to repay). ``threading``
is the default elsewhere, and what a run without a cache folder uses; ``loky`` suits
long per-frame work; ``dask`` runs on a cluster.
"""

import sys

BACKENDS = ("fork", "threading", "loky", "sequential", "dask")
"""fork: processes forked from the main one once a node's setup is built (default on
Linux); threading: threads of the main process (default elsewhere); loky: worker
processes started afresh; sequential: in-process, one frame after the other; dask: a
cluster."""

DEFAULT_BACKEND = "fork" if sys.platform.startswith("linux") else "threading"
"""The backend of ``run`` and of ``ebdt run`` when none is given. (macOS can fork, but its
system libraries are not safe to use in a forked child: threads there.)"""

STARTUP_SECONDS = {"loky": 1.0, "dask": 2.0}
"""Rough start-up cost of the process backends: with ``adaptive`` runs, frames go to
worker processes only when the time saved (estimated from a first frame) exceeds it."""
