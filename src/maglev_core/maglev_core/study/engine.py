"""Execution engines for design studies: serial, local worker processes, a Dask cluster.

A study is a list of independent *chunks* (pure functions of their arguments). An
engine runs them and hands back each chunk's result as it finishes, so the caller
can write partial results and show progress; results do not depend on the engine
(every random number is keyed by sample index, never by chunk or worker).

* :class:`SerialEngine` runs in this process.
* :class:`LocalEngine` (the default) uses ``concurrent.futures.ProcessPoolExecutor``
  with one worker per core.
* :class:`DaskEngine` submits to an existing ``dask.distributed`` scheduler
  (``--scheduler ADDRESS`` or ``DASK_SCHEDULER_ADDRESS``); needs the ``dask`` extra.

Every worker runs its BLAS with one thread (``threadpoolctl`` when installed, and the
``OMP/OPENBLAS/MKL_NUM_THREADS`` variables for the process pool), so that N workers
use N cores and not N x cores.
"""
from __future__ import annotations

import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from maglev_core.blas import THREAD_VARS, one_blas_thread
from maglev_core.errors import MissingExtra  # noqa: F401 (raised here; importable from here)




def require(module: str, extra: str):
    """Import ``module`` or raise :class:`MissingExtra` naming the pip extra that brings it."""
    import importlib
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtra(
            f"{module} is not installed: pip install 'maglev_core[{extra}]' "
            f"(or pip install {module})") from None


def _one_thread():
    return one_blas_thread(environ=True)


def _worker_init():
    global _LIMITER
    _LIMITER = _one_thread()


_LIMITER = None


def _run_limited(func, args):
    """Run one chunk with a single BLAS thread (Dask workers: set per task)."""
    with one_blas_thread():
        return func(*args)


class Engine:
    """Runs chunks; :meth:`run` yields ``(index, result)`` in completion order."""

    name = "engine"
    workers = 1

    def run(self, func, chunks, progress=None):
        raise NotImplementedError

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def describe(self) -> str:
        return f"{self.name} ({self.workers} worker{'s' if self.workers != 1 else ''})"


class SerialEngine(Engine):
    """Every chunk in this process, in order."""

    name = "serial"

    def run(self, func, chunks, progress=None):
        for i, args in chunks:
            yield i, func(*args)


class LocalEngine(Engine):
    """Worker processes on this machine (``ProcessPoolExecutor``), one BLAS thread each.

    Parameters
    ----------
    workers : number of processes (default: the cores this process may use)
    """

    name = "local"

    def __init__(self, workers: int | None = None):
        if workers is None:
            try:
                workers = len(os.sched_getaffinity(0))
            except AttributeError:
                workers = os.cpu_count() or 1
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.workers = int(workers)
        self._pool = None

    def _executor(self):
        if self._pool is None:
            import multiprocessing as mp
            # forkserver/spawn: safe with threads in the parent; the pool is reused across runs
            method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
            env_backup = {v: os.environ.get(v) for v in THREAD_VARS}
            for v in THREAD_VARS:      # the workers inherit these at start
                os.environ[v] = "1"
            try:
                self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context(method),
                                                 initializer=_worker_init)
            finally:
                for v, old in env_backup.items():
                    if old is None:
                        os.environ.pop(v, None)
                    else:
                        os.environ[v] = old
        return self._pool

    def run(self, func, chunks, progress=None):
        pool = self._executor()
        chunks = list(chunks)
        # keep at most 2 chunks per worker in flight: results stream back, memory stays small
        pending = {}
        it = iter(chunks)
        limit = 2 * self.workers

        def fill():
            for i, args in it:
                pending[pool.submit(func, *args)] = i
                if len(pending) >= limit:
                    return

        fill()
        try:
            while pending:
                done, _ = wait(list(pending), return_when=FIRST_COMPLETED)
                for fut in done:
                    i = pending.pop(fut)
                    yield i, fut.result()
                fill()
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskEngine(Engine):
    """An existing ``dask.distributed`` cluster (the scheduler's address, e.g. tcp://host:8786).

    The workers need ``maglev_core`` importable (``pip install maglev_core``); they are
    not started here.
    """

    name = "dask"

    def __init__(self, address: str, timeout: float = 30.0):
        distributed = require("distributed", "dask")
        self.address = address
        try:
            self.client = distributed.Client(address, timeout=timeout, set_as_default=False)
        except OSError as exc:
            raise OSError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        info = self.client.scheduler_info()
        self.workers = max(1, sum(w.get("nthreads", 1) for w in info.get("workers", {}).values()))

    def describe(self) -> str:
        return f"dask at {self.address} ({self.workers} worker threads)"

    def run(self, func, chunks, progress=None):
        from distributed import as_completed
        futs = {}
        for i, args in chunks:
            # pure=False: the key must not collapse equal chunks of different studies
            f = self.client.submit(_run_limited, func, args, pure=False,
                                   key=f"maglev-{func.__name__}-{i}-{time.time_ns()}")
            futs[f] = i
        try:
            for f in as_completed(list(futs), loop=self.client.loop):
                yield futs[f], f.result()
        except BaseException:
            self.client.cancel(list(futs))
            raise

    def close(self):
        self.client.close()


def make_engine(spec: str | None = None, scheduler: str | None = None, workers: int | None = None):
    """The engine for ``--engine`` / ``--scheduler``.

    Order: an explicit scheduler address (or ``DASK_SCHEDULER_ADDRESS`` when ``spec`` is
    None or ``dask``) gives :class:`DaskEngine`; ``serial`` gives :class:`SerialEngine`;
    otherwise :class:`LocalEngine` (all cores).
    """
    if spec not in (None, "local", "serial", "dask"):
        raise ValueError(f"engine must be serial, local or dask, got {spec!r}")
    addr = scheduler or (os.environ.get("DASK_SCHEDULER_ADDRESS") if spec in (None, "dask") else None)
    if spec == "dask" and not addr:
        raise ValueError("engine dask needs --scheduler ADDRESS or DASK_SCHEDULER_ADDRESS")
    if addr:
        return DaskEngine(addr)
    if spec == "serial" or workers == 1:
        return SerialEngine()
    return LocalEngine(workers)


def progress_bar(total: int, desc: str, enabled=None):
    """A tqdm bar on stderr (when stderr is a terminal, or ``enabled``), else a no-op."""
    if enabled is None:
        enabled = sys.stderr.isatty()
    if enabled:
        try:
            from tqdm import tqdm
        except ImportError:
            pass
        else:
            return tqdm(total=total, desc=desc, unit="pt", file=sys.stderr, dynamic_ncols=True)

    class _Null:
        def update(self, n=1):
            pass

        def close(self):
            pass
    return _Null()
