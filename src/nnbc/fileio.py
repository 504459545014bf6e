"""Atomic file output: every file nnbc writes goes through a temporary file and a rename,
so an interrupted or failed run never leaves a half-written output; a command's output
folder is built as a whole in a temporary sibling and swapped in at the end
(:class:`OutputTransaction`, docs/outputs.md).  Files and folders get the permissions the
umask gives (0644 / 0755 under umask 022), not ``mkstemp``'s private 0600."""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

#: Called as ``hook(event, path)`` at every write point (``"write"`` before a file is
#: renamed into place, ``"commit"``/``"swap"`` in :class:`OutputTransaction`): the
#: interrupt tests raise ``KeyboardInterrupt`` from here.  ``None`` in normal use.
WRITE_HOOK = None


def _hook(event: str, path) -> None:
    if WRITE_HOOK is not None:
        WRITE_HOOK(event, path)


def umask() -> int:
    """The process umask (read without changing it where ``/proc`` tells it)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def file_mode() -> int:
    """Mode of a new file under the umask (0644 under 022)."""
    return 0o666 & ~umask()


def dir_mode() -> int:
    """Mode of a new folder under the umask (0755 under 022)."""
    return 0o777 & ~umask()


def _cannot_write(path, exc: OSError, flag: str | None):
    """The :class:`~nnbc.errors.InputError` for an output that cannot be written: it
    names ``path`` (the output the user asked for, not a temporary beside it) and the
    option ``flag`` it came from."""
    from nnbc.errors import InputError

    why = exc.strerror or type(exc).__name__
    return InputError(f"cannot write {path} ({why})", source=flag)


def _missing_folders(folder: Path) -> list[Path]:
    """``folder`` and its ancestors that do not exist yet, deepest first (the last
    one's parent is the nearest existing folder)."""
    missing = []
    p = folder
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing


def _make_parents(folder: Path) -> list[Path]:
    """``folder.mkdir(parents=True, exist_ok=True)``; returns the folders it created,
    deepest first (for :func:`_remove_empty` to undo)."""
    missing = _missing_folders(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return missing


def _remove_empty(folders) -> None:
    for d in folders:
        try:
            d.rmdir()
        except OSError:
            break


@contextmanager
def atomic_path(path, flag: str | None = None):
    """Yield a temporary path beside ``path``; on success rename it onto ``path`` (with
    the umask's permissions), on error or interrupt delete it (and the folders made for
    it).  If ``path`` cannot be written (its folder cannot be made, the temporary or the
    rename fails) the error is an :class:`~nnbc.errors.InputError` naming ``path`` and
    ``flag`` (e.g. ``"--out"``) instead of the temporary."""
    path = Path(path)
    tmp = None
    made = []
    done = False
    try:
        try:
            made = _make_parents(path.parent)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix or ".tmp",
                                       dir=path.parent)
            os.close(fd)
        except OSError as exc:
            raise _cannot_write(path, exc, flag) from None
        try:
            yield Path(tmp)
        except OSError as exc:
            if exc.filename is not None and os.fspath(exc.filename) == tmp:
                raise _cannot_write(path, exc, flag) from None
            raise
        try:
            os.chmod(tmp, file_mode())
            _hook("write", path)
            os.replace(tmp, path)
        except OSError as exc:
            raise _cannot_write(path, exc, flag) from None
        tmp = None
        done = True
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        if not done:
            _remove_empty(made)


def atomic_write_text(path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def atomic_write_bytes(path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def read_toml(path, what: str, error=ValueError, allow_empty: bool = True) -> dict:
    """Parse the TOML file ``path`` (a ``what``: "scenario", "sweep file"); every failure
    is one ``error`` naming the file: unreadable, empty (unless ``allow_empty``), not
    UTF-8, malformed."""
    import tomllib

    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror})") from None
    if not allow_empty and not raw.strip():
        raise error(f"{path}: empty {what}")
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise error(f"{path}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: malformed TOML: {exc}") from None


# ===================================================================== output folders
MANIFEST = "manifest.json"
_TMP = ".nnbc-tmp."
_OLD = ".nnbc-old."


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def check_out_dir(out, keep=(), flag: str = "--out") -> Path:
    """Check that ``out`` can receive a command's output folder: absent, empty, an
    earlier nnbc output (it has a ``manifest.json``), or holding only the entries in
    ``keep`` (a sweep's ``parts/``).  Anything else is refused with an
    :class:`~nnbc.errors.InputError` naming ``flag``, so a command never replaces a
    folder it did not write."""
    from nnbc.errors import InputError

    out = Path(out)
    if len(out.name.encode()) > 255:
        raise InputError(f"folder name of {len(out.name.encode())} bytes (at most 255)",
                         source=flag)
    if out.exists() or out.is_symlink():
        if not out.is_dir():
            raise InputError(f"{out} exists and is not a folder", source=flag)
        entries = {p.name for p in out.iterdir() if not (p / MANIFEST).is_file()}
        if entries and MANIFEST not in entries and not entries <= set(keep):
            raise InputError(f"{out} exists and is not an nnbc output folder (no "
                             f"{MANIFEST}); choose a new folder or empty this one",
                             source=flag)
    _probe_writable(out, flag)
    return out


def _probe_writable(out: Path, flag: str) -> None:
    """Refuse, before any work, an ``out`` whose folder cannot receive new entries
    (``/sys/x``, a read-only folder): make and remove an empty folder in the nearest
    existing ancestor, where the output's temporary will go."""
    missing = _missing_folders(out.parent)
    p = missing[-1].parent if missing else out.parent
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".nnbc-probe.", dir=p))
    except OSError as exc:
        raise _cannot_write(out, exc, flag) from None


