"""Atomic file output: every file nnbc writes goes through a temporary file and a rename,
so an interrupted or failed run never leaves a half-written output."""

from __future__ import annotations

import os
import secrets
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success rename it onto ``path``,
    on error delete it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:  # like mkstemp, but mode 0o666 less the umask (mkstemp makes 0o600)
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}{path.suffix or '.tmp'}"
        try:
            os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
            break
        except FileExistsError:
            continue
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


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
