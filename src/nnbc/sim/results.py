"""The result of one closed-loop run, saved and loaded as .npz."""

from __future__ import annotations

import io as _io
import json
import math
from dataclasses import dataclass, field

import numpy as np

from nnbc.fileio import atomic_write_bytes
from nnbc.kernels.codes import Fault


def clean_value(v):
    """A JSON-ready scalar of a record: numpy scalars as Python ones, non-finite floats as
    None (an empty cell in the tables, ``null`` in JSON)."""
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _pandas(what: str):
    """The pandas module, or an ImportError saying that ``what`` needs it."""
    try:
        import pandas as pd
    except ImportError:
        raise ImportError(f"{what} needs pandas: pip install pandas") from None
    return pd


@dataclass(frozen=True)
class RunState:
    """Everything a run carries from its last sample to the next: give it to
    ``simulate(ref[n:], ..., initial_state=first.final_state)`` to continue the run bit for
    bit (the same logs, the same noise stream, the same compensator state as one call over
    the whole reference).

    Attributes
    ----------
    k : int
        Samples run so far (the continuation's time axis starts at ``k * ts``).
    seed : int
        The run's seed.
    compensator : str
        The compensator's registry name (a continuation must use the same options).
    plant, lead, sensor : ndarray
        Linear-block state (DF-II transposed), lead state, sensor state ``[hysteresis
        play output, last measurement]``.
    comp_params, comp_state : ndarray
        The compensator's flat parameters (fixed first layers included) and state.
    u_prev : float
        The last command (the command total variation continues across the cut).
    noise : dict
        The noise generator's ``bit_generator.state``.
    """

    k: int
    seed: int
    compensator: str
    plant: np.ndarray
    lead: np.ndarray
    sensor: np.ndarray
    comp_params: np.ndarray
    comp_state: np.ndarray
    u_prev: float
    noise: dict

    #: The state arrays, by name (for comparisons).
    ARRAYS = ("plant", "lead", "sensor", "comp_params", "comp_state")


@dataclass
class SimResult:
    """One run.

    Attributes
    ----------
    t, ref, y, r, u : ndarray
        Time [s], reference, true position, lead output, EHSV command (logged samples;
        a diverged run is cut at the sample where it stopped).
    diag : ndarray, shape (n, 2)
        Compensator diagnostics; ``diag[:, 0]`` is always the compensation ``u - r``,
        ``diag_names`` names the columns.
    metrics : dict
        See :mod:`nnbc.sim.metrics`.
    meta : dict
        Scenario, condition, reference, compensator, seed, options.
    plateaus : list
        Per-plateau step metrics of the reference's holds.
    diag_names : tuple of str
        Names of the two ``diag`` columns.
    fault : int
        0 for a complete run, else the code of the cause (:class:`nnbc.FaultCause`).
    fault_time : float or None
        Simulated time at which a diverged run was stopped.
    cause : str
        The fault's description ("" for a complete run).
    final_state : RunState or None
        The states after the last sample run (None for a loaded or summarised result);
        ``initial_state`` of a continuation.

    Unpacks as ``t, y = result``; :meth:`to_pandas` gives the time series as a
    DataFrame (pandas optional).
    """

    t: np.ndarray
    ref: np.ndarray
    y: np.ndarray
    r: np.ndarray
    u: np.ndarray
    diag: np.ndarray
    metrics: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    plateaus: list = field(default_factory=list)
    diag_names: tuple = ("compensation", "aux")
    fault: int = 0
    fault_time: float | None = None
    cause: str = ""
    final_state: RunState | None = field(default=None, repr=False, compare=False)

    @property
    def diverged(self) -> bool:
        """Whether the run stopped on a fault."""
        return self.fault != 0

    @property
    def error(self) -> np.ndarray:
        """The true tracking error ``ref - y`` at the logged samples."""
        return self.ref - self.y

    @property
    def fault_cause(self) -> Fault:
        """Why the run stopped (:class:`~nnbc.kernels.codes.Fault`; ``NONE`` for a
        complete run)."""
        return Fault(self.fault)

    def to_pandas(self):
        """The logged time series as a :class:`pandas.DataFrame` indexed by ``t`` [s]:
        ``ref, y, error, r, u`` and the two diagnostics (named by ``diag_names``).

        Raises
        ------
        ImportError
            If pandas is not installed (``pip install pandas``).
        """
        pd = _pandas("SimResult.to_pandas")
        cols = {"ref": self.ref, "y": self.y, "error": self.error, "r": self.r, "u": self.u,
                self.diag_names[0]: self.diag[:, 0], self.diag_names[1]: self.diag[:, 1]}
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t"))

    def __iter__(self):  # t, y = result  (like python-control's TimeResponseData)
        return iter((self.t, self.y))

    def record(self) -> dict:
        """Flat record for metrics tables: meta, divergence, every metric."""
        rec = {k: v for k, v in self.meta.items() if not isinstance(v, (dict, list))}
        rec.update(diverged=self.diverged, fault_time=self.fault_time, cause=self.cause)
        rec.update(self.metrics)
        return rec

    def summary(self) -> "SimResult":
        """The same run without its time series (metrics, meta, plateaus, fault kept)."""
        empty = np.empty(0)
        return SimResult(t=empty, ref=empty, y=empty, r=empty, u=empty,
                         diag=np.empty((0, 2)), metrics=self.metrics, meta=self.meta,
                         plateaus=self.plateaus, diag_names=self.diag_names,
                         fault=self.fault, fault_time=self.fault_time, cause=self.cause)

    def save(self, path) -> None:
        """Write the run to an ``.npz`` file (atomically)."""
        buf = _io.BytesIO()
        header = {"metrics": self.metrics, "meta": self.meta, "plateaus": self.plateaus,
                  "diag_names": list(self.diag_names), "fault": self.fault,
                  "fault_time": self.fault_time, "cause": self.cause}
        np.savez_compressed(buf, t=self.t, ref=self.ref, y=self.y, r=self.r, u=self.u,
                            diag=self.diag, header=np.array(json.dumps(header)))
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path) -> "SimResult":
        """Read a run written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as f:
            h = json.loads(str(f["header"]))
            return cls(t=f["t"], ref=f["ref"], y=f["y"], r=f["r"], u=f["u"], diag=f["diag"],
                       metrics=h["metrics"], meta=h["meta"], plateaus=h["plateaus"],
                       diag_names=tuple(h["diag_names"]), fault=h["fault"],
                       fault_time=h["fault_time"], cause=h["cause"])


class SimResults(list):
    """A list of :class:`SimResult` (what :func:`~nnbc.sim.simulate.simulate_lanes` and
    each set of :func:`~nnbc.sim.simulate.simulate_sets` return) with a table view.

    Indexing, iteration and ``len`` are the list's; :meth:`records` gives one flat record
    per run and :meth:`to_pandas` the same as a DataFrame.

    Parameters
    ----------
    iterable : iterable of SimResult, optional
        The results (empty by default).
    """

    def records(self) -> list[dict]:
        """One :meth:`SimResult.record` per run, in order."""
        return [r.record() for r in self]

    def to_pandas(self):
        """One row per run (meta, divergence, every metric) as a :class:`pandas.DataFrame`.

        Raises
        ------
        ImportError
            If pandas is not installed (``pip install pandas``).
        """
        pd = _pandas("SimResults.to_pandas")
        return pd.DataFrame(self.records())
