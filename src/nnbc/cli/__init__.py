"""Command line: one parser, one error boundary."""

from nnbc.cli.main import main

__all__ = ["main"]
