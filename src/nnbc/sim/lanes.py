"""Many NN runs in lockstep: one compiled loop over ``B`` lanes (runs), SIMD across them.

Why: a single NN trajectory is latency-bound, a chain of short dependent steps per
sample (20 + 24 hidden units, a dot product, the other network, the updates, the
plant); the CPU's vector units stay mostly idle (docs/performance.md).  Runs that differ
only in their seed (random initial weights, noise), and possibly in their reference and
true zone edges, share everything else, so ``B`` of them can advance together: every
per-sample operation becomes a loop over the lanes, which LLVM vectorises without
reductions across lanes.  :func:`simulate_lanes` runs the seeds of one run,
:func:`simulate_sets` several references / zone conditions at once (the scenario runner
puts a compensator's conditions in one call).

Bit for bit: every lane performs exactly the floating-point operations of
:func:`kernel.closed_loop` with :func:`nn.nn_step`, in the same order (the dot products
keep ``nn._dot``'s four partial sums), so each lane's result equals the single run of its
seed (tests/sim/test_lanes.py checks every field).

A lane that faults (diverged weights, non-finite command) is frozen: its states at the
fault are stored (the same states the single run returns) and its working copy is reset
to zeros, so it computes harmless numbers until the call ends; it never restarts.

How the loops are written so that they vectorise: every per-lane state component is its
own array (LLVM does not vectorise a loop that writes one row of a 2-D array and reads
another at a run-time offset), each inner loop touches few arrays (each pair needs a
run-time overlap check), and each dot product is accumulated in the pass that produces
its operands.

Only the NN compensators with the fast tanh whose initial weights keep the hidden layers
in the rational branch (``fasttanh.tanh_small``; always so with the default ranges), on
the paper's plant structure (continuous dead zone, order-4 linear block, quadratic
output), run in lanes: anything else, and groups of fewer than :data:`MIN_LANES` runs,
run one by one with :func:`simulate.simulate` (same results, no speed-up).
"""

from __future__ import annotations

import numpy as np

from nnbc.kernels.codes import Fault, InputNL, Kind, OutputNL
from nnbc.kernels.lanes import closed_loop_lanes
from nnbc.kernels.nn import HDR, NP, S_STARTED
from nnbc.kernels.records import Inputs, Logs, LoopState
from nnbc.sim.loop import writable

#: Fewer runs than this go one by one: the lane loops' per-sample overhead (~1 us) makes
#: lanes slower than the single-run kernel below about a dozen lanes (docs/performance.md).
MIN_LANES = 12


def lanes_supported(loop) -> bool:
    """Whether a :class:`simulate.Loop` can run in lanes: an NN compensator with the fast
    tanh whose initial weights keep every pre-activation in the rational branch
    (``nn.NP.small``: the default ranges always do), on the paper's plant structure.
    (The lanes kernel has only that tanh: vectorising the general one across lanes cost
    ~9 s of compilation; the rare other runs go through the single-run kernel, with the
    same results.)"""
    pk = loop.pk
    return (loop.comp.kind == Kind.NN and loop.cp[NP.tanh] == 0.0 and loop.cp[NP.small] != 0.0
            and loop.z.shape[0] == 4 and pk.num.shape[0] == 5 and pk.den.shape[0] == 5
            and pk.in_kind == InputNL.DEADZONE and pk.out_kind == OutputNL.POLY
            and pk.out_par.shape[0] == 3)


