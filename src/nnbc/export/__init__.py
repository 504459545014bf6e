"""Exports of nnbc's models and controllers to other tools (C code, FMI units)."""
