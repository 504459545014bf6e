from nnbc.cli import entry

entry()
