"""Running independent simulations on local cores (processes).

Workers start by ``fork`` on Linux (they inherit the loaded modules and compiled kernels:
no start-up cost) and by ``spawn`` elsewhere (then every worker imports nnbc and loads
the kernels from numba's on-disk cache once); ``NNBC_START_METHOD`` overrides.  Results come
back in completion order with their task, so callers can keep a fixed order themselves.
``workers <= 1`` runs in this process (no pickling, no start-up cost).  A :class:`Pool`
can serve several batches, so a command pays the workers' start-up once.
"""

from __future__ import annotations

import itertools
import os
import signal

_STATE: dict = {}


def default_workers() -> int:
    """All local cores (these machines have 2)."""
    return max(1, os.cpu_count() or 1)


def start_method() -> str:
    import sys

    default = "fork" if sys.platform.startswith("linux") else "spawn"
    return os.environ.get("NNBC_START_METHOD", default)


def _init(initializer, initargs):
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's
    if initializer is not None:
        initializer(*initargs)


def set_state(**kw) -> None:
    """Worker-side shared objects (set by an initializer, read by task functions)."""
    _STATE.update(kw)


def get_state(key, default=None):
    return _STATE.get(key, default)


class Pool:
    """``workers`` processes, each initialised once with ``initializer(*initargs)``."""

    def __init__(self, workers: int = 1, initializer=None, initargs=()):
        self.workers = max(1, int(workers))
        self._ex = None
        if self.workers == 1:
            if initializer is not None:
                initializer(*initargs)
            return
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self._ex = ProcessPoolExecutor(max_workers=self.workers,
                                       mp_context=mp.get_context(start_method()),
                                       initializer=_init, initargs=(initializer, initargs))

    def imap(self, func, tasks):
        """Yield ``(task, func(task))`` for every task, in completion order."""
        if self._ex is None:
            for t in tasks:
                yield t, func(t)
            return
        from concurrent.futures import FIRST_COMPLETED, wait

        ok = False
        pending = {}
        try:
            it = iter(tasks)
            # a bounded number of tasks in flight: little memory, quick interrupt
            for t in itertools.islice(it, 4 * self.workers):
                pending[self._ex.submit(func, t)] = t
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    t = pending.pop(f)
                    yield t, f.result()
                    for nt in itertools.islice(it, 1):
                        pending[self._ex.submit(func, nt)] = nt
            ok = True
        finally:
            if not ok:
                self.terminate()

    def terminate(self):
        """Drop the queue and stop the workers now (interrupt, failure)."""
        if self._ex is None:
            return
        procs = list((getattr(self._ex, "_processes", None) or {}).values())
        self._ex.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:  # gone before the caller cleans up what they were writing
            proc.join(timeout=5.0)
        self._ex = None

    def close(self):
        if self._ex is not None:
            self._ex.shutdown(wait=True)
            self._ex = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.terminate()


def call(job):
    """Run a deferred call ``(function, args, kwargs)`` (a picklable task for
    :meth:`Pool.imap`: figures, studies); ``function`` is a module-level function (pickled
    by reference: its module is imported in the worker like any import)."""
    func, args, kwargs = job
    if not callable(func):
        raise TypeError(f"parallel.call: expected a function, got {func!r}")
    return func(*args, **kwargs)


def run_jobs(jobs, pool: Pool | None = None) -> list:
    """Results of the deferred calls ``jobs``, in their order, on ``pool`` (default:
    this process)."""
    indexed = list(enumerate(jobs))
    pairs = (pool or Pool(1)).imap(_indexed_call, indexed)
    out = dict((i, r) for (i, _), r in pairs)
    return [out[i] for i in range(len(indexed))]


def _indexed_call(item):
    return call(item[1])


def imap(func, tasks, workers: int = 1, initializer=None, initargs=()):
    """Yield ``(task, func(task))`` for every task, using a pool of ``workers`` processes."""
    with Pool(workers, initializer, initargs) as pool:
        yield from pool.imap(func, tasks)
