"""Long runs in bounded memory: the closed loop over generated chunks.

:func:`run_long` is defined with the other front ends of the driver in
:mod:`nnbc.sim.simulate` (re-exported here); :func:`experiment_reference` turns a
scenario experiment into a chunk-wise reference function.

:func:`~nnbc.sim.simulate.simulate` takes the whole reference (and makes the per-sample edge,
noise and hold arrays) up front: 36 million samples (one simulated hour at 10 kHz) are
about 1.4 GB of inputs alone.  :func:`run_long` instead generates the reference and the
noise chunk by chunk, runs the same compiled kernel (:func:`nnbc.kernels.loop.closed_loop`) on each
chunk with the states carried over, and keeps only every ``decim``-th logged sample and
the running metric sums.  Memory is then ``O(chunk + n / decim)``: with the defaults
(``chunk = 2**16``, ``decim = 1000``) a one-hour run needs a few megabytes on top of the
interpreter and the compiled code.

The numbers are those of ``simulate(..., decim=decim)`` bit for bit (same kernel, same
noise stream: numpy's generator gives the same normals in chunks as in one call); the
integral metrics are exact, the step metrics are taken on the decimated log.
"""

from __future__ import annotations

from nnbc.sim.simulate import run_long

__all__ = ["experiment_reference", "run_long"]


def experiment_reference(exp, ts: float, n: int | None = None):
    """``ref_fn(t)`` for a scenario experiment, usable chunk by chunk (a chirp without
    ``t1`` ends at the end of the run), and its number of samples."""
    from nnbc.scenario.references import make_reference

    n = int(round(exp.duration / ts)) if n is None else int(n)
    opts = dict(exp.options)
    if exp.kind == "chirp" and opts.get("t1", 0.0) <= 0:
        opts["t1"] = (n - 1) * ts
    return (lambda t: make_reference(t, exp.kind, opts, where=f"experiments.{exp.name}")), n
