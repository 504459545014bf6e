"""Long runs in bounded memory: the closed loop over generated chunks.

:func:`simulate.simulate` takes the whole reference (and makes the per-sample edge,
noise and hold arrays) up front: 36 million samples (one simulated hour at 10 kHz) are
about 1.4 GB of inputs alone.  :func:`run_long` instead generates the reference and the
noise chunk by chunk, runs the same compiled kernel (:func:`kernel.closed_loop`) on each
chunk with the states carried over, and keeps only every ``decim``-th logged sample and
the running metric sums.  Memory is then ``O(chunk + n / decim)``: with the defaults
(``chunk = 2**16``, ``decim = 1000``) a one-hour run needs a few megabytes on top of the
interpreter and the compiled code.

The numbers are those of ``simulate(..., decim=decim)`` bit for bit (same kernel, same
noise stream: numpy's generator gives the same normals in chunks as in one call); the
integral metrics are exact, the step metrics are taken on the decimated log.
"""

from __future__ import annotations

import numpy as np

from nnbc.sim.results import SimResult
from nnbc.sim.simulate import Loop


def experiment_reference(exp, ts: float, n: int | None = None):
    """``ref_fn(t)`` for a scenario experiment, usable chunk by chunk (a chirp without
    ``t1`` ends at the end of the run), and its number of samples."""
    from nnbc.sim.signals import make_reference

    n = int(round(exp.duration / ts)) if n is None else int(n)
    opts = dict(exp.options)
    if exp.kind == "chirp" and opts.get("t1", 0.0) <= 0:
        opts["t1"] = (n - 1) * ts
    return (lambda t: make_reference(t, exp.kind, opts, where=f"experiments.{exp.name}")), n


def run_long(plant, lead, compensator, ref_fn, n: int, *, model=None, noise_std=0.0,
             edges=None, u_limits=None, seed: int = 0, decim: int = 1000,
             chunk: int = 1 << 16, meta: dict | None = None) -> SimResult:
    """Run ``n`` samples of the loop with the reference ``ref_fn(t)`` (called on chunks
    of the time grid ``k * ts``).  ``edges`` are constant ``(a, b)`` (default: the
    plant's).  Returns a :class:`SimResult` with the decimated logs and the metrics."""
    n = int(n)
    if n < 2:
        raise ValueError("run_long: need at least two samples")
    if not (isinstance(decim, (int, np.integer)) and decim >= 1):
        raise ValueError(f"simulation.decimate: must be a positive integer, got {decim}")
    chunk = max(decim, (int(chunk) // decim) * decim)  # a multiple of decim
    if not (np.isfinite(noise_std) and noise_std >= 0):
        raise ValueError(f"plant.noise_std: must be >= 0, got {noise_std}")
    a_val, b_val = plant.edges if edges is None else (float(edges[0]), float(edges[1]))
    if plant.has_deadzone and not a_val < b_val:
        raise ValueError("plant: dead-zone edges need a < b")
    loop = Loop(plant, lead, compensator, n, model=model, seed=seed, decim=decim,
                u_limits=u_limits)
    ref_log = np.empty((n + decim - 1) // decim)
    # chunk-sized work arrays, reused
    a = np.full(chunk, a_val)
    b = np.full(chunk, b_val)
    zeros = np.zeros(chunk)
    hold = np.zeros(chunk, dtype=np.bool_)
    for k0 in range(0, n, chunk):
        k1 = min(n, k0 + chunk)
        L = k1 - k0
        t = np.arange(k0, k1) * plant.ts
        ref = np.ascontiguousarray(ref_fn(t), dtype=np.float64)
        if ref.shape != (L,) or not np.all(np.isfinite(ref)):
            raise ValueError(f"reference: expected {L} finite values for the chunk at "
                             f"t = {k0 * plant.ts:.6g} s")
        noise = loop.rng_noise.standard_normal(L) * noise_std if noise_std > 0 else zeros[:L]
        ref_log[k0 // decim:(k1 + decim - 1) // decim] = ref[::decim]
        if not loop.advance(k0, ref, a[:L], b[:L], noise, hold[:L]):
            break
    res = loop.result(ref_log, meta)
    res.meta.setdefault("samples", int(n))
    return res
