"""The state of one closed-loop run and its chunk step: bookkeeping around the compiled
kernel :func:`nnbc.kernels.loop.closed_loop` (the driver, :mod:`nnbc.sim.driver`, builds
and advances these)."""

from __future__ import annotations

import numpy as np

from nnbc.compensators.base import Compensator, Context
from nnbc.compensators.classical import ConstantBias
from nnbc.errors import InputError
from nnbc.kernels.codes import Fault
from nnbc.kernels.loop import ACC_SIZE, ACC_U_PREV, closed_loop
from nnbc.kernels.records import Inputs, Logs, LoopSettings, LoopState, PlantArrays
from nnbc.model.plant import HWModel
from nnbc.sim.metrics import compute_metrics, estimate_fields
from nnbc.sim.results import RunState, SimResult


def new_accumulator() -> np.ndarray:
    """A fresh running-metrics accumulator (``nnbc.kernels.loop.ACC_*``)."""
    acc = np.zeros(ACC_SIZE)
    acc[ACC_U_PREV] = np.nan
    return acc


def new_sensor_state() -> np.ndarray:
    """``hs``: [hysteresis play-operator output, last measurement]; NaN = none yet."""
    return np.full(2, np.nan)


def rngs(seed: int):
    """Independent generators for the compensator's initial weights and the sensor noise,
    both derived from one seed (same seed, same run, bit for bit)."""
    if int(seed) < 0:
        raise InputError(f"must be a non-negative integer, got {seed!r}", key="seed")
    comp_ss, noise_ss = np.random.SeedSequence(int(seed)).spawn(2)
    return np.random.default_rng(comp_ss), np.random.default_rng(noise_ss)


def writable(x: np.ndarray) -> np.ndarray:
    """``x``, or a copy if it is read-only (``np.broadcast_to`` views, for example): numba
    compiles a separate specialisation of a kernel for read-only arrays, which for the
    closed loop costs ~7 s of compilation on a cold cache."""
    return x if x.flags.writeable else x.copy()


class Loop:
    """The state of one closed-loop run, advanced chunk by chunk by the compiled kernel.

    The driver (:func:`nnbc.sim.driver.run_sets`) builds one per run, feeds it
    consecutive chunks of the per-sample inputs with :meth:`advance` and asks for the
    :meth:`result`; the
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
            raise InputError("the closed loop needs at least one sample of delay "
                             "(num[0] = 0)", key="plant.num")
        lo, hi = ((-np.inf, np.inf) if u_limits is None
                  else (float(u_limits[0]), float(u_limits[1])))
        if not lo < hi:
            raise InputError(f"need lower < upper, got {u_limits}", key="u_limits")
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
        self.fault, self.k_stop = Fault.NONE, self.n
        self.k_offset = 0  # samples run before this loop's first (a continuation)
        pk = self.pk
        self.nn = self.comp.kernel_settings(self.cp)
        self.plant_arrays = PlantArrays(pk.in_kind, pk.in_par, pk.num, pk.den, pk.out_kind,
                                        pk.out_par)

    def restore(self, st: RunState) -> None:
        """Continue the run whose last states are ``st`` (a result's ``final_state``):
        the plant, lead, sensor and compensator states, the compensator's parameters, the
        last command and the noise generator's position."""
        if not isinstance(st, RunState):
            raise InputError(f"expected a result's final_state, got {type(st).__name__}",
                             key="initial_state")
        if st.compensator != self.comp.name:
            raise InputError(f"is a state of {st.compensator!r}, not of "
                             f"{self.comp.name!r}", key="initial_state")
        if st.seed != self.seed:
            raise InputError(f"the state is of seed {st.seed}, the continuation's seed is "
                             f"{self.seed}", key="seed")
        if st.k % self.decim:
            raise InputError(f"the first run has {st.k} samples, not a multiple of the "
                             f"logging decimation {self.decim}", key="initial_state")
        for name, mine in (("plant", self.z), ("comp_params", self.cp),
                           ("comp_state", self.cs)):
            if np.shape(getattr(st, name)) != mine.shape:
                raise InputError(f"{name} has shape {np.shape(getattr(st, name))}, this "
                                 f"loop's {mine.shape} (another plant or compensator "
                                 "options)", key="initial_state")
        self.z[:] = st.plant
        self.lz[:] = st.lead
        self.hs[:] = st.sensor
        self.cp = np.array(st.comp_params, dtype=np.float64)
        self.cs = np.array(st.comp_state, dtype=np.float64)
        self.nn = self.comp.kernel_settings(self.cp)
        self.acc[ACC_U_PREV] = st.u_prev
        self.rng_noise.bit_generator.state = st.noise
        self.k_offset = int(st.k)

    def snapshot(self) -> RunState:
        """The run's states after its last sample (copies)."""
        return RunState(k=self.k_offset + int(self.k_stop),
                        seed=self.seed, compensator=self.comp.name, plant=self.z.copy(),
                        lead=self.lz.copy(), sensor=self.hs.copy(),
                        comp_params=self.cp.copy(), comp_state=self.cs.copy(),
                        u_prev=float(self.acc[ACC_U_PREV]),
                        noise=self.rng_noise.bit_generator.state)

    def settings(self, quant: float, hysteresis: float) -> LoopSettings:
        """The loop settings record of this run for a chunk with these disturbances."""
        return LoopSettings(float(quant), float(hysteresis), float(self.lb0),
                            float(self.lb1), float(self.la1), self.lo, self.hi, self.decim,
                            int(self.comp.kind))

    def state(self) -> LoopState:
        """The run's states as the loop's record (views: the kernel updates them)."""
        return LoopState(self.z, self.lz, self.hs, self.cs, self.acc)

    def advance(self, k0: int, ref, a, b, noise, hold, quant: float = 0.0,
                hysteresis: float = 0.0) -> bool:
        """Run samples ``k0 .. k0 + len(ref)`` (``k0`` a multiple of ``decim``); False
        once the run has stopped on a fault."""
        d = self.decim
        j0, j1 = k0 // d, (k0 + len(ref) + d - 1) // d
        inp = Inputs(*(writable(x) for x in (ref, a, b, noise, hold)))
        logs = Logs(self.log_y[j0:j1], self.log_r[j0:j1], self.log_u[j0:j1],
                    self.log_d[j0:j1])
        fault, k = closed_loop(inp, self.plant_arrays, self.settings(quant, hysteresis),
                               self.cp, self.nn, self.state(), logs)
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
        t = (self.k_offset + np.arange(mlog) * d) * ts
        ref_log = np.asarray(ref_log)[:mlog]
        res = SimResult(t=t, ref=ref_log, y=self.log_y[:mlog], r=self.log_r[:mlog],
                        u=self.log_u[:mlog], diag=self.log_d[:mlog], meta=dict(meta or {}),
                        diag_names=("compensation", (self.comp.diag_names or ("aux",))[0]))
        res.meta.setdefault("compensator", self.comp.name)
        res.meta.setdefault("seed", self.seed)
        res.fault = self.fault
        if self.fault:
            res.fault_time = float((self.k_offset + self.k_stop) * ts)
            res.cause = Fault(self.fault).description
        if self.acc[6] > 0:
            res.metrics, res.plateaus = compute_metrics(t, ref_log, res.y, self.acc, ts)
            # the compensator's final zone estimates, next to the metrics
            res.metrics.update(estimate_fields(self.comp, self.cp, self.cs))
        res.final_state = self.snapshot()
        return res
