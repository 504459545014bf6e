"""Fit measures and identification results (``identify.json``, simulated-output CSV)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from nnbc.model.plant import HWModel


def fit_percent(y, yhat) -> float:
    """Fit as the field reports it: ``100 (1 - ||y - yhat|| / ||y - mean(y)||)``."""
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean())))


def rms(e) -> float:
    """Root mean square of ``e``."""
    e = np.asarray(e, dtype=float)
    return float(np.sqrt(np.mean(e * e)))


def _num(v):
    """JSON-safe number (NaN/inf as null)."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass
class StartInfo:
    """One start of the multi-start fit."""

    start: int
    init_edges: tuple
    status: int
    message: str
    nfev: int
    cost: float
    fit_est: float
    stable: bool
    max_pole: float
    edges: tuple

    def as_dict(self):
        """Plain values; a non-finite number (``edges`` and ``init_edges`` of a structure
        without a dead zone or saturation input, a failed start's cost) is ``None``."""
        return {k: ([_num(x) if isinstance(x, float) else x for x in v]
                    if isinstance(v, tuple) else (_num(v) if isinstance(v, float) else v))
                for k, v in self.__dict__.items()}


@dataclass
class SegmentResult:
    """Measured and simulated output of one scored segment."""

    role: str            # "estimation" or "validation"
    source: str
    start: int           # first scored sample of the record
    u: np.ndarray
    y: np.ndarray
    yhat: np.ndarray
    init: str = ""       # how the initial state was obtained

    @property
    def fit(self) -> float:
        return fit_percent(self.y, self.yhat)

    @property
    def rms(self) -> float:
        return rms(self.y - self.yhat)


@dataclass
class IdentResult:
    """Result of :func:`nnbc.identify.identify`.

    ``fit_est``/``fit_val`` are the fit % over all estimation/validation samples
    (NaN without validation data); ``segments`` hold every scored part.
    """

    model: HWModel
    structure: object
    n_est: int
    fit_est: float
    fit_val: float
    rms_est: float
    rms_val: float
    converged: bool
    status: int
    message: str
    nfev: int
    max_pole: float
    starts: list = field(default_factory=list)
    yhat: np.ndarray | None = None
    y: np.ndarray | None = None
    u: np.ndarray | None = None
    elapsed: float = 0.0
    segments: list = field(default_factory=list)
    offsets: dict = field(default_factory=dict)
    initial_states: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    cost: float = math.nan
    n_params: int = 0
    edges: tuple = (math.nan, math.nan)
    rails: tuple = (math.nan, math.nan)
    theta: np.ndarray | None = None

    def summary(self) -> dict:
        """The content of ``identify.json``."""
        st = self.structure
        return {
            "structure": st.label(),
            "orders": [st.nb, st.nf, st.nk],
            "input_nl": st.input_nl,
            "output_nl": st.output_nl,
            "integrator": st.integrator,
            "n_estimation": self.n_est,
            "n_validation": int(sum(s.y.size for s in self.segments
                                    if s.role == "validation")),
            "n_parameters": self.n_params,
            "estimation_fit_percent": _num(self.fit_est),
            "validation_fit_percent": _num(self.fit_val),
            "estimation_rms": _num(self.rms_est),
            "validation_rms": _num(self.rms_val),
            "segments": [{"role": s.role, "source": s.source, "first_sample": s.start,
                          "n": int(s.y.size), "fit_percent": _num(s.fit),
                          "rms": _num(s.rms), "initial_state": s.init}
                         for s in self.segments],
            "offsets": {k: _num(v) if isinstance(v, float) else v
                        for k, v in self.offsets.items()},
            "initial_states": [{"source": s, "state": [float(v) for v in z]}
                               for s, z in self.initial_states],
            "deadzone_edges": ([_num(v) for v in self.edges]
                               if math.isfinite(self.edges[0]) else None),
            "output_rails": ([_num(v) for v in self.rails]
                             if math.isfinite(self.rails[0]) else None),
            "max_pole_modulus": _num(self.max_pole),
            "converged": self.converged,
            "status": self.status,
            "message": self.message,
            "nfev": self.nfev,
            "warnings": list(self.warnings),
            "elapsed_s": self.elapsed,
            "starts": [s.as_dict() for s in self.starts],
        }


def simulated_csv(result: IdentResult, input_name: str = "u", output_name: str = "y",
                  ts: float | None = None) -> str:
    """CSV text of every scored segment: ``role, source, sample, time, input,
    measured, simulated`` (one row per sample)."""
    ts = result.model.ts if ts is None else ts
    lines = [f"role,source,sample,time_s,{input_name},{output_name}_measured,"
             f"{output_name}_simulated"]
    for s in result.segments:
        src = '"' + s.source.replace('"', '""') + '"'
        k = np.arange(s.start, s.start + s.y.size)
        for i in range(s.y.size):
            lines.append(f"{s.role},{src},{int(k[i])},{float(k[i] * ts):.10g},"
                         f"{float(s.u[i])!r},{float(s.y[i])!r},{float(s.yhat[i])!r}")
    return "\n".join(lines) + "\n"
