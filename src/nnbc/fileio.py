"""Atomic file output: every file nnbc writes goes through a temporary file and a rename,
so an interrupted or failed run never leaves a half-written output; a command's output
folder is built as a whole in a temporary sibling and swapped in at the end
(:class:`OutputTransaction`, docs/outputs.md).  Files and folders get the permissions the
umask gives (0644 / 0755 under umask 022), not ``mkstemp``'s private 0600."""

from __future__ import annotations

import errno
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
    if _full_disk(exc):
        free = disk_free(path)
        if free is not None:
            why += f", {_mb(free)} free"
    return InputError(f"cannot write {path} ({why})", source=flag)


def _mb(nbytes: float) -> str:
    return f"{nbytes / 1e6:.3g} MB"


def disk_free(path) -> float | None:
    """Free bytes on the file system that holds ``path`` (its nearest existing folder);
    None if that cannot be told."""
    import shutil

    p = Path(path)
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return float(shutil.disk_usage(p).free)
    except OSError:
        return None


#: Free space [bytes] a command needs at least, beyond its estimate (the manifest, the
#: temporaries of the atomic writes).
MIN_FREE = 5e6


def check_free_space(path, need: float, flag: str | None = "--out") -> None:
    """Refuse, before any work, an output of about ``need`` bytes where the disk has not
    that much free (one :class:`~nnbc.errors.InputError` naming the path and ``flag``)."""
    from nnbc.errors import InputError

    free = disk_free(path)
    need = float(need) + MIN_FREE
    if free is not None and free < need:
        raise InputError(f"cannot write {path}: about {_mb(need)} needed, {_mb(free)} free "
                         "on its disk; free some space or choose another folder", source=flag)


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


#: errno values of a full disk or quota: reported with the path, never a bare [Errno 28]
_FULL = {errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC), errno.EFBIG}


def _full_disk(exc: BaseException) -> bool:
    return isinstance(exc, OSError) and exc.errno in _FULL


def _full(exc: OSError, path) -> OSError:
    """The full-disk error ``exc`` about ``path`` (not the temporary beside it)."""
    return OSError(exc.errno, exc.strerror or os.strerror(exc.errno), str(path))


def real_target(path) -> Path:
    """``path`` with a symlink as its last component replaced by what it points to (nnbc
    writes into a symlinked output, never replaces the link, docs/outputs.md)."""
    path = Path(path)
    if path.is_symlink():
        return Path(os.path.realpath(path))
    return path


