"""Named, typed records the compiled loops take (numba compiles ``NamedTuple``s into
structs: a field is read by name, at no cost).

A loop call takes a handful of these instead of thirty positional arguments:

* :class:`Inputs` -- the per-sample inputs of a chunk;
* :class:`PlantArrays` -- the plant model packed for the kernels
  (:meth:`nnbc.model.plant.HWModel.pack`) and :class:`LoopSettings` -- sensor, lead,
  command limits and logging;
* :class:`LoopState` -- every state the loop carries from one chunk to the next;
* :class:`Logs` -- the logged samples;
* :class:`NNSettings` -- the scalar settings of the NN compensators (their fixed first
  layers and their weights stay in the flat parameter and state arrays).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class NNSettings(NamedTuple):
    """Scalar settings of an NN compensator step (``nnbc.kernels.nn``)."""

    law: int              #: :class:`~nnbc.kernels.codes.Law`
    n1: int               #: hidden units of NN1
    n2: int               #: hidden units of NN2
    S: float              #: gain of law (15) (diagonal of S)
    T: float              #: gain of law (16) (diagonal of T)
    k1: float             #: leakage of (15)
    k2: float             #: leakage of (16)
    ts: float             #: sample time [s]
    eps1: float           #: NN1 input normalisation, x / (max|x| + eps1)
    eps_w: float          #: NN2 input normalisation of r + w_NN
    eps_de: float         #: NN2 input normalisation of de/dt
    bias: float           #: constant bias kept in the command (0: none)
    self_ref: bool        #: NN2's first input is r + w_NN(previous sample), else r
    de_alpha: float       #: low-pass coefficient of de/dt (1: raw difference)
    lam: float            #: Lambda of the filtered tracking error (Selmic-type laws)
    w_bound: float        #: a run stops when |W| or |Wi| exceeds it
    nn1_command: bool     #: NN1's input is the command u, else r + w_NN
    gamma: float          #: learning rate of the tracking law
    e0: float             #: error scale of the tracking law's gate
    de_weight: float      #: weight of de/dt in the tracking law's signal
    mu: float             #: normalisation floor of the tracking law
    tanh: int             #: :class:`~nnbc.kernels.codes.Tanh`
    small: bool           #: every pre-activation is below ``fasttanh.SMALL`` (same bits)
    sigma: float          #: constant leakage of the tracking law


#: The fields of :class:`NNSettings` in the flat parameter array's header, in order.
NN_HEADER = NNSettings._fields


def nn_settings(header) -> NNSettings:
    """:class:`NNSettings` from the header of a flat parameter array."""
    vals = [float(v) for v in header[:len(NN_HEADER)]]
    kw = dict(zip(NN_HEADER, vals, strict=True))
    for key in ("law", "n1", "n2", "tanh"):
        kw[key] = int(kw[key])
    for key in ("self_ref", "nn1_command", "small"):
        kw[key] = kw[key] != 0.0
    return NNSettings(**kw)


#: Settings for compensators that are not NN (the loop takes one type of record).
NO_NN = nn_settings(np.zeros(len(NN_HEADER)))


class Inputs(NamedTuple):
    """Per-sample inputs of one chunk (all of one length ``n``)."""

    ref: np.ndarray     #: position reference
    a: np.ndarray       #: true lower dead-zone edge
    b: np.ndarray       #: true upper dead-zone edge
    noise: np.ndarray   #: additive measurement disturbance
    hold: np.ndarray    #: bool: sensor dropout (hold the last measurement)


class PlantArrays(NamedTuple):
    """A Hammerstein-Wiener model packed for the kernels."""

    in_kind: int         #: :class:`~nnbc.kernels.codes.InputNL`
    in_par: np.ndarray   #: its parameters
    num: np.ndarray      #: linear block numerator, coefficients of z^-k
    den: np.ndarray      #: linear block denominator (den[0] = 1)
    out_kind: int        #: :class:`~nnbc.kernels.codes.OutputNL`
    out_par: np.ndarray  #: its parameters


class LoopSettings(NamedTuple):
    """Everything else a loop call needs that does not change during a run."""

    quant: float   #: LVDT quantisation step (0: none)
    hyst: float    #: valve play-operator hysteresis width (0: none)
    b0: float      #: lead, Tustin: r = b0 e + z
    b1: float      #: lead: z <- b1 e - a1 r
    a1: float
    u_lo: float    #: command limits
    u_hi: float
    decim: int     #: log every decim-th sample
    kind: int      #: :class:`~nnbc.kernels.codes.Kind`


class LoopState(NamedTuple):
    """The states a loop carries between chunks (updated in place)."""

    z: np.ndarray    #: linear block (DF-II transposed)
    lz: np.ndarray   #: lead (1,)
    hs: np.ndarray   #: sensor: [hysteresis play output, last measurement]; NaN = none yet
    cs: np.ndarray   #: compensator state
    acc: np.ndarray  #: running metric sums (``ACC_*`` in ``nnbc.kernels.loop``)


class Logs(NamedTuple):
    """Logged samples: position, lead output, command, two compensator diagnostics."""

    y: np.ndarray
    r: np.ndarray
    u: np.ndarray
    d: np.ndarray   #: (m, 2)


# ------------------------------------------------- compensator parameter and state layouts
def slots(record):
    """Where each field of the layout ``record`` sits in its flat array: an instance of
    ``record`` whose values are the indices (``ZP = slots(ZoneParams)``; a kernel reads
    ``p[ZP.h]``, a compile-time constant).  A compensator's ``pack`` builds the array from
    the record itself (``np.array(ZoneParams(...))``), so the two cannot disagree."""
    return record(*range(len(record._fields)))


class ConstantBiasParams(NamedTuple):
    """Parameters of ``classical.constant_bias_step``."""

    bias: float   #: the constant null bias c [command units]


class LeadIntegralParams(NamedTuple):
    """Parameters of ``classical.lead_integral_step``."""

    bias: float   #: the constant null bias kept in the command [command units]
    wi_ts2: float  #: integral gain times Ts/2 (trapezoidal integration of r)
    limit: float  #: anti-windup bound of the integral |I| <= limit [command units]
    e0: float     #: error scale of the gate 1 / (1 + (e/e0)^2); 0: no gate


class LeadIntegralState(NamedTuple):
    """State of ``classical.lead_integral_step``."""

    integ: float   #: the integral I [command units]
    r_prev: float  #: the previous lead output


class OracleParams(NamedTuple):
    """Parameters of ``baselines.oracle_step``."""

    delta: float  #: smoothing of the inverse's switch, tanh(r / delta)


class AdaptiveParams(NamedTuple):
    """Parameters of ``baselines.adaptive_step`` (Tao-Kokotovic smooth inverse)."""

    gamma_ts: float  #: adaptation gain times Ts
    delta: float     #: smoothing of the side switch, tanh(r / delta)
    lo: float        #: projection: lower bound of both edges
    hi: float        #: projection: upper bound of both edges
    e0: float        #: error scale of the rest gate
    r0: float        #: lead-output scale of the rest gate


class AdaptiveState(NamedTuple):
    """State of ``baselines.adaptive_step``."""

    a_hat: float  #: lower edge estimate
    b_hat: float  #: upper edge estimate


class ZoneParams(NamedTuple):
    """Parameters of ``zone.zone_step`` (nn-zone, equations Z1-Z6 of docs/zone.md)."""

    gamma_ts: float  #: learning rate times Ts (Z5a)
    h: float         #: self-feedback of the direction neuron (Z2)
    delta: float     #: its input scale (Z2)
    alpha_r: float   #: low-pass coefficient of the switching input r_f (Z1)
    alpha_l: float   #: low-pass coefficient of the learning input r_l (Z1)
    r0: float        #: rest scale of the lead output (Z5a, Z5b)
    lo: float        #: projection: lower bound of a_hat (Z6)
    hi: float        #: projection: upper bound of b_hat (Z6)
    wmin: float      #: projection: smallest width b_hat - a_hat (Z6)
    n_dwell: float   #: samples the direction neuron must hold its side before learning
    shrink: float    #: edge decrement on a relay flip (Z5b)


class ZoneState(NamedTuple):
    """State of ``zone.zone_step``."""

    a_hat: float   #: lower edge estimate
    b_hat: float   #: upper edge estimate
    rho: float     #: direction neuron output
    r_f: float     #: low-passed lead output for switching (Z1)
    r_l: float     #: low-passed lead output for learning (Z1)
    k_flip: float  #: samples since the last flip of the direction neuron (capped)


#: The slots of each layout (``p[LI.wi_ts2]``, ``s[ZS.rho]``).
CB = slots(ConstantBiasParams)
LI = slots(LeadIntegralParams)
LIS = slots(LeadIntegralState)
OP = slots(OracleParams)
AP = slots(AdaptiveParams)
AS = slots(AdaptiveState)
ZP = slots(ZoneParams)
ZS = slots(ZoneState)
