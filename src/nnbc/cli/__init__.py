"""Command line: one parser, one error boundary."""

from nnbc.cli.main import entry, main

__all__ = ["entry", "main"]
