"""nnbc: neural-network null-bias compensation for electro-hydraulic flight-control actuators."""

import hashlib as _hashlib
import os as _os
import sys as _sys
from pathlib import Path as _Path

__version__ = "0.1.0"


def _set_numba_cache_dir() -> None:
    """Point numba's on-disk cache at a folder keyed by a hash of this package's sources.

    numba invalidates a cached function when *its own* file changes, not when a function
    it calls in another file does (the compiled loop inlines the plant, controller and
    compensator steps of four modules), so an edited package could run stale machine
    code.  Keying the folder on every source file makes any edit start a fresh cache.
    Left alone when the user set NUMBA_CACHE_DIR, or numba was imported before nnbc.
    """
    if "NUMBA_CACHE_DIR" in _os.environ or "numba" in _sys.modules:
        return
    h = _hashlib.sha1(__version__.encode())
    for p in sorted(_Path(__file__).parent.glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    base = _Path(_os.environ.get("XDG_CACHE_HOME") or _Path.home() / ".cache")
    folder = base / "nnbc" / f"numba-{h.hexdigest()[:16]}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    if _os.access(folder, _os.W_OK):
        _os.environ["NUMBA_CACHE_DIR"] = str(folder)


_set_numba_cache_dir()

# The compensator registry first: nnbc.nn and nnbc.baselines build on its base class and
# it imports them back for the dispatch (importing either module first stays safe).
from . import compensators as _compensators  # noqa: E402,F401
