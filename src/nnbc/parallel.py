"""Running independent simulations on local cores (processes).

Workers start by ``fork`` on Linux (they inherit the loaded modules and compiled kernels:
no start-up cost) and by ``spawn`` elsewhere (then every worker imports nnbc and loads
the kernels from numba's on-disk cache once); ``NNBC_START_METHOD`` overrides.  Results come
back in completion order with their task, so callers can keep a fixed order themselves.
``workers <= 1`` runs in this process (no pickling, no start-up cost).  A :class:`Pool`
can serve several batches, so a command pays the workers' start-up once.

Work that does not have to wait for other work can be handed over early, so that both
cores stay busy across a command's phases: :meth:`Pool.submit` queues a task now and
returns a :class:`Pending` (its result when asked for); :meth:`Pool.defer` (and
``run_jobs(..., wait=False)``) queues a task whose result nobody reads (a figure written
to a file), awaited by :meth:`Pool.wait` or when the pool closes, which raises the first
error of such a task.  Tasks start in the order they were queued (the longest first is
the caller's choice); in this process (``workers <= 1``) a pending task runs when its
result is asked for, deferred ones at :meth:`Pool.wait`, so the order of the work is the
order of the calls.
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


class Pending:
    """A task queued by :meth:`Pool.submit`: :meth:`result` waits for it (and raises its
    error).  In this process (a one-worker pool) the task runs at the first
    :meth:`result`."""

    def __init__(self, future=None, func=None, task=None):
        self._future = future
        self._call = (func, task)
        self._done = False
        self._value = None

    def result(self):
        """The task's value (waits for it); raises the task's error."""
        if self._future is not None:
            return self._future.result()
        if not self._done:
            func, task = self._call
            self._value = func(task)
            self._done = True
            self._call = None
        return self._value


class Pool:
    """``workers`` processes, each initialised once with ``initializer(*initargs)``."""

    def __init__(self, workers: int = 1, initializer=None, initargs=()):
        self.workers = max(1, int(workers))
        self._ex = None
        self._deferred: list[Pending] = []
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

    def submit(self, func, task) -> Pending:
        """Queue ``func(task)`` now (behind the tasks queued before it) and return its
        :class:`Pending`."""
        if self._ex is None:
            return Pending(func=func, task=task)
        return Pending(future=self._ex.submit(func, task))

    def defer(self, func, task) -> None:
        """Queue ``func(task)``, a task whose result is not needed (it writes a file):
        :meth:`wait` (or :meth:`close`) waits for it and raises its error."""
        self._deferred.append(self.submit(func, task))

    def wait(self) -> None:
        """Wait for every deferred task (in this process: run them now); raises the
        first error among them."""
        while self._deferred:
            self._deferred.pop(0).result()

    def terminate(self):
        """Drop the queue and stop the workers now (interrupt, failure)."""
        self._deferred = []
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
        """Wait for the deferred tasks (raising the first error among them), then stop the
        workers."""
        try:
            self.wait()
        except BaseException:
            self.terminate()
            raise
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


def run_jobs(jobs, pool: Pool | None = None, wait: bool = True) -> list | None:
    """Results of the deferred calls ``jobs``, in their order, on ``pool`` (default:
    this process).  ``wait=False`` (with a pool): queue them with :meth:`Pool.defer`
    and return None at once (calls whose results are not needed: figures)."""
    if not wait and pool is not None:
        for job in jobs:
            pool.defer(call, job)
        return None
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
