"""Every integer code of the compiled kernels, defined once.

The compiled loops, the compensator configurations, the results, the reports, the C
export and the FMUs all read these enums; nothing else spells a code.  ``IntEnum`` members
compile to integer constants in numba, so a kernel compares ``kind == Kind.ZONE`` at no
cost, and a code returned by a kernel compares equal to its member in Python.

* :class:`Fault` -- why a run (or an exported controller) stopped or degraded;
* :class:`Kind` -- which compensator step a loop runs;
* :class:`InputNL`, :class:`OutputNL` -- the Hammerstein-Wiener blocks' nonlinearities;
* :class:`Law` -- the tuning laws of the NN compensators;
* :class:`Tanh` -- the tanh of the NN compensators' hidden layers.
"""

from __future__ import annotations

import enum


class Fault(enum.IntEnum):
    """Why a run stopped early: the codes the compiled loops and steps return (the C
    export latches the same codes, ``NNBC_FAULT_<NAME>``)."""

    NONE = 0       #: no fault: the run is complete
    COMMAND = 1    #: non-finite EHSV command
    POSITION = 2   #: non-finite (or, in the C export, out-of-range) position or reference
    WEIGHTS = 3    #: a weight norm beyond its bound (divergence of a learning law)
    STATE = 4      #: non-finite compensator state

    @property
    def description(self) -> str:
        """One line for reports ("" for :attr:`NONE`)."""
        return FAULT_TEXT[self]


#: :class:`Fault` -> the description the reports print.
FAULT_TEXT = {
    Fault.NONE: "",
    Fault.COMMAND: "non-finite EHSV command",
    Fault.POSITION: "non-finite position",
    Fault.WEIGHTS: "weight norm beyond bound",
    Fault.STATE: "non-finite compensator state",
}


class Kind(enum.IntEnum):
    """The compensator step a loop runs (``LoopSettings.kind``; each
    :class:`~nnbc.compensators.base.Compensator` subclass names its own)."""

    CONSTANT_BIAS = 0   #: ``classical.constant_bias_step``
    LEAD_INTEGRAL = 1   #: ``classical.lead_integral_step``
    NN = 2              #: ``nn.nn_step`` (every law of :class:`Law`)
    ORACLE = 3          #: ``baselines.oracle_step`` (reads the true edges)
    ADAPTIVE = 4        #: ``baselines.adaptive_step``
    ZONE = 5            #: ``zone.zone_step`` (nn-zone)


class _Spelled:
    """A member's name as model files, scenarios and options spell it: lower case, ``-``
    for ``_`` (``InputNL.DEADZONE_PRINTED.spelled == "deadzone-printed"``)."""

    @property
    def spelled(self) -> str:
        """The name in model files, scenarios and options."""
        return self.name.lower().replace("_", "-")


class InputNL(_Spelled, enum.IntEnum):
    """Input nonlinearity of a Hammerstein-Wiener model (``PlantArrays.in_kind``); the
    model files spell a member in lower case with ``-`` (``"deadzone-printed"``)."""

    NONE = 0               #: ``w = u``
    DEADZONE = 1           #: eq. (1), continuous reading (``plant.eq1_dead_zone``)
    DEADZONE_PRINTED = 2   #: eq. (1) as printed (``plant.eq1_dead_zone_printed``)
    SATURATION = 3         #: ``clip(u, par[0], par[1])``
    PWL = 4                #: piecewise linear (``plant._pwl``)
    POLY = 5               #: polynomial, highest power first (``plant._horner``)


class OutputNL(_Spelled, enum.IntEnum):
    """Output nonlinearity of a Hammerstein-Wiener model (``PlantArrays.out_kind``)."""

    NONE = 0   #: ``y = x``
    POLY = 1   #: eq. (3), a polynomial, highest power first
    PWL = 2    #: piecewise linear


class Law(enum.IntEnum):
    """Tuning laws of the NN compensators (``NNSettings.law``)."""

    PAPER = 0      #: (15), (16) as printed, tau_hat = W^T sigma
    SAT = 1        #: (15), (16) as printed, tau_hat = x - W^T sigma (NN1: saturation part)
    SELMIC = 2     #: Selmic & Lewis (2000) laws with the filtered tracking error
    TRACKING = 3   #: NN2 driven by the filtered tracking error, NN1 as in SAT


class Tanh(_Spelled, enum.IntEnum):
    """The hidden layers' tanh (``NNSettings.tanh``); a compensator option spells a member
    in lower case (``tanh = "fast"``)."""

    FAST = 0   #: ``fasttanh.tanh``, branch-free, vectorised (``tanh_small`` if ``small``)
    LIBM = 1   #: the C library's tanh