def recover(out) -> None:
    """Finish what an interrupted swap left: restore the previous folder if the new one
    never arrived, and delete temporaries of processes that are gone."""
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        return
    import shutil

    for p in parent.glob(f".{out.name}{_OLD}*"):
        if not out.exists():
            os.rename(p, out)
        else:
            adopt(p, out)
            shutil.rmtree(p, ignore_errors=True)
    for p in parent.glob(f".{out.name}{_TMP}*"):
        try:
            pid = int(p.name[len(f".{out.name}{_TMP}"):].split(".")[0])
        except ValueError:
            continue
        if pid == os.getpid() or not _pid_alive(pid):
            shutil.rmtree(p, ignore_errors=True)


def adopt(old: Path, new: Path) -> list[str]:
    """Move into ``new`` the entries of the previous folder ``old`` that were not part of
    its run (not in its manifest): other commands' output folders nested in it (``nnbc
    run``'s ``nnbc-results/<name>`` inside ``reproduce``'s ``nnbc-results``) and files
    someone put there.  Returns their names."""
    import json

    listed = set()
    try:
        man = json.loads((old / MANIFEST).read_text(encoding="utf-8"))
        listed = {k.split("/")[0] for k in man.get("files", {})}
    except (OSError, ValueError, AttributeError):
        pass
    moved = []
    for p in sorted(old.iterdir()):
        if p.name == MANIFEST or p.name in listed or (new / p.name).exists():
            continue
        os.rename(p, new / p.name)
        moved.append(p.name)
    return moved


