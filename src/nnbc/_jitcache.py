"""Keep numba's on-disk cache of nnbc consistent with the sources.

numba invalidates a cached function only when *its own* source file changes; a compiled
caller keeps an inlined copy of its callees (``kernels.loop.closed_loop`` inlines
``kernels.dispatch.comp_step`` and the steps), so after editing, pulling or merging a
kernel module the cached loop would silently run the old stages.  At import,
:func:`check` hashes every ``nnbc/kernels/*.py`` (every compiled function lives there,
and nothing else: editing a docstring elsewhere costs no recompilation) and, if the hash
differs from the one stamped in the cache folder, deletes the kernels' cache files there
(``*.nbi``, ``*.nbc``): the next call recompiles (cold start) and the stamp is renewed.
Unwritable folders are left alone.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

STAMP = "nnbc-sources.sha256"


def _source_hash(pkg: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(pkg.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _cache_dirs(pkg: Path) -> list[Path]:
    dirs = [pkg / "__pycache__"]
    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:
        # numba mirrors the source folder's absolute path below NUMBA_CACHE_DIR
        dirs.append(Path(root) / str(pkg.resolve()).lstrip(os.sep))
    return dirs


def check() -> None:
    """Drop the numba caches of nnbc.kernels when the kernels' sources changed since they
    were built (a stamp file holds the sources' hash)."""
    pkg = Path(__file__).resolve().parent / "kernels"
    try:
        digest = _source_hash(pkg)
    except OSError:
        return
    for d in _cache_dirs(pkg):
        stamp = d / STAMP
        try:
            if stamp.is_file() and stamp.read_text().strip() == digest:
                continue
            if not d.is_dir():
                if d == pkg / "__pycache__":
                    continue
                d.mkdir(parents=True, exist_ok=True)
            for f in list(d.glob("*.nbi")) + list(d.glob("*.nbc")):
                f.unlink(missing_ok=True)
            tmp = d / f".{STAMP}.{os.getpid()}"
            tmp.write_text(digest + "\n")
            os.replace(tmp, stamp)
        except OSError:
            continue


check()  # at import, before any cached kernel is loaded (numba loads them on first call)
