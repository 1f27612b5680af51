"""The monitor's table of what lies past the boundary, computed in a worker process (plain
Python, no ROS).

:func:`maglev_core.analysis.beyond.past_boundary` runs the nonlinear loop for seconds of CPU: it
runs in one spawned worker process, so the monitor's own thread (its acknowledgements, its
eigenvalues) never waits for it. One job at a time; the newest loop's table is the one asked for
next, and a table of a loop that no longer runs is dropped by the core (``set_past``)."""
from __future__ import annotations

import multiprocessing as mp

#: at exit, wait at most this long (s, wall) for a table being computed, so the result file
#: holds the table of the loop that ran; below the 5 s ``ros2 launch`` gives a node between its
#: SIGINT and its SIGTERM
EXIT_WAIT_S = 4.0


def _worker_init():
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # the parent says when to stop
    from maglev_core.blas import one_blas_thread
    global _LIMITER
    _LIMITER = one_blas_thread(environ=True)


_LIMITER = None


def _table(params, cl, cth, gains, rate, delay):
    from maglev_core.analysis.beyond import past_boundary
    return past_boundary(params, cl, cth, gains, rate, delay)


class PastWorker:
    """Feeds the core's :attr:`past_wanted` to a worker process and its results back."""

    def __init__(self):
        self._pool = None
        self._job = None            # (key, AsyncResult)
        self._done = None           # the key of the last table set
        self.jobs = 0

    def poll(self, core) -> bool:
        """Take a finished table, and start the next one wanted; True when a table was set."""
        got = False
        if self._job is not None and self._job[1].ready():
            key, res = self._job
            self._job = None
            self._done = key
            try:
                got = core.set_past(key, res.get(0))
            except Exception as exc:          # a failure of the table is said, never fatal
                got = core.set_past(key, error=f"{type(exc).__name__}: {exc}")
        want = core.past_wanted
        if want is not None and self._job is None and want[0] != self._done:
            if self._pool is None:
                self._pool = mp.get_context("spawn").Pool(1, initializer=_worker_init)
            self._job = (want[0], self._pool.apply_async(_table, want[1]))
            self.jobs += 1
        return got

    @property
    def busy(self) -> bool:
        return self._job is not None

    def finish(self, core, timeout: float = EXIT_WAIT_S):
        """At exit: wait (bounded) for the table being computed, and set it."""
        if self._job is None:
            return
        self._job[1].wait(timeout)
        if self._job[1].ready():
            self.poll(core)
        else:
            core.state.past_status = f"computing (cut short at exit after {timeout:g} s)"

    def close(self):
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None