def _sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class OutputTransaction:
    """A command's output folder, built whole in a temporary sibling and swapped in.

    ::

        with OutputTransaction(out, "nnbc run paper.toml") as tx:
            write_everything(tx.path)   # the temporary folder
        # here ``out`` holds the new result (and its manifest.json), or, after an error
        # or Ctrl-C, still the previous one, untouched

    On success :meth:`commit` writes ``manifest.json`` (every file with its size and
    SHA-256), gives the tree the umask's permissions and swaps the folders with two
    renames while SIGINT is blocked; the previous folder is then deleted.  On an error or
    interrupt the temporary folder is deleted.  Temporaries left by a killed process are
    removed (and a half-done swap undone) the next time a command writes there.

    Parameters
    ----------
    out : path
        The final folder (checked by :func:`check_out_dir`).
    command : str
        Recorded in the manifest.
    keep : tuple of str
        Entries of the previous folder carried into the new one (hard links, else copies):
        a sweep's resume state ``parts/``.
    """

    def __init__(self, out, command: str = "", keep=(), flag: str = "--out"):
        self.out = check_out_dir(out, keep, flag)
        self.command = command
        self.keep = tuple(keep)
        self.flag = flag
        self.path: Path | None = None
        self.committed = False
        self._made: list[Path] = []

    def __enter__(self) -> "OutputTransaction":
        # An output that cannot be written is the user's input error (naming the flag
        # and the folder asked for, not the temporary): raised before any work is done.
        try:
            recover(self.out)
            parent = self.out.parent if str(self.out.parent) else Path(".")
            self._made = _make_parents(parent)
            self.path = Path(tempfile.mkdtemp(prefix=f".{self.out.name}{_TMP}{os.getpid()}.",
                                              dir=parent))
        except OSError as exc:
            _remove_empty(self._made)
            raise _cannot_write(self.out, exc, self.flag) from None
        return self

    def _carry(self) -> None:
        import shutil

        for name in self.keep:
            src = self.out / name
            dst = self.path / name
            if not src.exists() or dst.exists():
                continue
            if src.is_dir():
                try:
                    shutil.copytree(src, dst, copy_function=os.link)
                except OSError:
                    shutil.rmtree(dst, ignore_errors=True)
                    shutil.copytree(src, dst)
            else:
                shutil.copy2(src, dst)

    def manifest(self) -> dict:
        from nnbc import __version__

        files = {}
        for p in sorted(self.path.rglob("*")):
            if p.is_file() and p.name != MANIFEST:
                files[p.relative_to(self.path).as_posix()] = {"bytes": p.stat().st_size,
                                                              "sha256": _sha256(p)}
        return {"command": self.command, "nnbc": __version__, "files": files}

    def commit(self) -> None:
        """Write the manifest and swap the new folder in (see the class doc)."""
        import shutil
        import signal

        if self.committed:
            return
        try:
            self._carry()
            atomic_write_text(self.path / MANIFEST, to_json(self.manifest(), indent=1) + "\n")
            mode = dir_mode()
            for d in [self.path, *(p for p in self.path.rglob("*") if p.is_dir())]:
                os.chmod(d, mode)
        except OSError as exc:
            raise _cannot_write(self.out, exc, self.flag) from None
        _hook("commit", self.out)
        old = None
        blocked = hasattr(signal, "pthread_sigmask")
        if blocked:
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            try:
                if self.out.exists():
                    old = self.out.parent / f".{self.out.name}{_OLD}{os.getpid()}"
                    os.rename(self.out, old)
                _hook("swap", self.out)
                os.rename(self.path, self.out)
            except OSError as exc:
                raise _cannot_write(self.out, exc, self.flag) from None
            self.committed = True
            if old is not None:
                adopt(old, self.out)
        finally:
            if not self.committed and old is not None and not self.out.exists():
                os.rename(old, self.out)  # put the previous result back
                old = None
            if blocked:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def __exit__(self, exc_type, exc, tb):
        import shutil

        try:
            if exc_type is None:
                self.commit()
        finally:
            if not self.committed and self.path is not None:
                shutil.rmtree(self.path, ignore_errors=True)
                _remove_empty(self._made)
        return False


class PartStore:
    """Rows saved as they finish (resume state): one JSON-lines file per flushed batch in
    ``out/parts``, each written atomically, so an interrupt keeps every finished batch."""

    def __init__(self, out):
        self.dir = Path(out) / "parts"

    def load(self) -> dict:
        """``run_id -> row`` of every saved row."""
        import json

        rows = {}
        if not self.dir.is_dir():
            return rows
        for f in sorted(self.dir.glob("part-*.jsonl")):
            for line in f.read_text(encoding="utf-8").splitlines():
                if line.strip():
                    r = json.loads(line)
                    rows[r["run_id"]] = r
        return rows

    def write(self, rows: list[dict]) -> None:
        import json
        import time

        if not rows:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        os.chmod(self.dir, dir_mode())
        name = f"part-{time.time_ns():020d}-{os.getpid()}.jsonl"
        atomic_write_text(self.dir / name,
                          "".join(json.dumps(r, allow_nan=False) + "\n" for r in rows))


def strict_json_value(obj):
    """``obj`` with every non-finite float (Python or numpy, also inside nested dicts,
    lists and tuples) replaced by ``None``, numpy scalars and arrays made plain Python
    values; what JSON calls ``null`` there means "no value" (docs/outputs.md)."""
    import math

    import numpy as np

    if isinstance(obj, dict):
        return {k: strict_json_value(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json_value(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict_json_value(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def to_json(obj, **kw) -> str:
    """Strict JSON text of ``obj`` (``json.dumps(..., allow_nan=False)`` after
    :func:`strict_json_value`): never a bare ``NaN``/``Infinity``; keyword arguments go
    to ``json.dumps``."""
    import json

    return json.dumps(strict_json_value(obj), allow_nan=False, **kw)
