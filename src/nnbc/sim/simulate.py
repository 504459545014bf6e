"""Run one closed loop: validation and bookkeeping around the compiled kernel."""

from __future__ import annotations

import numpy as np

from nnbc.compensators.base import FAULT_NAMES, Compensator, Context
from nnbc.compensators.classical import ConstantBias
from nnbc.kernels.loop import closed_loop, new_accumulator, new_sensor_state
from nnbc.model.plant import HWModel
from nnbc.sim.metrics import compute_metrics, estimate_fields
from nnbc.sim.results import SimResult


def rngs(seed: int):
    """Independent generators for the compensator's initial weights and the sensor noise,
    both derived from one seed (same seed, same run, bit for bit)."""
    comp_ss, noise_ss = np.random.SeedSequence(int(seed)).spawn(2)
    return np.random.default_rng(comp_ss), np.random.default_rng(noise_ss)


def writable(x: np.ndarray) -> np.ndarray:
    """``x``, or a copy if it is read-only (``np.broadcast_to`` views, for example): numba
    compiles a separate specialisation of a kernel for read-only arrays, which for the
    closed loop costs ~7 s of compilation on a cold cache."""
    return x if x.flags.writeable else x.copy()


def _per_sample(v, n, name):
    arr = np.asarray(v, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected a scalar or {n} samples, got shape {arr.shape}")
    return np.ascontiguousarray(arr)


class Loop:
    """The state of one closed-loop run, advanced chunk by chunk by the compiled kernel.

    Every driver (:func:`simulate`, :func:`nnbc.longrun.run_long`,
    :func:`nnbc.robustness.simulate_streamed`) builds one, feeds it consecutive chunks of
    the per-sample inputs with :meth:`advance` and asks for the :meth:`result`; the
    compensator's weights come from the seed's first generator, :attr:`rng_noise` is the
    second (for the sensor noise).  ``model`` is the identified plant the compensator is
    built from (default: ``plant``)."""

    def __init__(self, plant: HWModel, lead, compensator: Compensator | None, n: int, *,
                 model=None, seed: int = 0, decim: int = 1, u_limits=None):
        self.plant = plant
        self.comp = compensator if compensator is not None else ConstantBias()
        self.seed = int(seed)
        self.decim = int(decim)
        self.n = int(n)
        self.pk = plant.pack()
        if self.pk.num[0] != 0.0:
            raise ValueError("plant.num: the closed loop needs at least one sample of delay "
                             "(num[0] = 0)")
        lo, hi = ((-np.inf, np.inf) if u_limits is None
                  else (float(u_limits[0]), float(u_limits[1])))
        if not lo < hi:
            raise ValueError(f"plant.u_limits: need lower < upper, got {u_limits}")
        self.lo, self.hi = lo, hi
        rng_comp, self.rng_noise = rngs(seed)
        ctx = Context(plant=model if model is not None else plant, lead=lead, ts=plant.ts)
        cp, cs = self.comp.pack(ctx, rng_comp)
        self.cp = np.ascontiguousarray(cp, dtype=np.float64)
        self.cs = np.ascontiguousarray(cs, dtype=np.float64)
        (self.lb0, self.lb1), (_, self.la1) = lead.discrete(plant.ts)
        self.z = plant.initial_state()
        self.lz = np.zeros(1)
        self.hs = new_sensor_state()
        self.acc = new_accumulator()
        m = (self.n + self.decim - 1) // self.decim
        self.log_y, self.log_r, self.log_u = np.empty(m), np.empty(m), np.empty(m)
        self.log_d = np.empty((m, 2))
        self.fault, self.k_stop = 0, self.n

    def advance(self, k0: int, ref, a, b, noise, hold, quant: float = 0.0,
                hysteresis: float = 0.0) -> bool:
        """Run samples ``k0 .. k0 + len(ref)`` (``k0`` a multiple of ``decim``); False
        once the run has stopped on a fault."""
        d = self.decim
        j0, j1 = k0 // d, (k0 + len(ref) + d - 1) // d
        pk = self.pk
        ref, a, b, noise, hold = (writable(x) for x in (ref, a, b, noise, hold))
        fault, k = closed_loop(ref, a, b, noise, hold, float(quant), float(hysteresis),
                               self.hs, pk.in_kind, pk.in_par, pk.num, pk.den, pk.out_kind,
                               pk.out_par, self.z, self.lb0, self.lb1, self.la1, self.lz,
                               self.comp.kind, self.cp, self.cs, self.lo, self.hi, d,
                               self.log_y[j0:j1], self.log_r[j0:j1], self.log_u[j0:j1],
                               self.log_d[j0:j1], self.acc)
        self.k_done = k0 + k
        if fault:
            self.fault, self.k_stop = int(fault), k0 + k
            return False
        return True

    def result(self, ref_log, meta: dict | None = None) -> SimResult:
        """The run so far as a :class:`SimResult` (``ref_log``: the reference at the logged
        samples), cut at the fault if there was one."""
        d, ts = self.decim, self.plant.ts
        mlog = (self.k_stop + d - 1) // d
        t = np.arange(mlog) * (ts * d)
        ref_log = np.asarray(ref_log)[:mlog]
        res = SimResult(t=t, ref=ref_log, y=self.log_y[:mlog], r=self.log_r[:mlog],
                        u=self.log_u[:mlog], diag=self.log_d[:mlog], meta=dict(meta or {}),
                        diag_names=("compensation", (self.comp.diag_names or ("aux",))[0]))
        res.meta.setdefault("compensator", self.comp.name)
        res.meta.setdefault("seed", self.seed)
        res.fault = self.fault
        if self.fault:
            res.fault_time = float(self.k_stop * ts)
            res.cause = FAULT_NAMES.get(self.fault, f"fault {self.fault}")
        if self.acc[6] > 0:
            res.metrics, res.plateaus = compute_metrics(t, ref_log, res.y, self.acc, ts)
            # the compensator's final zone estimates (issue 15), next to the metrics
            res.metrics.update(estimate_fields(self.comp, self.cp, self.cs))
        res.final_state = {"plant": self.z, "lead": self.lz, "compensator": self.cs,
                           "sensor": self.hs}
        return res


def prepare_inputs(plant: HWModel, ref, *, edges=None, noise_std: float = 0.0,
                   decim: int = 1, chunk: int = 0, extra_noise=None, hold=None,
                   quant: float = 0.0, hysteresis: float = 0.0):
    """Validate :func:`simulate`'s inputs; returns the per-sample arrays
    ``(ref, a, b, extra_noise or None, hold)``."""
    ref = np.ascontiguousarray(ref, dtype=np.float64)
    if ref.ndim != 1 or len(ref) < 2:
        raise ValueError("reference: expected a 1-D array of at least two samples")
    if not np.all(np.isfinite(ref)):
        k = int(np.flatnonzero(~np.isfinite(ref))[0])
        raise ValueError(f"reference: non-finite value at t = {k * plant.ts:.6g} s")
    n = len(ref)
    if not (isinstance(decim, (int, np.integer)) and decim >= 1):
        raise ValueError(f"simulation.decimate: must be a positive integer, got {decim}")
    if chunk and chunk % decim:
        raise ValueError("simulation.chunk: must be a multiple of decimate")
    if not (np.isfinite(noise_std) and noise_std >= 0):
        raise ValueError(f"plant.noise_std: must be >= 0, got {noise_std}")
    a0, b0 = plant.edges
    if edges is None:
        edges = (a0, b0)
    a = _per_sample(edges[0], n, "plant.a")
    b = _per_sample(edges[1], n, "plant.b")
    if plant.has_deadzone:
        bad = np.flatnonzero(~(np.isfinite(a) & np.isfinite(b) & (a < b)))
        if len(bad):
            raise ValueError(f"plant: dead-zone edges need a < b, violated at "
                             f"t = {bad[0] * plant.ts:.6g} s")
    extra = None if extra_noise is None else _per_sample(extra_noise, n, "sensor.spike")
    hold = (np.zeros(n, dtype=np.bool_) if hold is None
            else np.ascontiguousarray(np.broadcast_to(np.asarray(hold, dtype=np.bool_), (n,))))
    for name, v in (("sensor.quantization", quant), ("plant.hysteresis", hysteresis)):
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{name}: must be >= 0 and finite, got {v}")
    return ref, a, b, extra, hold


def loop_noise(loop: Loop, n: int, noise_std: float, extra=None) -> np.ndarray:
    """The measurement disturbance of a run: white noise from the loop's noise generator
    (none if ``noise_std`` is 0) plus ``extra``."""
    noise = (loop.rng_noise.standard_normal(n) * noise_std) if noise_std > 0 else np.zeros(n)
    if extra is not None:
        noise = noise + extra
    return noise


def simulate(plant: HWModel, lead, compensator: Compensator | None, ref, *, model=None,
             edges=None, noise_std: float = 0.0, u_limits=None, seed: int = 0,
             decim: int = 1, chunk: int = 0, meta: dict | None = None,
             extra_noise=None, hold=None, quant: float = 0.0,
             hysteresis: float = 0.0, on_chunk=None) -> SimResult:
    """Simulate the loop lead + compensator + plant for the position reference ``ref``.

    Parameters
    ----------
    plant : HWModel
        The true plant that is simulated.
    lead : controllers.Lead
    compensator : Compensator or None
        Default: :class:`ConstantBias` at the identified zone centre.
    ref : ndarray
        Position reference, one value per sample of ``plant.ts``.
    model : HWModel, optional
        The identified model the compensator is built from (default: ``plant``); the
        true plant may differ from it (drifted zone, identified model).
    edges : (a, b), optional
        True dead-zone edges, scalars or one value per sample (default: the plant's).
    noise_std : float
        Standard deviation of white Gaussian noise added to the measured position.
    u_limits : (lo, hi), optional
        Command saturation (default: none).
    seed : int
        Seeds the compensator's random initial weights and the noise.
    decim : int
        Keep every ``decim``-th sample in the logs (integral metrics stay exact).
    extra_noise : array, optional
        Further additive measurement disturbance per sample (e.g. spikes).
    hold : bool array, optional
        Where True the measured position is held at its previous value (sensor dropout).
    quant : float
        LVDT quantisation step of the measured position (0: none).
    hysteresis : float
        Width of the valve's play-operator hysteresis on the command (0: none).
    chunk : int
        If positive, run the kernel in chunks of this many samples (a multiple of
        ``decim``); the result is identical to one call.
    on_chunk : callable, optional
        Called as ``on_chunk(k_end, compensator_state)`` after every chunk (e.g. to trace
        the NN weights).
    """
    ref, a, b, extra, hold = prepare_inputs(plant, ref, edges=edges, noise_std=noise_std,
                                            decim=decim, chunk=chunk, extra_noise=extra_noise,
                                            hold=hold, quant=quant, hysteresis=hysteresis)
    n = len(ref)
    loop = Loop(plant, lead, compensator, n, model=model, seed=seed, decim=decim,
                u_limits=u_limits)
    run_chunks(loop, ref, a, b, loop_noise(loop, n, noise_std, extra), hold, quant,
               hysteresis, chunk=chunk, on_chunk=on_chunk)
    return loop.result(ref[::decim], meta)


def run_chunks(loop: Loop, ref, a, b, noise, hold, quant: float = 0.0,
               hysteresis: float = 0.0, chunk: int = 0, on_chunk=None) -> Loop:
    """Advance a fresh ``loop`` over whole per-sample inputs (validated, e.g. by
    :func:`prepare_inputs`), ``chunk`` samples per kernel call (0: one call), until the
    end or a fault; ``on_chunk`` as in :func:`simulate`."""
    n = len(ref)
    step = chunk if chunk else n
    for k0 in range(0, n, step):
        k1 = min(n, k0 + step)
        ok = loop.advance(k0, ref[k0:k1], a[k0:k1], b[k0:k1], noise[k0:k1], hold[k0:k1],
                          quant, hysteresis)
        if on_chunk is not None:
            on_chunk(loop.k_done, loop.cs)
        if not ok:
            break
    return loop
