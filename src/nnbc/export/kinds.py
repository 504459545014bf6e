"""What the C export needs to know of each kernel kind: its step (the stage that is
translated), the names of the regions of its flat parameter and state arrays, its
estimate accessors and its diagnostics.  A small declarative entry per kind; the C
itself is translated from the stages (:mod:`nnbc.export.translate`).

To export a new kind: write its kernel stages (reading ``p`` and ``s`` through the slots
of its layout records, ``p[ZP.h]``, :mod:`nnbc.kernels.records`), then add one
:class:`KindExport` here: ``params`` and ``state`` give the regions (:func:`fields`
reads them from the records: names, slots and the fields' ``#:`` comments),
``estimates`` are Python expressions over ``p``, ``s``, ``diag`` (and ``nn``) in the
kernel module's names, translated like the stages.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Callable

from nnbc.export.translate import Region
from nnbc.kernels import baselines as kb
from nnbc.kernels import classical as kc
from nnbc.kernels import nn as knn
from nnbc.kernels import null as knull
from nnbc.kernels import records as kr
from nnbc.kernels import zone as kz
from nnbc.kernels.codes import Kind, Law
from nnbc.kernels.records import NNSettings, nn_settings


@dataclass(frozen=True)
class KindExport:
    """The export entry of one kernel kind."""

    step: object                      #: the kernel's step (its stages are translated)
    module: object                    #: the kernel module (globals of the estimates)
    params: Callable                  #: p -> [Region]: the parameter array
    state: Callable                   #: (p, s) -> [Region]: the state array
    estimates: tuple                  #: (accessor, what, Python expression)
    diag: tuple                       #: names of diag[0], diag[1]
    settings: Callable | None = None  #: p -> settings record (passed as ``nn``)
    api: tuple = ()                   #: extra templates: (header part, source part)
    describe: Callable | None = None  #: p -> dict of extra facts (README, json)
    generic: tuple = ()               #: stages written once (pointers), not specialised
    fault_text: dict = field(default_factory=dict)


def fields(record, what: str = "p") -> list[Region]:
    """One scalar region per field of the layout record (a ``NamedTuple`` of
    :mod:`nnbc.kernels.records`: ``ZoneParams``, ...), at its slot, described by the
    field's ``#:`` comment."""
    docs = record_docs(record)
    return [Region(f, i, what=f"{docs.get(f, f)}; {what}[{record.__name__}.{f}]")
            for i, f in enumerate(record._fields)]


# ------------------------------------------------------------------ NN
_NN_ALIASES = {"de_alpha": "DALPHA", "w_bound": "WMAX", "de_weight": "DEW"}


def _nn_params(p):
    st = nn_settings(p)
    lay = knn.layout(st.n1, st.n2)
    return [Region("V", lay["V"], st.n1, "NN1 input weights V (seeded draw), p[V]", False),
            Region("v0", lay["v0"], st.n1, "NN1 biases v0 (seeded draw), p[v0]", False),
            Region("Vi0", lay["Vi0"], st.n2, "NN2 input weights Vi, row 0 (times the first "
                   "input), p[Vi0]", False),
            Region("Vi1", lay["Vi1"], st.n2, "NN2 input weights Vi, row 1 (times de/dt), "
                   "p[Vi1]", False),
            Region("v0i", lay["v0i"], st.n2, "NN2 biases v0i (seeded draw), p[v0i]", False)]


def _nn_state(p, s):
    st = nn_settings(p)
    n1, n2 = st.n1, st.n2
    lay = knn.layout(n1, n2)
    t0 = lay["tail"]
    return [Region("W", 0, n1, "NN1 output weights W, s[0:n1]", False),
            Region("Wi", n1, n2, "NN2 output weights Wi, s[n1:n1+n2]", False),
            Region("wnn_prev", t0 + knn.S_WNN, what="previous w_NN, s[S_WNN]"),
            Region("e_prev", t0 + knn.S_EPREV, what="previous error, s[S_EPREV]"),
            Region("dedt", t0 + knn.S_DEDT, what="filtered de/dt, s[S_DEDT]"),
            Region("rmax", t0 + knn.S_RMAX, what="running max |x| (NN1 normalisation), "
                   "s[S_RMAX]"),
            Region("started", t0 + knn.S_STARTED, what="first sample done, s[S_STARTED]"),
            Region("sig", lay["sig"], n1, "NN1 hidden outputs sigma (work)", False),
            Region("sig_i", lay["sig_i"], n2, "NN2 hidden outputs sigma_i (work)", False)]


_LAW_NAMES = {int(v): f"LAW_{v.name}" for v in Law}


