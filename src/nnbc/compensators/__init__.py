"""Null-bias compensators: what turns the lead output ``r`` into the EHSV command ``u``.

Every compensator is a frozen dataclass (its options, validated, with defaults) whose
:meth:`~nnbc.compensators.base.Compensator.pack` returns the parameters and the initial
state of its compiled step in :mod:`nnbc.kernels`.  Importing this package registers
every compensator in :data:`COMPENSATORS` (in this order: classical, baselines, NN).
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
from nnbc.compensators.zone import NNZone

__all__ = ["COMPENSATORS", "Compensator", "Context", "make_compensator", "ConstantBias",
           "LeadIntegral", "LeadIntegralGated", "AdaptiveInverse", "OracleInverse",
           "NN_VARIANTS", "NNPaper", "NNSat", "NNSelmicLewis", "NNTracking", "NNTrackingSigma",
           "NNZone"]
