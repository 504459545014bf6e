"""nnbc: neural-network null-bias compensation for electro-hydraulic flight-control actuators."""

__version__ = "0.1.0"

# Before any compiled kernel is loaded: drop numba caches built from older sources.
from . import _jitcache  # noqa: E402,F401

# The compensator registry first: nnbc.nn and nnbc.baselines build on its base class and
# it imports them back for the dispatch (importing either module first stays safe).
from . import compensators as _compensators  # noqa: E402,F401
