"""SIGINT, SIGTERM and SIGHUP alike (docs/outputs.md, "Signals").

:func:`install` makes the three signals raise :class:`Terminated` (a
``KeyboardInterrupt``, so every ``except KeyboardInterrupt`` / ``finally`` that cleans up
after Ctrl-C also cleans up after ``timeout``'s SIGTERM or a closed terminal's SIGHUP).
Only the first signal raises: a second one while the command cleans up (deleting its
temporary folder, stopping its workers) is noted and ignored, so the clean-up cannot be
cut short into a traceback; a third ends the process at once (``os._exit``) for a
clean-up that hangs.  The command then exits with status ``128 + signal number`` (130,
143, 129).
"""

from __future__ import annotations

import os
import signal
import threading

#: The signals handled as an interrupt.
SIGNALS = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP"))
                if s is not None)


class Terminated(KeyboardInterrupt):
    """Raised by the first of :data:`SIGNALS`; ``signum`` says which."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signum)
        self.signum = int(signum)


_received: int | None = None
_count = 0


def received() -> int | None:
    """The number of the first signal received since :func:`install` (None: none)."""
    return _received


def _handler(signum, frame):
    global _received, _count
    _count += 1
    if _received is None:
        _received = signum
        raise Terminated(signum)
    if _count >= 3:  # the clean-up hangs: end now (the next command recovers, fileio)
        os._exit(128 + _received)


def install() -> dict | None:
    """Handle :data:`SIGNALS` as an interrupt; returns the previous handlers (for
    :func:`restore`), or None outside the main thread (where signals cannot be set)."""
    global _received, _count
    if threading.current_thread() is not threading.main_thread():
        return None
    _received, _count = None, 0
    old = {}
    for s in SIGNALS:
        old[s] = signal.signal(s, _handler)
    return old


def restore(old: dict | None) -> None:
    """Put back the signal handlers ``install`` replaced."""
    if not old:
        return
    for s, h in old.items():
        signal.signal(s, h if h is not None else signal.SIG_DFL)


def status(exc: BaseException) -> int:
    """The exit status of an interrupt: 128 + the signal number (130 for Ctrl-C)."""
    return 128 + getattr(exc, "signum", _received or signal.SIGINT)


def name(signum: int) -> str:
    """The name of signal ``signum`` (``SIGTERM``), or ``signal N`` for an unknown one."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def calm() -> None:
    """From here on the handled signals are noted, not raised (the command is already
    stopping: its clean-up and its last line must not be cut by a second Ctrl-C)."""
    global _received
    if _received is None:
        _received = signal.SIGINT
