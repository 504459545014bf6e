"""Export of one loop's controller to C (``nnbc export-c``) and its software-in-the-loop
verification against the compiled Python kernels (``nnbc verify-c``).

:mod:`nnbc.export.c` generates the C99 library (:func:`nnbc.export.c.generate`),
translated from the kernel stages by :mod:`nnbc.export.translate` with one entry per
kernel kind in :mod:`nnbc.export.kinds` and the C frame in ``templates/``;
:mod:`nnbc.export.sil` compiles it with the host compiler and closes the loop with
nnbc's plant; :mod:`nnbc.export.pil` builds it for Cortex-M and runs it under QEMU.
Layer: beside :mod:`nnbc.studies` (imports kernels, compensators, sim and the top-level
utilities only; a scenario object is passed in).  See docs/embedded.md.
"""
