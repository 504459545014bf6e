"""The host C compiler of the exports: one lookup for ``nnbc verify-c``
(:mod:`nnbc.export.sil`) and ``nnbc export-fmu`` (:mod:`nnbc.export.fmu.build`)."""

from __future__ import annotations

import os
import shutil

from nnbc.errors import NnbcError

#: What to install when no compiler is found (Debian/Ubuntu).
INSTALL = "apt-get install gcc"


def find_cc(cc: str | None = None, alternative: str | None = None) -> str:
    """The path of the C compiler ``cc``, else ``$CC``, else ``cc``.

    Raises
    ------
    NnbcError
        One line naming ``--cc``, the compiler looked for and what to install, then
        ``alternative`` if given (e.g. ``"export a source-only FMU with --no-binary"``).
    """
    name = cc or os.environ.get("CC") or "cc"
    path = shutil.which(name)
    if path is None:
        raise NnbcError(f"--cc: no C compiler {name!r} on PATH (install one: {INSTALL})"
                        + (f", or {alternative}" if alternative else ""))
    return path
