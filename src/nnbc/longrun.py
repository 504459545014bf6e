"""Long runs in bounded memory: the closed loop over generated chunks.

:func:`simulate.simulate` takes the whole reference (and makes the per-sample edge,
noise and hold arrays) up front: 36 million samples (one simulated hour at 10 kHz) are
about 1.4 GB of inputs alone.  :func:`run_long` instead generates the reference and the
noise chunk by chunk, runs the same compiled kernel (:func:`kernel.closed_loop`) on each
chunk with the states carried over, and keeps only every ``decim``-th logged sample and
the running metric sums.  Memory is then ``O(chunk + n / decim)``: with the defaults
(``chunk = 2**18``, ``decim = 1000``) a one-hour run needs a few megabytes on top of the
interpreter and the compiled code.

The numbers are those of ``simulate(..., decim=decim)`` bit for bit (same kernel, same
noise stream: numpy's generator gives the same normals in chunks as in one call); the
integral metrics are exact, the step metrics are taken on the decimated log.
"""

from __future__ import annotations

import numpy as np

from .compensators import FAULT_NAMES, ConstantBias, Context
from .kernel import closed_loop, new_accumulator, new_sensor_state
from .metrics import compute_metrics
from .results import SimResult
from .simulate import rngs


def experiment_reference(exp, ts: float, n: int | None = None):
    """``ref_fn(t)`` for a scenario experiment, usable chunk by chunk (a chirp without
    ``t1`` ends at the end of the run), and its number of samples."""
    from .signals import make_reference

    n = int(round(exp.duration / ts)) if n is None else int(n)
    opts = dict(exp.options)
    if exp.kind == "chirp" and opts.get("t1", 0.0) <= 0:
        opts["t1"] = (n - 1) * ts
    return (lambda t: make_reference(t, exp.kind, opts, where=f"experiments.{exp.name}")), n


def run_long(plant, lead, compensator, ref_fn, n: int, *, model=None, noise_std=0.0,
             edges=None, u_limits=None, seed: int = 0, decim: int = 1000,
             chunk: int = 1 << 18, meta: dict | None = None) -> SimResult:
    """Run ``n`` samples of the loop with the reference ``ref_fn(t)`` (called on chunks
    of the time grid ``k * ts``).  ``edges`` are constant ``(a, b)`` (default: the
    plant's).  Returns a :class:`SimResult` with the decimated logs and the metrics."""
    compensator = compensator if compensator is not None else ConstantBias()
    model = model if model is not None else plant
    n = int(n)
    if n < 2:
        raise ValueError("run_long: need at least two samples")
    if not (isinstance(decim, (int, np.integer)) and decim >= 1):
        raise ValueError(f"simulation.decimate: must be a positive integer, got {decim}")
    chunk = max(decim, (int(chunk) // decim) * decim)  # a multiple of decim
    if not (np.isfinite(noise_std) and noise_std >= 0):
        raise ValueError(f"plant.noise_std: must be >= 0, got {noise_std}")
    pk = plant.pack()
    if pk.num[0] != 0.0:
        raise ValueError("plant.num: the closed loop needs at least one sample of delay")
    a_val, b_val = plant.edges if edges is None else (float(edges[0]), float(edges[1]))
    if plant.has_deadzone and not a_val < b_val:
        raise ValueError("plant: dead-zone edges need a < b")
    lo, hi = (-np.inf, np.inf) if u_limits is None else (float(u_limits[0]),
                                                          float(u_limits[1]))
    rng_comp, rng_noise = rngs(seed)
    ctx = Context(plant=model, lead=lead, ts=plant.ts)
    cp, cs = compensator.pack(ctx, rng_comp)
    cp = np.ascontiguousarray(cp, dtype=np.float64)
    cs = np.ascontiguousarray(cs, dtype=np.float64)
    (lb0, lb1), (_, la1) = lead.discrete(plant.ts)
    z = plant.initial_state()
    lz = np.zeros(1)
    hs = new_sensor_state()
    acc = new_accumulator()
    m = (n + decim - 1) // decim
    log_y, log_r, log_u = np.empty(m), np.empty(m), np.empty(m)
    log_d = np.empty((m, 2))
    ref_log = np.empty(m)
    # chunk-sized work arrays, reused
    a = np.full(chunk, a_val)
    b = np.full(chunk, b_val)
    zeros = np.zeros(chunk)
    hold = np.zeros(chunk, dtype=np.bool_)
    fault, k_stop = 0, n
    for k0 in range(0, n, chunk):
        k1 = min(n, k0 + chunk)
        L = k1 - k0
        t = np.arange(k0, k1) * plant.ts
        ref = np.ascontiguousarray(ref_fn(t), dtype=np.float64)
        if ref.shape != (L,) or not np.all(np.isfinite(ref)):
            raise ValueError(f"reference: expected {L} finite values for the chunk at "
                             f"t = {k0 * plant.ts:.6g} s")
        noise = rng_noise.standard_normal(L) * noise_std if noise_std > 0 else zeros[:L]
        j0, j1 = k0 // decim, (k1 + decim - 1) // decim
        ref_log[j0:j1] = ref[::decim]
        fault, k = closed_loop(ref, a[:L], b[:L], noise, hold[:L], 0.0, 0.0, hs,
                               pk.in_kind, pk.in_par, pk.num, pk.den, pk.out_kind,
                               pk.out_par, z, lb0, lb1, la1, lz, compensator.kind, cp, cs,
                               lo, hi, decim, log_y[j0:j1], log_r[j0:j1], log_u[j0:j1],
                               log_d[j0:j1], acc)
        if fault:
            k_stop = k0 + k
            break
    mlog = (k_stop + decim - 1) // decim
    tl = np.arange(mlog) * (plant.ts * decim)
    res = SimResult(t=tl, ref=ref_log[:mlog], y=log_y[:mlog], r=log_r[:mlog],
                    u=log_u[:mlog], diag=log_d[:mlog], meta=dict(meta or {}),
                    diag_names=("compensation", (compensator.diag_names or ("aux",))[0]))
    res.meta.setdefault("compensator", compensator.name)
    res.meta.setdefault("seed", int(seed))
    res.meta.setdefault("samples", int(n))
    res.fault = int(fault)
    if fault:
        res.fault_time = float(k_stop * plant.ts)
        res.cause = FAULT_NAMES.get(int(fault), f"fault {fault}")
    if acc[6] > 0:
        res.metrics, res.plateaus = compute_metrics(tl, res.ref, res.y, acc, plant.ts)
    res.final_state = {"plant": z, "lead": lz, "compensator": cs, "sensor": hs}
    return res
