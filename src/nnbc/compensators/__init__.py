"""Null-bias compensators: what turns the lead output ``r`` into the EHSV command ``u``.

Every compensator is a frozen dataclass (its options, validated, with defaults) whose
:meth:`~nnbc.compensators.base.Compensator.pack` returns the parameters and the initial
state of its compiled step in :mod:`nnbc.kernels`.  Importing this package registers
every compensator in :data:`COMPENSATORS`; the built-in ones come first, in the order of
:data:`BUILT_IN` (the order of every table and figure), whatever the order of the imports.
"""

from nnbc.compensators.base import COMPENSATORS, Compensator, Context, make_compensator
from nnbc.compensators.baselines import AdaptiveInverse, OracleInverse
from nnbc.compensators.classical import ConstantBias, LeadIntegral, LeadIntegralGated
from nnbc.compensators.nn import (
    NN_VARIANTS,
    NNPaper,
    NNSat,
    NNSelmicLewis,
    NNTracking,
    NNTrackingSigma,
)
from nnbc.compensators.null import NNNull
from nnbc.compensators.zone import NNZone

#: The built-in compensators, in the order of the reports.
BUILT_IN = (ConstantBias, LeadIntegral, LeadIntegralGated, OracleInverse, AdaptiveInverse,
            *NN_VARIANTS, NNZone, NNNull)


def _order_registry() -> None:
    others = {k: v for k, v in COMPENSATORS.items() if v not in BUILT_IN}
    COMPENSATORS.clear()
    COMPENSATORS.update({c.name: c for c in BUILT_IN})
    COMPENSATORS.update(others)


_order_registry()

__all__ = ["BUILT_IN", "COMPENSATORS", "Compensator", "Context", "make_compensator", "ConstantBias",
           "LeadIntegral", "LeadIntegralGated", "AdaptiveInverse", "OracleInverse",
           "NN_VARIANTS", "NNPaper", "NNSat", "NNSelmicLewis", "NNTracking", "NNTrackingSigma",
           "NNZone", "NNNull"]
