"""nnbc: neural-network null-bias compensation for electro-hydraulic flight-control actuators."""

__version__ = "0.1.0"
