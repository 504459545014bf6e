"""Export of one loop's controller to C (``nnbc export-c``) and its software-in-the-loop
verification against the compiled Python kernels (``nnbc verify-c``).

:mod:`nnbc.export.c` generates the C99 library (:func:`nnbc.export.c.generate`),
:mod:`nnbc.export.sil` compiles it with the host compiler and closes the loop with
nnbc's plant.  Layer: the same as :mod:`nnbc.studies` (imports model, compensators, sim,
studies.scenario).  See docs/embedded.md.
"""
