"""Where per-frame work runs: the backends' names and rough start-up costs (no imports,
so the command line can offer them before it loads anything).

The default is ``threading``: with ``jobs`` > 1, the frames of a per-frame node run on
``jobs`` threads of the main process. They share the node's setup state (a factorization:
built once, never pickled; the C solvers' states do not pickle at all) and start at no
cost, and they run in parallel where the work releases the GIL, which per frame is most
of it (numpy's loops, the sparse solves, the cache's reads and writes). On 2 cores at 56k
faces that makes the per-frame chain about 1.4x faster with 2 jobs, where worker processes
(``loky``) gave 1.0-1.1x: each worker builds its own setup state, and a node's frames
are too short to repay that and the workers' start-up. ``loky`` remains the choice for
per-frame work that holds the GIL (pure-Python nodes); ``dask`` runs on a cluster.
"""

BACKENDS = ("threading", "loky", "sequential", "dask")
"""threading: threads of the main process (default); loky: worker processes;
sequential: in-process, one frame after the other; dask: a cluster."""

DEFAULT_BACKEND = "threading"
"""The backend of ``run`` and of ``ebdt run`` when none is given."""

STARTUP_SECONDS = {"loky": 1.0, "dask": 2.0}
"""Rough start-up cost of the process backends: with ``adaptive`` runs, frames go to
worker processes only when the time saved (estimated from a first frame) exceeds it."""
