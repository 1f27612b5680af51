"""One BLAS thread: the matrices here are small (28 to 100 states).

OpenBLAS starts one thread per core and lets them spin while they wait for work. For
28-state eigenvalue problems they do nothing useful, and on a busy 2-core machine the
spinning threads take a whole core from the processes beside them (measured: 70 % of the
stability monitor's CPU was OpenBLAS threads waiting). Every ROS node, every study worker
and the ride table therefore run BLAS with one thread.

``threadpoolctl`` sets the limit at run time (numpy is already loaded by then); without it
the ``*_NUM_THREADS`` variables are set for child processes only and BLAS keeps its threads.
"""
from __future__ import annotations

import contextlib
import os

#: the variables the BLAS/OpenMP runtimes read at start-up
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


def one_blas_thread(environ: bool = False):
    """Limit BLAS to one thread from now on; returns the limiter (a context manager: leaving
    it restores the previous limits) or a null context when ``threadpoolctl`` is missing.

    ``environ``: also set :data:`THREAD_VARS` to 1 in ``os.environ`` (for the processes this
    one starts).
    """
    if environ:
        for v in THREAD_VARS:
            os.environ[v] = "1"
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:          # optional: without it BLAS keeps its threads
        return contextlib.nullcontext()
    return threadpool_limits(limits=1)
