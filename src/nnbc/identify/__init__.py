"""Hammerstein-Wiener identification from test data."""

from nnbc.identify.core import *  # noqa: F401,F403
