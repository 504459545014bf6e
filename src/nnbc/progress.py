"""Progress lines on stderr: ``\\r`` updates on a terminal, plain lines otherwise.

The ETA weighs each unit of work by its size (samples simulated), not by its count, so a
10-minute flight run after a hundred 8 s pulses does not read "ETA 0.5 s".  The rate is
measured from the first finished unit on, so the start-up before it (numba compiling or
loading its cache, worker processes starting: tens of seconds on a cold first run) does
not inflate the estimate; the ETA is given once ``MIN_ETA_SECONDS`` have passed since.
On a terminal the line is redrawn at most every ``TTY_EVERY`` s; into a file (or a pipe)
a line is written every ``FILE_EVERY`` s and at the end, so a log stays readable.
"""

from __future__ import annotations

import sys
import time

TTY_EVERY = 0.2
FILE_EVERY = 10.0
MIN_ETA_SECONDS = 1.0


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def fmt_seconds(s: float) -> str:
    """A duration for a progress line: seconds, minutes or hours."""
    if s < 90:
        return f"{s:.0f} s" if s >= 10 else f"{s:.1f} s"
    if s < 5400:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


class Progress:
    """``total`` units of work (any weights); :meth:`advance` adds done work.

    Parameters
    ----------
    total : float
        The total work (e.g. samples over all runs).
    label : str
        Prefix of the line (``"run"``, ``"robustness"``).
    enabled : bool
        False: silent.
    stream : file, optional
        Default ``sys.stderr``.
    runs : int, optional
        Number of runs, shown as ``i/runs``.
    """

    def __init__(self, total: float, label: str, enabled: bool = True, stream=None,
                 runs: int | None = None):
        self.total = float(total)
        self.label = label
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.tty = _isatty(self.stream)
        self.runs = runs
        self.i = 0
        self.done_work = 0.0
        self.t0 = time.perf_counter()
        self._last = -1e9
        self._drawn = False
        self._first = None  # (time, done work) at the first advance: the end of start-up

    def line(self, what: str = "") -> str:
        """The progress line: done/total, elapsed time and an ETA once the rate is known."""
        now = time.perf_counter()
        el = now - self.t0
        frac = self.done_work / self.total if self.total > 0 else 1.0
        eta = ""
        if self._first is not None and 0 < frac < 1:
            t1, w1 = self._first
            if now - t1 >= MIN_ETA_SECONDS and self.done_work > w1:
                rate = (self.done_work - w1) / (now - t1)
                eta = f", ETA {fmt_seconds((self.total - self.done_work) / rate)}"
        count = f" {self.i}/{self.runs}" if self.runs else ""
        what = f" ({what})" if what else ""
        return f"  {self.label}{count} {100 * frac:3.0f} %{what}  {fmt_seconds(el)} elapsed{eta}"

    def advance(self, work: float, n: int = 1, what: str = "") -> None:
        """Count ``n`` finished items of ``work`` units and redraw the line when due."""
        self.i += n
        self.done_work += work
        if self._first is None:
            self._first = (time.perf_counter(), self.done_work)
        if not self.enabled:
            return
        now = time.perf_counter()
        every = TTY_EVERY if self.tty else FILE_EVERY
        if now - self._last < every and self.done_work < self.total:
            return
        self._last = now
        text = self.line(what)
        if self.tty:
            self.stream.write("\r" + text + " \x1b[K")
            self._drawn = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def note(self, text: str) -> None:
        """A line of its own (a phase starts: "drawing figures")."""
        if not self.enabled:
            return
        if self._drawn:
            self.stream.write("\n")
            self._drawn = False
        self.stream.write(f"  {text}\n")
        self.stream.flush()

    def done(self) -> None:
        """End the progress line (a newline if one was drawn)."""
        if self.enabled and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False