@contextmanager
def atomic_path(path, flag: str | None = None):
    """Yield a temporary path beside ``path``; on success rename it onto ``path`` (with
    the umask's permissions), on error or interrupt delete it (and the folders made for
    it).  If ``path`` cannot be written (its folder cannot be made, the temporary or the
    rename fails, the disk is full) the error is an :class:`~nnbc.errors.InputError`
    naming ``path`` and ``flag`` (e.g. ``"--out"``) instead of the temporary.  A symlink
    ``path`` is written through: its target gets the new file, the link stays."""
    path = real_target(path)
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
            if _full_disk(exc) and flag is None:
                # inside an output transaction: it reports the folder asked for
                raise _full(exc, path) from None
            if _full_disk(exc) or (exc.filename is not None
                                   and os.fspath(exc.filename) == tmp):
                raise _cannot_write(path, exc, flag) from None
            raise
        try:
            os.chmod(tmp, file_mode())
            _hook("write", path)
            os.replace(tmp, path)
        except OSError as exc:
            if _full_disk(exc) and flag is None:
                raise _full(exc, path) from None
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
    """Write ``text`` (UTF-8) to ``path`` atomically: a reader sees the old file or the
    whole new one."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: a reader sees the old file or the whole new
    one."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def read_toml(path, what: str, error=ValueError, allow_empty: bool = True) -> dict:
    """Parse the TOML file ``path`` (a ``what``: "scenario", "sweep file"); every failure
    is one ``error`` naming the file: unreadable, empty (unless ``allow_empty``), not
    UTF-8, malformed.  A UTF-8 byte-order mark (Windows editors save one) is accepted."""
    import tomllib

    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror})") from None
    if not allow_empty and not raw.removeprefix(b"\xef\xbb\xbf").strip():
        raise error(f"{path}: empty {what}")
    try:
        return tomllib.loads(raw.decode("utf-8-sig"))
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


_LOCK = ".nnbc-lock"


def _own_entry(name: str) -> bool:
    """A hidden entry nnbc itself puts beside an output (its lock, temporary, old copy)."""
    return name.startswith(".") and (name.endswith(_LOCK) or _TMP in name or _OLD in name)


def check_out_dir(out, keep=(), flag: str = "--out", *, lock: bool = True,
                  need: float = 0.0, command: str | None = None) -> Path:
    """Check that ``out`` can receive a command's output folder, before any work: absent,
    empty, an earlier nnbc output (it has a ``manifest.json``), or holding only the
    entries in ``keep`` (a sweep's ``parts/``); not a mount point; on a disk with
    ``need`` bytes (and :data:`MIN_FREE`) free; writable; and no other nnbc writing it.
    Anything else is refused with an :class:`~nnbc.errors.InputError` naming ``flag``,
    so a command never replaces a folder it did not write.

    A symlink ``out`` is followed: the output goes to its target and the link stays
    (the returned path is the target).  With ``lock`` the folder's lock is taken
    (:func:`claim`) and held by this process until :func:`release_locks` (the command
    line's end) or its exit; a second nnbc writing the same folder is refused."""
    from nnbc.errors import InputError

    if not str(out):
        raise InputError("empty path", source=flag)
    out = Path(out)
    if len(out.name.encode()) > 255:
        raise InputError(f"folder name of {len(out.name.encode())} bytes (at most 255)",
                         source=flag)
    if out.is_symlink():
        target = real_target(out)
        if target.exists() and not target.is_dir():
            raise InputError(f"{out} is a symlink to {target}, which is not a folder",
                             source=flag)
        out = target
    if out.exists():
        if not out.is_dir():
            raise InputError(f"{out} exists and is not a folder", source=flag)
        if os.path.ismount(out):
            raise InputError(f"{out} is a mount point: nnbc builds an output folder beside "
                             "it and swaps it in whole, which cannot replace a mount point; "
                             f"use a folder inside it (--out {out / 'results'})", source=flag)
        entries = {p.name for p in out.iterdir()
                   if not _own_entry(p.name) and not (p / MANIFEST).is_file()}
        if entries and MANIFEST not in entries and not entries <= set(keep):
            raise InputError(f"{out} exists and is not an nnbc output folder (no "
                             f"{MANIFEST}); choose a new folder or empty this one",
                             source=flag)
    _probe_writable(out, flag)
    check_free_space(out, need, flag)
    if lock:
        claim(out, flag=flag, command=command)
    return out


def check_out_file(path, flag: str = "--out", *, force: bool = False, need: float = 0.0,
                   command: str | None = None, lock: bool = True) -> Path:
    """Check a single-file output (``design-lead``'s ``bode.png``, ``export-fmu``'s
    ``.fmu``) before any work: not a folder, writable, ``need`` bytes free, no other nnbc
    writing it, and, unless ``force``, not an existing file nnbc did not write
    (:func:`written_by_nnbc`).  A symlink is followed (its target is returned and gets
    the file; the link stays)."""
    from nnbc.errors import InputError

    if not str(path):
        raise InputError("empty path", source=flag)
    path = real_target(path)
    if path.is_dir():
        raise InputError(f"{path} is a folder", source=flag)
    if path.exists() and not force and not written_by_nnbc(path):
        raise InputError(f"{path} exists and was not written by nnbc; choose another name, "
                         "or --force to replace it", source=flag)
    _probe_writable(path, flag)
    check_free_space(path, need, flag)
    if lock:
        claim(path, flag=flag, command=command)
    return path


# ------------------------------------------------------------------ what nnbc wrote
#: The ``Software`` text of the PNG files nnbc writes as single files (its mark).
PNG_SOFTWARE = "nnbc"


def png_metadata() -> dict:
    """``savefig(metadata=...)`` of a PNG nnbc writes: its mark (:func:`written_by_nnbc`)."""
    from nnbc import __version__

    return {"Software": f"{PNG_SOFTWARE} {__version__}"}


def _png_texts(path: Path) -> dict:
    out = {}
    with open(path, "rb") as f:
        if f.read(8) != b"\x89PNG\r\n\x1a\n":
            return out
        while True:
            head = f.read(8)
            if len(head) < 8:
                break
            n, kind = int.from_bytes(head[:4], "big"), head[4:]
            if kind == b"IEND":
                break
            if kind == b"tEXt" and n < 1 << 16:
                key, _, val = f.read(n).partition(b"\0")
                out[key.decode("latin-1")] = val.decode("latin-1")
                f.seek(4, 1)
            else:
                f.seek(n + 4, 1)
    return out


def _fmu_tool(path: Path) -> str:
    import re
    import zipfile

    with zipfile.ZipFile(path) as zf:
        head = zf.read("modelDescription.xml")[:4096].decode("utf-8", "replace")
    m = re.search(r'generationTool\s*=\s*"([^"]*)"', head)
    return m.group(1) if m else ""


def written_by_nnbc(path) -> bool:
    """Whether the existing file ``path`` carries nnbc's mark: a PNG whose ``Software``
    text is nnbc's (:func:`png_metadata`), an FMU whose ``generationTool`` is nnbc, a
    ``verify-c`` report (``# SIL verification`` / its JSON).  Anything unreadable or
    unmarked is the user's."""
    import json

    path = Path(path)
    suffix = path.suffix.lower()
    try:
        if suffix == ".png":
            return _png_texts(path).get("Software", "").split(" ")[0] == PNG_SOFTWARE
        if suffix == ".fmu":
            return _fmu_tool(path).split(" ")[0] == "nnbc"
        if suffix == ".md":
            with open(path, encoding="utf-8") as f:
                return f.readline().startswith("# SIL verification:")
        if suffix == ".json":
            doc = json.loads(path.read_text(encoding="utf-8"))
            return isinstance(doc, dict) and {"export", "compiler", "experiments"} <= set(doc)
    except (OSError, ValueError, KeyError, UnicodeDecodeError, Exception):
        return False
    return False


# ------------------------------------------------------------------ one writer per output
_HELD: dict = {}


class Busy(Exception):
    """Another process holds the lock."""
    pass


def lock_path(out) -> Path:
    """The lock file of the output ``out``: ``.NAME.nnbc-lock`` beside it."""
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    return parent / f".{out.name}{_LOCK}"


def _lock_key(out) -> str:
    p = lock_path(out)
    return os.path.join(os.path.realpath(p.parent), p.name)


def _holder(path: Path) -> str:
    """Who holds the lock file ``path``: its PID and command.  The holder writes them
    just after it takes the lock, so an empty file is read again for up to a second."""
    import json
    import time

    for _ in range(20):
        try:
            text = path.read_text(encoding="utf-8")
            if not text.strip():
                time.sleep(0.05)
                continue
            info = json.loads(text)
            return f"PID {int(info['pid'])}: {info.get('command') or 'nnbc'}"
        except (OSError, ValueError, KeyError, TypeError):
            time.sleep(0.05)
    return "another nnbc process"


def claim(out, flag: str | None = "--out", command: str | None = None) -> None:
    """Take the lock of the output ``out`` (a folder or a single file) for this process:
    ``.NAME.nnbc-lock`` beside it, holding an ``flock`` and the holder's PID and command.
    A lock of another live process is refused with one
    :class:`~nnbc.errors.InputError` naming the holder; a lock file whose holder is
    gone (killed, power loss) is taken over (the kernel released its ``flock``).
    Taking a lock this process holds already only counts it (:func:`release`)."""
    import fcntl
    import json
    import sys
    import time

    from nnbc.errors import InputError

    key = _lock_key(out)
    if key in _HELD:
        _HELD[key]["count"] += 1
        return
    path = Path(key)
    made = []
    try:
        made = _make_parents(path.parent)
        for _ in range(20):
            fd = os.open(path, os.O_RDWR | os.O_CREAT, file_mode())
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                _remove_empty(made)
                raise InputError(f"{out} is being written by another nnbc ({_holder(path)}); "
                                 "wait for it to finish or choose another folder",
                                 source=flag) from None
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the file was replaced while we waited for it: try again
            time.sleep(0.01)
        else:  # pragma: no cover - a lock file replaced 20 times in a row
            raise InputError(f"{out}: cannot take its lock {path}", source=flag)
        cmd = command or "nnbc " + " ".join(sys.argv[1:])
        os.ftruncate(fd, 0)
        os.write(fd, (json.dumps({"pid": os.getpid(), "command": cmd,
                                  "since": time.strftime("%Y-%m-%d %H:%M:%S")}) + "\n").encode())
    except OSError as exc:
        _remove_empty(made)
        raise _cannot_write(out, exc, flag) from None
    _HELD[key] = {"fd": fd, "count": 1, "path": path, "made": made}


def release(out) -> None:
    """Undo one :func:`claim` of ``out``; the last removes the lock file."""
    key = _lock_key(out)
    held = _HELD.get(key)
    if held is None:
        return
    held["count"] -= 1
    if held["count"] <= 0:
        _drop(key)


def _drop(key: str) -> None:
    held = _HELD.pop(key, None)
    if held is None:
        return
    try:
        os.unlink(held["path"])  # before the close: a waiting process retries (claim)
    except OSError:
        pass
    try:
        os.close(held["fd"])
    except OSError:
        pass
    _remove_empty(held["made"])


def release_locks() -> None:
    """Release every output lock this process holds (the end of a command)."""
    for key in list(_HELD):
        _drop(key)


def held_locks() -> list[str]:
    """The lock files this process holds (sorted)."""
    return sorted(_HELD)


import atexit  # noqa: E402

atexit.register(release_locks)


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
    renames while SIGINT, SIGTERM and SIGHUP are blocked; the previous folder is then
    deleted.  On an error or interrupt the temporary folder is deleted.  Temporaries left
    by a killed process are removed (and a half-done swap undone) the next time a command
    writes there.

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

    def __init__(self, out, command: str = "", keep=(), flag: str = "--out",
                 need: float = 0.0):
        self.out = check_out_dir(out, keep, flag, lock=False, need=need)
        claim(self.out, flag=flag, command=command)  # released at __exit__
        self._claimed = True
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
            return self._enter()
        except BaseException:
            self._unclaim()
            raise

    def _unclaim(self) -> None:
        if self._claimed:
            self._claimed = False
            release(self.out)

    def _enter(self) -> "OutputTransaction":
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
        """The manifest of the folder being built: nnbc's version, the command and each
        file's size and SHA-256."""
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
        stops = {getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                 if hasattr(signal, n)}
        if blocked:
            signal.pthread_sigmask(signal.SIG_BLOCK, stops)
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
                signal.pthread_sigmask(signal.SIG_UNBLOCK, stops)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def __exit__(self, exc_type, exc, tb):
        import shutil

        try:
            if exc_type is None:
                self.commit()
            elif _full_disk(exc):
                raise _cannot_write(self.out, exc, self.flag) from None
        finally:
            try:
                if not self.committed and self.path is not None:
                    shutil.rmtree(self.path, ignore_errors=True)
                    _remove_empty(self._made)
            finally:
                self._unclaim()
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
        """Append ``rows`` as one new part file (written atomically; nothing for no
        rows)."""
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
