"""The inputs of a run, chunk by chunk, and the one place where they are checked.

A driver call (:func:`nnbc.sim.driver.run_sets`) takes, for each set of runs, a source of
per-sample inputs: :class:`ArrayInputs` (whole arrays, validated once) or
:class:`StreamedInputs` (the reference, zone edges or both generated chunk by chunk, so a
long run needs no per-sample array of its length).  Both hand out the same chunk tuple
``(ref, a, b, extra_noise or None, hold)``; the measurement noise is drawn by the driver.
"""

from __future__ import annotations

import numpy as np

from nnbc.errors import InputError
from nnbc.model.plant import HWModel


def _per_sample(v, n, name):
    arr = np.asarray(v, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise InputError(f"expected a scalar or {n} samples, got shape {arr.shape}", key=name)
    return np.ascontiguousarray(arr)


def check_settings(*, decim: int = 1, chunk: int = 0, noise_std: float = 0.0,
                   quant: float = 0.0, hysteresis: float = 0.0) -> None:
    """Check the settings shared by every run of a driver call."""
    if not (isinstance(decim, (int, np.integer)) and decim >= 1):
        raise InputError(f"must be a positive integer, got {decim}", key="simulation.decimate")
    if chunk and chunk % decim:
        raise InputError("must be a multiple of decimate", key="simulation.chunk")
    if not (np.isfinite(noise_std) and noise_std >= 0):
        raise InputError(f"must be >= 0, got {noise_std}", key="plant.noise_std")
    for name, v in (("sensor.quantization", quant), ("plant.hysteresis", hysteresis)):
        if not (np.isfinite(v) and v >= 0):
            raise InputError(f"must be >= 0 and finite, got {v}", key=name)


def _check_edges(plant: HWModel, a, b, k0: int = 0) -> None:
    if plant.has_deadzone:
        bad = np.flatnonzero(~(np.isfinite(a) & np.isfinite(b) & (a < b)))
        if len(bad):
            raise InputError(f"dead-zone edges need finite a < b, violated at "
                             f"t = {(k0 + bad[0]) * plant.ts:.6g} s", key="edges")


def _check_ref(plant: HWModel, ref, k0: int = 0) -> None:
    if not np.all(np.isfinite(ref)):
        k = int(np.flatnonzero(~np.isfinite(ref))[0])
        raise InputError(f"non-finite value at t = {(k0 + k) * plant.ts:.6g} s", key="reference")


class ArrayInputs:
    """Whole per-sample inputs of a run, validated once.

    Parameters
    ----------
    plant : HWModel
        The true plant (its sample time and default zone edges).
    ref : array_like
        Position reference, one value per sample.
    edges : (a, b), optional
        True dead-zone edges, scalars or one value per sample (default: the plant's).
    extra_noise : array_like, optional
        Further additive measurement disturbance per sample (e.g. spikes).
    hold : bool array_like, optional
        Where True the measured position is held (sensor dropout).
    """

    def __init__(self, plant: HWModel, ref, *, edges=None, extra_noise=None, hold=None):
        ref = np.ascontiguousarray(ref, dtype=np.float64)
        if ref.ndim != 1 or len(ref) < 2:
            raise InputError("expected a 1-D array of at least two samples", key="reference")
        _check_ref(plant, ref)
        n = len(ref)
        a0, b0 = plant.edges
        if edges is None:
            edges = (a0, b0)
        self.a = _per_sample(edges[0], n, "plant.a")
        self.b = _per_sample(edges[1], n, "plant.b")
        _check_edges(plant, self.a, self.b)
        self.extra = None if extra_noise is None else _per_sample(extra_noise, n,
                                                                  "sensor.spike")
        self.hold = (np.zeros(n, dtype=np.bool_) if hold is None
                     else np.ascontiguousarray(np.broadcast_to(np.asarray(hold, dtype=np.bool_),
                                                               (n,))))
        self.ref = ref
        self.n = n

    def chunk(self, k0: int, k1: int):
        """``(ref, a, b, extra or None, hold)`` of samples ``k0 .. k1`` (views)."""
        return (self.ref[k0:k1], self.a[k0:k1], self.b[k0:k1],
                None if self.extra is None else self.extra[k0:k1], self.hold[k0:k1])

    def start(self, decim: int) -> None:
        """Before a run (nothing to prepare: the whole reference is at hand)."""

    def ref_log(self, decim: int) -> np.ndarray:
        """The reference at the logged samples."""
        return self.ref[::decim]

    def same_hold(self, other) -> bool:
        """Whether ``other`` holds the sensor on the same samples (runs that can share
        lanes)."""
        return isinstance(other, ArrayInputs) and np.array_equal(self.hold, other.hold)


class StreamedInputs:
    """Per-sample inputs generated chunk by chunk (long runs).

    Parameters
    ----------
    plant : HWModel
        The true plant.
    n : int
        Samples of the run.
    ref : array_like, optional
        The whole reference, or
    ref_fn : callable, optional
        ``ref_fn(t)`` for a chunk of the time grid ``t = k ts``.
    edges_fn : callable, optional
        ``edges_fn(k0, k1) -> (a, b)`` the true zone edges of samples ``k0 .. k1``
        (default: the plant's edges, constant).
    """

    def __init__(self, plant: HWModel, n: int, *, ref=None, ref_fn=None, edges_fn=None):
        n = int(n)
        if n < 2:
            raise InputError("need at least two samples", key="reference")
        if (ref is None) == (ref_fn is None):
            raise InputError("give either ref or ref_fn, not both or neither", key="reference")
        if ref is not None:
            ref = np.ascontiguousarray(ref, dtype=np.float64)
            if ref.shape != (n,):
                raise InputError(f"expected {n} samples, got shape {ref.shape}", key="reference")
            _check_ref(plant, ref)
        self.plant, self.n, self.ref, self.ref_fn, self.edges_fn = plant, n, ref, ref_fn, edges_fn
        self._const = None
        self._log = None  # (decim, decimated reference) of a generated reference

    def chunk(self, k0: int, k1: int):
        """``(ref, a, b, None, hold)`` of samples ``k0 .. k1``."""
        plant, m = self.plant, k1 - k0
        if self.ref is not None:
            ref = self.ref[k0:k1]
        else:
            t = np.arange(k0, k1) * plant.ts
            ref = np.ascontiguousarray(self.ref_fn(t), dtype=np.float64)
            if ref.shape != (m,) or not np.all(np.isfinite(ref)):
                raise InputError(f"expected {m} finite values for the chunk at "
                                 f"t = {k0 * plant.ts:.6g} s", key="reference")
            if self._log is not None:
                d, log = self._log
                log[k0 // d:(k1 + d - 1) // d] = ref[::d]
        if self.edges_fn is None:
            if self._const is None or len(self._const[0]) < m:
                a0, b0 = plant.edges
                self._const = (np.full(m, a0), np.full(m, b0), np.zeros(m, dtype=np.bool_))
            a, b, hold = (x[:m] for x in self._const)
        else:
            a, b = (np.ascontiguousarray(x, dtype=np.float64) for x in self.edges_fn(k0, k1))
            _check_edges(plant, a, b, k0)
            hold = np.zeros(m, dtype=np.bool_)
        return ref, a, b, None, hold

    def start(self, decim: int) -> None:
        """Before a run: keep the decimated generated reference (``decim``: the logging)."""
        if self.ref is None:
            self._log = (decim, np.empty((self.n + decim - 1) // decim))

    def ref_log(self, decim: int) -> np.ndarray:
        """The reference at the logged samples (of a generated reference: those of the
        chunks generated so far; a run that stopped early is cut before the rest)."""
        return self.ref[::decim] if self.ref is not None else self._log[1]

    def same_hold(self, other) -> bool:  # streamed inputs never hold the sensor
        """Whether ``other`` is streamed too (streamed inputs never hold the sensor)."""
        return isinstance(other, StreamedInputs)