def _nn_describe(p):
    st = nn_settings(p)
    fast = st.tanh == 0
    return {"tanh": "small" if (fast and st.small) else ("full" if fast else "libm"),
            "law": _LAW_NAMES[st.law], "n1": st.n1, "n2": st.n2}


def record_docs(cls) -> dict:
    """The ``#:`` comments of a ``NamedTuple``'s fields, by field name."""
    import inspect

    try:
        src = inspect.getsource(cls)
    except (OSError, TypeError):
        return {}
    return {m.group(1): m.group(2).strip()
            for m in re.finditer(r"^\s*(\w+): [\w.]+\s*(?:=[^#]*)?#: (.*)$", src, re.M)}


NN_FIELD_DOCS = record_docs(NNSettings)

#: The export entry of each exportable kernel kind.
KINDS = {
    Kind.CONSTANT_BIAS: KindExport(
        step=kc.constant_bias_step, module=kc,
        params=lambda p: fields(kr.ConstantBiasParams), state=lambda p, s: [],
        estimates=(("null_bias", "the null-bias command (constant)", "p[CB.bias]"),),
        diag=("compensation", "zero")),
    Kind.LEAD_INTEGRAL: KindExport(
        step=kc.lead_integral_step, module=kc,
        params=lambda p: fields(kr.LeadIntegralParams),
        state=lambda p, s: fields(kr.LeadIntegralState, "s"),
        estimates=(("null_bias", "the learned null-bias command bias + I",
                    "p[LI.bias] + s[LIS.integ]"),
                   ("integral", "the integral I", "s[LIS.integ]")),
        diag=("compensation", "integral")),
    Kind.ADAPTIVE: KindExport(
        step=kb.adaptive_step, module=kb,
        params=lambda p: fields(kr.AdaptiveParams),
        state=lambda p, s: fields(kr.AdaptiveState, "s"),
        estimates=(("edge_lo", "the left dead-zone edge estimate a_hat", "s[AS.a_hat]"),
                   ("edge_hi", "the right dead-zone edge estimate b_hat", "s[AS.b_hat]"),
                   ("null_bias", "the null-bias estimate (a_hat + b_hat)/2",
                    "0.5 * (s[AS.a_hat] + s[AS.b_hat])")),
        diag=("compensation", "b_hat")),
    Kind.ZONE: KindExport(
        step=kz.zone_step, module=kz,
        params=lambda p: fields(kr.ZoneParams),
        state=lambda p, s: fields(kr.ZoneState, "s"),
        estimates=(("edge_lo", "the lower dead-zone edge estimate a_hat (output weight of "
                    "sigma_L)", "s[ZS.a_hat]"),
                   ("edge_hi", "the upper dead-zone edge estimate b_hat (output weight of "
                    "sigma_R)", "s[ZS.b_hat]"),
                   ("null_bias", "the null-bias estimate (a_hat + b_hat)/2",
                    "0.5 * (s[ZS.a_hat] + s[ZS.b_hat])")),
        diag=("compensation", "direction"),
        api=("zone_warm.h.in", "zone_warm.c.in")),
    Kind.NULL: KindExport(
        step=knull.null_step, module=knull,
        params=lambda p: fields(kr.NullParams),
        state=lambda p, s: fields(kr.NullState, "s") + [
            Region("theta", kr.NUS_THETA_R, 2 * kr.NULL_UNITS_MAX,
                   "output weights of the hat units, side R then side L (N4-N9), "
                   "s[NUS_THETA_R:]", False)],
        estimates=(("edge_hi", "the upper edge estimate (valid when edge_hi_identified)",
                    "s[NUS.est_r]"),
                   ("edge_lo", "the lower edge estimate (valid when edge_lo_identified)",
                    "s[NUS.est_l]"),
                   ("edge_hi_identified", "1 once an identifying rest held on side R (N10)",
                    "s[NUS.id_r]"),
                   ("edge_lo_identified", "1 once an identifying rest held on side L (N10)",
                    "s[NUS.id_l]"),
                   ("integral", "the integral I (N1)", "s[NUS.integ]")),
        diag=("compensation", "integral")),
    Kind.NN: KindExport(
        step=knn.nn_step, module=knn,
        params=_nn_params, state=_nn_state,
        estimates=(("null_bias", "the learned null-bias command c + w_NN of the last sample",
                    "nn.bias + s[nn.n1 + nn.n2 + S_WNN]"),
                   ("wnn", "w_NN, NN2's output (eq. 11) of the last sample",
                    "s[nn.n1 + nn.n2 + S_WNN]"),
                   ("tau_hat", "NN1's dead-zone estimate tau_hat of the last sample",
                    "diag[1]")),
        diag=("compensation", "tau_hat"),
        settings=lambda p: nn_settings(p),
        describe=_nn_describe, generic=(knn._dot,)),
}