class Lanes:
    """``B`` :class:`simulate.Loop` objects advanced together by :func:`closed_loop_lanes`.

    The loops must share the plant, the lead, the compensator's options (all but the
    random weights), the command limits, ``n``, ``decim`` and their progress (all fresh,
    or all advanced alike).  Each loop's logs become rows of the lanes' lane-major logs
    (views: nothing is copied back); :meth:`advance` runs a chunk for every lane and
    :meth:`finish` writes the states, metric sums and faults back into the loops (then
    ``loop.result(...)`` as usual)."""

    def __init__(self, loops, cols=None):
        if not loops:
            raise ValueError("lanes: need at least one run")
        self.col = (np.zeros(len(loops), dtype=np.int64) if cols is None
                    else np.asarray(cols, dtype=np.int64))
        if self.col.shape != (len(loops),) or np.any(self.col < 0):
            raise ValueError("lanes: cols needs one non-negative column per run")
        l0 = loops[0]
        for lp in loops:
            if not lanes_supported(lp):
                raise ValueError("lanes: only NN compensators (fast tanh, small initial "
                                 "weights) on the paper's plant structure")
        t0 = int(l0.cp[NP.n1]) + int(l0.cp[NP.n2])
        for lp in loops:
            if (lp.n, lp.decim, lp.lo, lp.hi, lp.lb0, lp.lb1, lp.la1) != (
                    l0.n, l0.decim, l0.lo, l0.hi, l0.lb0, l0.lb1, l0.la1):
                raise ValueError("lanes: the runs differ in length, logging, limits or lead")
            if lp.cp.shape != l0.cp.shape or lp.cs.shape != l0.cs.shape:
                raise ValueError("lanes: the runs differ in network size")
            if not np.array_equal(l0.cp[:HDR], lp.cp[:HDR]):
                raise ValueError("lanes: the runs differ in compensator options")
            for name in ("num", "den", "out_par"):
                if not np.array_equal(getattr(lp.pk, name), getattr(l0.pk, name)):
                    raise ValueError("lanes: the runs differ in the plant")
            if lp.cs[t0 + S_STARTED] != l0.cs[t0 + S_STARTED] or lp.fault:
                raise ValueError("lanes: the runs must start alike (fresh or equally advanced)")
        self.loops = list(loops)
        nb = len(loops)
        self.started = bool(l0.cs[t0 + S_STARTED] != 0.0)

        def st(f):
            return np.ascontiguousarray(np.stack([f(lp) for lp in loops], axis=-1))

        self.cp = st(lambda lp: lp.cp)
        self.cs = st(lambda lp: lp.cs)
        self.z = st(lambda lp: lp.z)
        self.lz = st(lambda lp: lp.lz[0])
        self.hs = st(lambda lp: lp.hs)
        self.acc = st(lambda lp: lp.acc)
        self.fault = np.zeros(nb, dtype=np.int64)
        self.kstop = np.zeros(nb, dtype=np.int64)
        m = l0.log_y.shape[0]
        self.log_y, self.log_r, self.log_u = (np.empty((nb, m)) for _ in range(3))
        self.log_d = np.empty((nb, m, 2))
        for i, lp in enumerate(loops):
            lp.log_y, lp.log_r, lp.log_u = self.log_y[i], self.log_r[i], self.log_u[i]
            lp.log_d = self.log_d[i]

    def advance(self, k0: int, ref, a, b, noise, hold, quant: float = 0.0,
                hysteresis: float = 0.0) -> bool:
        """Run samples ``k0 .. k0 + len(ref)`` (``k0`` a multiple of ``decim``) for every
        lane.  ``ref, a, b``: (len,) shared, or (len, R), lane ``i`` reading column
        ``cols[i]``; ``noise``: (len, B), or (0, B) for none.  False once every lane has
        stopped."""
        ref, a, b = (writable(np.ascontiguousarray(x[:, None] if x.ndim == 1 else x,
                                                   dtype=np.float64)) for x in (ref, a, b))
        noise, hold = writable(noise), writable(hold)
        if ref.shape[1] <= self.col.max():
            raise ValueError("lanes: a lane's column is beyond the inputs given")
        l0 = self.loops[0]
        before = self.fault.copy()
        self.started = closed_loop_lanes(
            Inputs(ref, a, b, noise, hold), self.col, l0.plant_arrays,
            l0.settings(quant, hysteresis), self.cp, l0.nn,
            LoopState(self.z, self.lz, self.hs, self.cs, self.acc), self.started,
            k0 // l0.decim, Logs(self.log_y, self.log_r, self.log_u, self.log_d),
            self.fault, self.kstop)
        for i, lp in enumerate(self.loops):
            if before[i] == Fault.NONE:
                lp.k_done = k0 + int(self.kstop[i])
                if self.fault[i] != Fault.NONE:
                    lp.fault, lp.k_stop = int(self.fault[i]), k0 + int(self.kstop[i])
        return bool(np.any(self.fault == Fault.NONE))

    def finish(self):
        """Write every lane's states and metric sums back into its loop; returns the
        loops."""
        for i, lp in enumerate(self.loops):
            lp.cs[:] = self.cs[:, i]
            lp.z[:] = self.z[:, i]
            lp.lz[0] = self.lz[i]
            lp.hs[:] = self.hs[:, i]
            lp.acc[:] = self.acc[:, i]
        return self.loops
