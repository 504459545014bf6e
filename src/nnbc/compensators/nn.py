"""The neural-network bias compensators (paper Section III, eqs. 8-16) and their variants.

All NN variants share one compiled step, :func:`nn_step`, selected by the integer
``law`` in the parameter array (one compiled function for every variant keeps numba's
compile time modest).  See docs/compensator.md for the equations as implemented and the
reasoning behind every option.

Per sample, in this order (``x`` is the command without the constant bias, ``c`` the
constant bias kept in the command, 0 if ``keep_bias`` is false):

1. ``de/dt``: backward difference ``(e - e_prev)/Ts``, optionally low-passed
   (first order, backward Euler, corner ``de_cutoff`` Hz; 0 = raw difference);
2. NN2 input, eq. (12): ``w = [r + w_NN_prev, de/dt]`` (``self_ref`` = previous sample's
   ``w_NN``; or ``[r, de/dt]``), each component normalised ``w / (|w| + eps)``;
3. NN2, eq. (11): ``sigma_i = tanh(Vi^T w + v0i)``, ``w_NN = Wi^T sigma_i``;
4. command, eq. (14): ``u = r + c + w_NN``;
5. NN1, eq. (9): input ``x = r + w_NN`` (``nn1_input = "deviation"``) or ``u``
   (``"command"``), normalised by its running maximum, ``x / (max_t |x| + eps1)``;
   ``sigma = tanh(V x_n + v0)``; ``tau_hat = W^T sigma`` (``nn-paper``) or
   ``x - W^T sigma`` (NN1 models the saturation part);
6. the tuning laws, integrated by forward Euler at Ts with this sample's
   ``sigma, sigma_i, E`` (the weights used at sample k are those of sample k).

State layout ``s`` (flat): ``W[n1], Wi[n2], w_NN_prev, e_prev, de/dt, running max,
started flag``.  Parameters ``p``: a header of ``HDR`` scalars, then ``V[n1], v0[n1],
Vi[2, n2]`` (row 0 multiplies the first NN2 input, row 1 de/dt) ``, v0i[n2]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from nnbc.compensators.base import Compensator, rest_error_scale
from nnbc.errors import InputError
from nnbc.kernels.codes import Kind, Law
from nnbc.kernels.fasttanh import SMALL
from nnbc.kernels.nn import HDR, NP, TANH_MODES, layout
from nnbc.kernels.records import nn_settings


@dataclass(frozen=True)
class NNPaper(Compensator):
    """The paper's NN bias compensator, eqs. (8)-(16), tuning laws as printed.

    Options (defaults = the paper's parameters where it gives them, see
    docs/compensator.md for the others): hidden units ``n1, n2``; gains ``S, T`` (the
    diagonal of S, T), leakage ``k1, k2``; init ranges ``v_range`` (V, Vi),
    ``v0_range`` (v0, v0i), ``w_range`` (W), ``wi_range`` (Wi); ``eps1`` (NN1
    normalisation), ``eps_w`` and ``eps_de`` (NN2 normalisation of ``r + w_NN`` and of
    de/dt); ``self_ref`` (NN2 input uses the previous ``w_NN``); ``de_cutoff`` [Hz]
    (low-pass of de/dt; 0 = raw difference); ``keep_bias`` (the constant nominal bias
    stays in the command); ``bias`` (its value, default the identified zone centre);
    ``nn1_input`` ("deviation": ``r + w_NN``, "command": ``u``); ``lam`` [1/s] (Lambda
    of the filtered tracking error, Selmic-type laws only); ``w_bound`` (a run stops,
    diverged, when the Euclidean norm of W or Wi exceeds it)."""

    name: ClassVar[str] = "nn-paper"
    kind: ClassVar[int] = Kind.NN
    law: ClassVar[int] = Law.PAPER
    diag_names: ClassVar[tuple] = ("tau_hat",)
    stochastic: ClassVar[bool] = True
    n1: int = 20
    n2: int = 24
    S: float = 1.5
    T: float = 7.0
    k1: float = 0.001
    k2: float = 0.001
    v_range: float = 0.1
    v0_range: float = 0.2
    w_range: float = 1.0
    wi_range: float = 0.1
    eps1: float = 1e-3
    eps_w: float = 5e-3
    eps_de: float = 1e-2
    self_ref: bool = True
    de_cutoff: float = 50.0
    keep_bias: bool = True
    bias: float | None = None
    nn1_input: str = "deviation"
    lam: float = 10.0
    w_bound: float = 1e3
    gamma: float | None = None
    e0: float | None = None
    de_weight: float = 0.0
    mu: float = 1e-3
    tanh: str = "fast"
    sigma: float = 0.0

    def __post_init__(self):
        for key in ("n1", "n2"):
            if getattr(self, key) < 1:
                raise InputError("must be at least 1", key=f"compensator.{key}")
        for key in ("S", "T", "eps1", "eps_w", "eps_de", "w_bound"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"must be positive, got {v}", key=f"compensator.{key}")
        for key in ("k1", "k2", "v_range", "v0_range", "w_range", "wi_range", "de_cutoff",
                    "lam"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"must be >= 0, got {v}", key=f"compensator.{key}")
        for key in ("gamma", "e0"):
            v = getattr(self, key)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InputError(f"must be positive, got {v}", key=f"compensator.{key}")
        if not (math.isfinite(self.sigma) and self.sigma >= 0):
            raise InputError(f"must be >= 0, got {self.sigma}", key="compensator.sigma")
        if not (math.isfinite(self.mu) and self.mu > 0):
            raise InputError(f"must be positive, got {self.mu}", key="compensator.mu")
        if self.tanh not in TANH_MODES:
            raise InputError(f"'fast' or 'libm', got {self.tanh!r}", key="compensator.tanh")
        if self.nn1_input not in ("deviation", "command"):
            raise InputError(f"'deviation' or 'command', "
                             f"got {self.nn1_input!r}", key="compensator.nn1_input")

    def init_weights(self, rng: np.random.Generator) -> dict:
        """Random initial weights, drawn in a fixed order: V, v0, Vi, v0i, W, Wi."""
        n1, n2 = self.n1, self.n2
        return {
            "V": rng.uniform(-self.v_range, self.v_range, n1),
            "v0": rng.uniform(-self.v0_range, self.v0_range, n1),
            "Vi": rng.uniform(-self.v_range, self.v_range, (2, n2)),
            "v0i": rng.uniform(-self.v0_range, self.v0_range, n2),
            "W": rng.uniform(-self.w_range, self.w_range, n1),
            "Wi": rng.uniform(-self.wi_range, self.wi_range, n2),
        }

    def bias_value(self, ctx) -> float:
        """The constant bias kept beside the networks (0 without ``keep_bias``)."""
        if not self.keep_bias:
            return 0.0
        return float(ctx.plant.null_bias if self.bias is None else self.bias)

    def resolved_gamma(self, ctx) -> float:
        """Learning rate of ``nn-tracking``: default ``K wi``, the integral gain on ``e``
        of ``lead-integral`` (45 deg phase margin)."""
        if self.gamma is not None:
            return float(self.gamma)
        from nnbc.model.lead import design_integral

        return float(ctx.lead.K * design_integral(ctx.plant, ctx.lead, 45.0))

    def resolved_e0(self, ctx) -> float:
        """Error scale of the normalisation: default the constant-bias loop's worst
        steady-state error, half the identified zone width over the lead gain."""
        if self.e0 is not None:
            return float(self.e0)
        return rest_error_scale(ctx)

    def kernel_settings(self, cp):
        """The :class:`~nnbc.kernels.records.NNSettings` record read from the header of the
        packed parameters ``cp``."""
        return nn_settings(cp[:HDR])

    def pack(self, ctx, rng):
        n1, n2 = self.n1, self.n2
        lay = layout(n1, n2)
        wts = self.init_weights(rng)
        p = np.zeros(lay["p_size"])
        ts = ctx.ts
        if self.de_cutoff > 0:
            wc = 2 * np.pi * self.de_cutoff * ts
            dalpha = wc / (1.0 + wc)
        else:
            dalpha = 1.0
        p[NP.law], p[NP.n1], p[NP.n2] = self.law, n1, n2
        p[NP.S], p[NP.T], p[NP.k1], p[NP.k2], p[NP.ts] = self.S, self.T, self.k1, self.k2, ts
        p[NP.eps1], p[NP.eps_w], p[NP.eps_de] = self.eps1, self.eps_w, self.eps_de
        p[NP.bias] = self.bias_value(ctx)
        p[NP.self_ref] = 1.0 if self.self_ref else 0.0
        p[NP.de_alpha], p[NP.lam], p[NP.w_bound] = dalpha, self.lam, self.w_bound
        p[NP.nn1_command] = 0.0 if self.nn1_input == "deviation" else 1.0
        if self.law == Law.TRACKING:
            p[NP.gamma], p[NP.e0] = self.resolved_gamma(ctx), self.resolved_e0(ctx)
        p[NP.de_weight], p[NP.mu] = self.de_weight, self.mu
        p[NP.tanh] = TANH_MODES[self.tanh]
        # The normalised inputs are below 1 in magnitude (x / (max|x| + eps1),
        # w / (|w| + eps)), so the pre-activations are bounded by these sums: with the
        # paper's ranges (0.1, 0.2) by 0.3 and 0.4, where tanh is its rational branch.
        b1 = float(np.max(np.abs(wts["V"]) + np.abs(wts["v0"])))
        b2 = float(np.max(np.abs(wts["Vi"][0]) + np.abs(wts["Vi"][1]) + np.abs(wts["v0i"])))
        p[NP.small] = 1.0 if max(b1, b2) < SMALL * (1 - 1e-12) else 0.0
        p[NP.sigma] = self.sigma
        p[lay["V"]:lay["v0"]] = wts["V"]
        p[lay["v0"]:lay["Vi0"]] = wts["v0"]
        p[lay["Vi0"]:lay["Vi1"]] = wts["Vi"][0]
        p[lay["Vi1"]:lay["v0i"]] = wts["Vi"][1]
        p[lay["v0i"]:] = wts["v0i"]
        s = np.zeros(lay["s_size"])
        s[:n1] = wts["W"]
        s[n1:n1 + n2] = wts["Wi"]
        return p, s

    def estimates(self, cp, cs) -> dict:
        """The learned inverse at rest on either side: ``c + Wi^T tanh(+-Vi0 + v0i)``, the
        compensation NN2 gives for a normalised first input of +1 (``r + w_NN > 0``,
        upper edge) or -1 (lower edge) with ``de/dt = 0`` (libm tanh), and their
        midpoint."""
        n1, n2 = int(cp[NP.n1]), int(cp[NP.n2])
        lay = layout(n1, n2)
        vi0 = cp[lay["Vi0"]:lay["Vi1"]]
        v0i = cp[lay["v0i"]:lay["p_size"]]
        wi = cs[n1:n1 + n2]
        c = float(cp[NP.bias])
        up = c + float(wi @ np.tanh(vi0 + v0i))
        lo = c + float(wi @ np.tanh(-vi0 + v0i))
        return {"null_bias_estimate": 0.5 * (up + lo), "edge_lower_estimate": lo,
                "edge_upper_estimate": up}


@dataclass(frozen=True)
class NNSat(NNPaper):
    """Minimal correction 1: NN1 models the saturation part of the dead zone,
    ``tau_hat = x - W^T sigma`` (Selmic's D(u) = u - sat_d(u)); laws (15)-(16) unchanged,
    which makes (15) gradient descent on E^2/2."""

    name: ClassVar[str] = "nn-sat"
    law: ClassVar[int] = Law.SAT


@dataclass(frozen=True)
class NNSelmicLewis(NNPaper):
    """The tuning laws of Selmic & Lewis (2000), the paper's ref. [10], with the
    filtered tracking error ``rf = de/dt + lam e`` as the learning signal:
    ``dW = -S sigma' V (Wi^T sigma_i) rf - k1 S |rf| W``,
    ``dWi = T sigma_i rf (W^T sigma' V)/scale - k1 T |rf| Wi - k2 T |rf| ||Wi|| Wi``;
    NN1 models the saturation part as in ``nn-sat``."""

    name: ClassVar[str] = "nn-selmic-lewis"
    law: ClassVar[int] = Law.SELMIC


@dataclass(frozen=True)
class NNTracking(NNPaper):
    """Minimal correction 2: NN2 learns from the tracking error (the only signal here that
    carries plant information), by a normalised gradient law:
    ``dWi = gamma sigma_i eps / (|sigma_i|^2 + mu) - k2 T |eps| Wi`` with
    ``eps = (de_weight de/dt + e) / (1 + (e / e0)^2)`` (Selmic's NN2 law with NN1's
    slope replaced by the known sign of the dead zone's slope, D' >= 0; normalised so that
    w_NN moves at ``gamma eps`` whatever the random basis; the factor ``1/(1 + (e/e0)^2)``
    keeps large transient errors, where the dead zone does not matter, from winding the
    weights up).  NN1 and tau_hat as in ``nn-sat`` (a diagnostic only)."""

    name: ClassVar[str] = "nn-tracking"
    law: ClassVar[int] = Law.TRACKING


@dataclass(frozen=True)
class NNTrackingSigma(NNTracking):
    """``nn-tracking`` with a constant leakage (Ioannou's sigma-modification):
    ``dWi = ... - (k2 T |eps| + sigma) Wi``, ``sigma = 0.1 /s``.  Why: ``nn-tracking``'s
    leakage vanishes with the error, so the weight directions the tracking error does
    not see drift on long, rich references (docs/robustness.md).  ``sigma`` is set by
    time scales, not fitted: 1/sigma = 10 s is five times the 2 s plateaus of the pulse
    experiments, so a learned bias survives a hold, and the steady error it costs is
    ``sigma |w_NN| / gamma``, about 2e-4 for |w_NN| = 0.05."""

    name: ClassVar[str] = "nn-tracking-sigma"
    sigma: float = 0.1


NN_VARIANTS = (NNPaper, NNSat, NNSelmicLewis, NNTracking, NNTrackingSigma)
