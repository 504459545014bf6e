"""Compiled kernels: every ``numba.njit`` function of nnbc, and nothing else.

Plain functions over floats and arrays; nothing here imports from the rest of nnbc.
"""
