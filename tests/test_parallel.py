"""nnbc.parallel's Pool.submit / defer / wait (module docstring): in this process the work
runs in the order it is asked for (a submitted task at its first ``result()``, deferred
ones at ``wait()``); on real workers a deferred task's error is raised by ``wait()`` and by
``close()`` (the ``with`` block's end), which also stops the workers.

The checks do not use the pool's bookkeeping: what ran is read from a log the tasks write
themselves (a list in this process, files from the workers), the live worker processes
from ``multiprocessing.active_children()``.
"""

from __future__ import annotations

import multiprocessing
from pathlib import Path

import pytest

from nnbc import parallel

LOG: list = []


def _logged(label):
    LOG.append(label)
    return label * 2


def _touch(path):
    Path(path).write_text(Path(path).name)
    return str(path)


def _fail(msg):
    raise ValueError(msg)


def _square(x):
    return x * x


@pytest.fixture(autouse=True)
def _clear_log():
    LOG.clear()
    yield
    LOG.clear()


def test_in_process_order_is_the_order_of_the_calls():
    pool = parallel.Pool(1)
    p_a = pool.submit(_logged, "a")
    pool.defer(_logged, "b")
    p_c = pool.submit(_logged, "c")
    pool.defer(_logged, "d")
    assert LOG == []                       # queued, nothing run yet
    assert p_c.result() == "cc"
    assert LOG == ["c"]                    # a submitted task runs when asked for
    assert p_a.result() == "aa"
    assert p_a.result() == "aa"            # and once
    assert LOG == ["c", "a"]
    pool.wait()
    assert LOG == ["c", "a", "b", "d"]     # the deferred ones at wait, in their order
    pool.wait()
    assert LOG == ["c", "a", "b", "d"]     # each once
    pool.close()


def test_in_process_run_jobs_without_waiting_defers_to_wait():
    pool = parallel.Pool(1)
    jobs = [(_logged, (x,), {}) for x in "xyz"]
    assert parallel.run_jobs(jobs, pool, wait=False) is None
    assert LOG == []
    pool.wait()
    assert LOG == ["x", "y", "z"]
    # waited for: the same calls give their results in order
    assert parallel.run_jobs(jobs, pool) == ["xx", "yy", "zz"]


def test_in_process_deferred_error_is_raised_by_close_and_terminate_drops_the_queue():
    pool = parallel.Pool(1)
    pool.defer(_logged, "a")
    pool.defer(_fail, "in process")
    pool.defer(_logged, "never")
    with pytest.raises(ValueError, match="in process"):
        pool.close()
    assert LOG == ["a"]                    # stopped at the error, the rest dropped
    pool.wait()
    assert LOG == ["a"]
    LOG.clear()
    pool = parallel.Pool(1)
    pool.defer(_logged, "dropped")
    pool.terminate()
    pool.wait()
    assert LOG == []


def test_two_workers_submit_and_a_deferred_error(tmp_path):
    pool = parallel.Pool(2)
    try:
        assert len(multiprocessing.active_children()) >= 2
        pending = [pool.submit(_square, x) for x in range(7)]
        files = [tmp_path / f"f{i}" for i in range(5)]
        for f in files[:3]:
            pool.defer(_touch, f)
        pool.defer(_fail, "figure 3 failed")
        pool.defer(_fail, "figure 4 failed")     # a later error: not the one raised
        pool.defer(_touch, files[3])
        assert [p.result() for p in pending] == [x * x for x in range(7)]
        with pytest.raises(ValueError, match="^figure 3 failed$"):
            pool.wait()
        # every deferred task queued before the error ran in a worker
        assert [f.read_text() for f in files[:3]] == ["f0", "f1", "f2"]
    finally:
        pool.terminate()
    assert multiprocessing.active_children() == []


def test_two_workers_close_raises_a_deferred_error_and_stops_the_workers(tmp_path):
    done = tmp_path / "done"
    with pytest.raises(ValueError, match="^drawn wrong$"):
        with parallel.Pool(2) as pool:
            assert len(multiprocessing.active_children()) >= 2
            pool.defer(_touch, done)
            pool.defer(_fail, "drawn wrong")
    assert done.read_text() == "done"
    assert multiprocessing.active_children() == []


def test_two_workers_without_errors_close_waits_for_the_deferred_tasks(tmp_path):
    files = [tmp_path / f"g{i}" for i in range(6)]
    with parallel.Pool(2) as pool:
        assert parallel.run_jobs([(_touch, (f,), {}) for f in files], pool,
                                 wait=False) is None
    assert [f.read_text() for f in files] == [f.name for f in files]
    assert multiprocessing.active_children() == []
