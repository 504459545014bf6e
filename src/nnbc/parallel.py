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
    """The multiprocessing start method: ``NNBC_START_METHOD``, else fork on Linux and spawn
    elsewhere."""
    import sys

    default = "fork" if sys.platform.startswith("linux") else "spawn"
    return os.environ.get("NNBC_START_METHOD", default)


#: The signals a command handles as an interrupt (nnbc.cli.interrupt): blocked while the
#: workers start, then ignored by them (the parent stops them) but for SIGTERM, which
#: ends a worker at once (:meth:`Pool.terminate` sends it).
_STOPS = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP"))
               if s is not None)
#: Seconds between two looks of a worker's watchdog at its parent.
WATCHDOG_SECONDS = 0.5
_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent: int) -> None:
    """End this worker when its parent ends, however it ends (SIGKILL included): the
    Linux parent-death signal (``prctl(PR_SET_PDEATHSIG, SIGKILL)``) and, everywhere, a
    watchdog thread that sees the parent gone (``os.getppid()`` changes)."""
    import sys
    import threading

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no libc prctl
            pass
    if os.getppid() != parent:  # the parent died before the prctl above
        os._exit(1)

    def watch():
        import time

        while True:
            time.sleep(WATCHDOG_SECONDS)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="nnbc-parent-watchdog", daemon=True).start()


def _init(initializer, initargs, parent=None):
    for s in _STOPS:  # the parent's: it stops the workers (and SIGTERM ends one now)
        signal.signal(s, signal.SIG_DFL if s == getattr(signal, "SIGTERM", None)
                      else signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOPS)  # blocked by Pool at the fork
    if parent is not None:
        _die_with_parent(parent)
    if initializer is not None:
        initializer(*initargs)


def _noop():
    return None


def set_state(**kw) -> None:
    """Worker-side shared objects (set by an initializer, read by task functions)."""
    _STATE.update(kw)


def get_state(key, default=None):
    """A value a worker's initialiser stored under ``key`` (``default`` when absent)."""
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

        # The workers start with the interrupt signals blocked (a Ctrl-C during the fork
        # would otherwise reach a child still running the parent's Python handler and
        # print its traceback); each unblocks them in _init once it ignores them.
        masked = hasattr(signal, "pthread_sigmask")
        if masked:
            signal.pthread_sigmask(signal.SIG_BLOCK, _STOPS)
        try:
            self._ex = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=mp.get_context(start_method()),
                initializer=_init, initargs=(initializer, initargs, os.getpid()))
            for _ in range(self.workers):  # starts the workers now, under the mask (a
                self._ex.submit(_noop)     # fork starts all at once, a spawn one per task)
        except BaseException:
            self.terminate()
            raise
        finally:
            if masked:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOPS)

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
        ex, self._ex = self._ex, None
        ex.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:  # gone before the caller cleans up what they were writing
            proc.join(timeout=5.0)
            if proc.is_alive():  # pragma: no cover - a worker stuck in a system call
                proc.kill()
                proc.join(timeout=1.0)

    def close(self):
        """Wait for the workers and shut them down."""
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
