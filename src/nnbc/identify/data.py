"""Reading identification data: ``.csv`` (header row), ``.mat`` (``scipy.io.loadmat``),
``.npz``; estimation/validation experiments.

Every problem is one :class:`~nnbc.errors.InputError` line naming the file and the
column (and, for bad values, the sample index and the CSV line).

A file's time column (``--time COL``; by default a column/variable named ``t``,
``time`` or ``time_s``) must increase strictly, and its steps must equal the sample time
(:func:`nnbc.timecolumn.check_time`): a gap, a dropped sample or a wrong ``--ts`` is an
error (a warning with ``strict=False``, ``--no-strict``).  Without a time column the
samples are taken as spaced by the sample time, unchecked.  CSV: a blank line between
data rows, a row with another number of fields than the header and a requested column
named twice in the header are errors; blank lines before the header and after the last
row are skipped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nnbc.errors import InputError


@dataclass
class Record:
    """One experiment: input ``u`` and measured output ``y`` from ``source``."""

    u: np.ndarray
    y: np.ndarray
    source: str = "data"
    #: the time column checked (``None``: the file has none, or it was not asked for)
    time_column: str | None = None
    warnings: list = field(default_factory=list)

    @property
    def n(self) -> int:
        return int(self.u.size)


@dataclass
class Segment:
    """A validation segment: samples ``start:`` of ``record`` are scored.

    ``est_index`` is the estimation experiment it continues (its state carries over
    from the estimation samples before ``start``; no measured output of the segment is
    used), or ``None`` for a separate experiment.
    """

    record: Record
    start: int = 0
    est_index: int | None = None


def _check_signal(path, name: str, col: str, v) -> np.ndarray:
    v = np.asarray(v)
    if v.dtype.kind not in "fiub":
        raise InputError(f"not numeric (dtype {v.dtype})", source=path, key=col)
    if v.size != max(v.shape, default=0):
        raise InputError(f"expected a vector, got an array of shape {v.shape}",
                         source=path, key=col)
    v = np.asarray(v, dtype=np.float64).reshape(-1)
    if v.size == 0:
        raise InputError(f"{name} has no samples", source=path, key=col)
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        raise InputError(f"non-finite value (NaN/inf) at sample {int(bad[0])}",
                         source=path, key=col)
    return v


#: Names (any case) of a column/variable recognised as the time column when ``time`` is
#: ``"auto"``.
TIME_NAMES = ("t", "time", "time_s")


def _blank(row: list) -> bool:
    return not any(c.strip() for c in row)


def _csv_table(path: Path) -> tuple[list, list, list]:
    """(header, data rows, line number of each data row) of a CSV file.

    Blank lines before the header and after the last data row are skipped; a blank
    line (or a row of empty fields) between data rows, and a row with another number
    of fields than the header, are errors naming the line.
    """
    import csv

    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rd = csv.reader(fh)
            rows = [(rd.line_num, r) for r in rd]
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text CSV file", source=path) from None
    except csv.Error as exc:
        raise InputError(f"malformed CSV ({exc})", source=path) from None
    while rows and _blank(rows[-1][1]):
        rows.pop()
    while rows and _blank(rows[0][1]):
        rows.pop(0)
    if not rows:
        raise InputError("empty CSV file", source=path)
    hline, hrow = rows[0]
    header = [h.strip() for h in hrow]
    data = rows[1:]
    if not data:
        raise InputError("CSV file has a header but no data rows", source=path)
    for line, r in data:
        if _blank(r):
            raise InputError(f"line {line} is blank inside the data (a lost sample? "
                             "remove the line or fill it in)", source=path)
        if len(r) != len(header):
            raise InputError(f"line {line} has {len(r)} fields, the header (line {hline}) "
                             f"has {len(header)}", source=path)
    return header, [r for _, r in data], [line for line, _ in data]


def _csv_column(path, header, rows, lines, col) -> tuple[np.ndarray, list]:
    idx = [j for j, h in enumerate(header) if h == col]
    if not idx:
        raise InputError(f"no such column (columns: {', '.join(header)})",
                         source=path, key=col)
    if len(idx) > 1:
        raise InputError(f"the header names {len(idx)} columns so (fields "
                         f"{', '.join(str(j + 1) for j in idx)}); rename all but one",
                         source=path, key=col)
    j = idx[0]
    vals, texts = [], []
    for i, r in enumerate(rows):
        if not r[j].strip():
            raise InputError(f"missing value at sample {i} (line {lines[i]})",
                             source=path, key=col)
        try:
            vals.append(float(r[j]))
        except ValueError:
            raise InputError(f"non-numeric value {r[j]!r} at sample {i} (line {lines[i]})",
                             source=path, key=col) from None
        texts.append(r[j])
    return np.asarray(vals, dtype=np.float64), texts


def _time_name(path, names, time: str | None, signals) -> str | None:
    """The time column of a file with columns/variables ``names``: ``time`` itself, or
    with ``"auto"`` the one named like :data:`TIME_NAMES`; ``None``/``"none"``: none."""
    if time is None or time.lower() == "none":
        return None
    if time != "auto":
        if time in signals:
            raise InputError(f"the time column is also the input or output column "
                             f"{time!r}", source="--time")
        return time
    found = sorted({n for n in names if n.lower() in TIME_NAMES and n not in signals})
    if len(found) > 1:
        raise InputError(f"several time columns ({', '.join(found)}): choose one with "
                         "--time COL (or --time none)", source=path)
    return found[0] if found else None


def _pick(path, d, names, cols, what: str) -> dict:
    raw = {}
    for col in cols:
        if col not in d:
            raise InputError(f"no such {what} ({what}s: {', '.join(names) or 'none'})",
                             source=path, key=col)
        raw[col] = d[col]
    return raw


def _read(path: Path, input_col: str, output_col: str, ts, time):
    """(u, y, time column name or None, spacing problem or None) of one file."""
    src = str(path)
    if input_col == output_col:
        raise InputError(f"input and output are the same column {input_col!r}",
                         source="--output")
    if not path.is_file():
        raise InputError("no such data file" if not path.exists() else "not a file",
                         source=src)
    ext = path.suffix.lower()
    cols = [input_col, output_col]
    tname, lines, rounding = None, None, None
    try:
        if ext == ".csv":
            header, rows, lines = _csv_table(path)
            tname = _time_name(src, header, time, cols)
            raw = {}
            for col in cols + ([tname] if tname else []):
                raw[col], texts = _csv_column(src, header, rows, lines, col)
                if col == tname:
                    from nnbc.timecolumn import text_rounding

                    rounding = text_rounding(texts)
        elif ext in (".mat", ".npz"):
            if ext == ".mat":
                import scipy.io

                d = scipy.io.loadmat(path)
                names, what = [k for k in d if not k.startswith("__")], "variable"
            else:
                d = np.load(path, allow_pickle=False)
                names, what = list(d.files), "array"
            try:
                tname = _time_name(src, names, time, cols)
                raw = _pick(src, d, names, cols + ([tname] if tname else []), what)
                raw = {k: np.asarray(v) for k, v in raw.items()}
            finally:
                if ext == ".npz":
                    d.close()
        else:
            raise InputError(f"unknown data format {ext!r} (expected .csv, .mat, .npz)",
                             source=src)
    except InputError:
        raise
    except Exception as exc:  # unreadable/corrupt file: one line, not a traceback
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"cannot read {ext or 'the'} data file ({text})", source=src) from None
    u = _check_signal(src, "input", input_col, raw[input_col])
    y = _check_signal(src, "output", output_col, raw[output_col])
    if u.size != y.size:
        raise InputError(f"input has {u.size} samples but output {output_col!r} has "
                         f"{y.size}", source=src, key=input_col)
    problem = None
    if tname:
        from nnbc.timecolumn import check_time

        t = raw[tname]
        if t.dtype.kind not in "fiu" or t.size != max(t.shape, default=0):
            raise InputError(f"not a numeric vector (dtype {t.dtype}, shape {t.shape})",
                             source=src, key=tname)
        t = t.reshape(-1)
        if t.size != u.size:
            raise InputError(f"time has {t.size} samples but input {input_col!r} has "
                             f"{u.size}", source=src, key=tname)
        problem = check_time(t, src, tname, ts=ts, lines=lines, rounding=rounding)
        if problem and ts:
            worst = jitter(t, ts)
            if worst is not None:
                k, rel = worst
                problem = ("JITTER:" + f"time steps jitter by up to {rel:.3g} of --ts {ts:g} "
                           f"(worst: the step to sample {k}); accepted, within "
                           f"{JITTER_TOL:g} of --ts, the samples taken as spaced by --ts")
    for col, v in ((input_col, u), (output_col, y)):
        if np.ptp(v) == 0.0:
            raise InputError(f"constant signal ({v[0]:g})", source=src, key=col)
    return u, y, tname, problem


#: Relative time-step jitter accepted (with a warning) by :func:`load_record`.
JITTER_TOL = 1e-3


def jitter(t, ts: float):
    """``(sample, relative deviation)`` of the worst step of ``t`` from ``ts`` when every
    step and the whole span stay within :data:`JITTER_TOL` of it, else ``None``."""
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        return None
    d = np.diff(t)
    rel = np.abs(d - ts) / ts
    span = abs((t[-1] - t[0]) - (t.size - 1) * ts) / ((t.size - 1) * ts)
    if not (np.all(d > 0) and float(np.max(rel)) <= JITTER_TOL and span <= JITTER_TOL):
        return None
    k = int(np.argmax(rel))
    return k + 1, float(rel[k])


def count_samples(path) -> int:
    """Samples in a data file, without reading its values (the size guard): CSV lines
    less the header, the longest vector of a ``.mat`` (``scipy.io.whosmat``) or
    ``.npz`` (array headers); 0 when the file cannot be inspected (reading it then
    reports why)."""
    path = Path(path)
    ext = path.suffix.lower()
    try:
        if ext == ".csv":
            n = 0
            with open(path, "rb") as fh:
                for chunk in iter(lambda: fh.read(1 << 20), b""):
                    n += chunk.count(b"\n")
            return max(n - 1, 0)
        if ext == ".mat":
            import scipy.io

            return max((int(np.prod(shape)) for _, shape, _ in scipy.io.whosmat(path)),
                       default=0)
        if ext == ".npz":
            import zipfile

            best = 0
            with zipfile.ZipFile(path) as z:
                for info in z.infolist():
                    if not info.filename.endswith(".npy"):
                        continue
                    with z.open(info) as fh:
                        version = np.lib.format.read_magic(fh)
                        shape = np.lib.format._read_array_header(fh, version)[0]
                    best = max(best, int(np.prod(shape)))
            return best
    except Exception:  # noqa: BLE001 - the reader gives the one-line error
        return 0
    return 0


def load_data(path, input_col: str, output_col: str, *, ts: float | None = None,
              time: str | None = "auto") -> tuple[np.ndarray, np.ndarray]:
    """Read input and output columns of one data file.

    Parameters
    ----------
    path : str or Path
        ``.csv`` with a header row, MATLAB ``.mat`` (``scipy.io.loadmat``) or ``.npz``.
    input_col, output_col : str
        Column (CSV) or variable/array names; they must differ.
    ts : float, optional
        Sample time: the time column's steps must equal it (``nnbc.timecolumn``).
    time : str, optional
        The time column/variable; ``"auto"`` (default): the one named ``t``, ``time``
        or ``time_s`` (any case) if there is one; ``None`` or ``"none"``: no time check.
        Without a time column the samples are taken as spaced by ``ts`` unchecked.

    Returns
    -------
    u, y : ndarray

    Raises
    ------
    nnbc.errors.InputError
        One line naming the file and the column: unreadable or corrupt file, missing
        or duplicated column, a CSV row with another number of fields than the header
        or a blank line inside the data (with the line), header only, different
        lengths, NaN/inf (with the sample index), constant signal, a time column that
        does not increase strictly, or (with ``ts``) whose steps are not ``ts``.
    """
    rec = load_record(path, input_col, output_col, ts=ts, time=time, strict=True)
    return rec.u, rec.y


def load_record(path, input_col: str, output_col: str, *, ts: float | None = None,
                time: str | None = "auto", strict: bool = True) -> Record:
    """:func:`load_data` as a :class:`Record`; with ``strict=False`` a time column whose
    steps are not ``ts`` is a warning in ``Record.warnings`` instead of an error
    (a time column that does not increase strictly is always an error)."""
    path = Path(path)
    u, y, tname, problem = _read(path, input_col, output_col, ts, time)
    rec = Record(u, y, str(path), time_column=tname)
    if problem and problem.startswith("JITTER:"):
        rec.warnings.append(f"{path}: {tname}: {problem[7:]}")
        problem = None
    if problem:
        if strict:
            raise InputError(problem + "; --no-strict keeps the data with a warning",
                             source=str(path), key=tname)
        rec.warnings.append(f"{path}: {tname}: {problem}")
    return rec


def estimation_length(n: int, split, source: str = "--split") -> int:
    """Number of estimation samples of an ``n``-sample record: ``split`` is a fraction
    in (0, 1] or a whole number of samples (> 1, at most ``n``)."""
    try:
        s = float(split)
    except (TypeError, ValueError):
        raise InputError(f"not a number: {split!r}", source=source) from None
    if not np.isfinite(s) or s <= 0:
        raise InputError(f"must be a fraction in (0, 1] or a number of samples, got {split}",
                         source=source)
    if s <= 1.0:
        return int(round(s * n))
    if s != int(s):
        raise InputError(f"a number of samples must be whole, got {split}", source=source)
    if s > n:
        raise InputError(f"{int(s)} estimation samples asked, the record has {n}",
                         source=source)
    return int(s)


def plan(records: list, split=None, validation: list | None = None):
    """Estimation records and validation segments.

    Without separate ``validation`` records the last of ``records`` is cut at
    ``split`` (default 0.5): its head estimates, its tail validates (continuing the
    same experiment); the others estimate wholly.  With ``validation`` records,
    ``split`` (default 1) cuts every estimation record and only the head is used.

    Returns
    -------
    est : list of Record
        Estimation experiments (heads).
    full : list of Record
        The whole records the estimation experiments come from.
    val : list of Segment
    """
    validation = list(validation or [])
    if not records:
        raise InputError("no estimation data", source="DATA")
    est, full, val = [], [], []
    for i, r in enumerate(records):
        last = i == len(records) - 1
        s = split if split is not None else (0.5 if (last and not validation) else 1.0)
        if not last and not validation and split is not None:
            s = 1.0
        n_est = estimation_length(r.n, s)
        if n_est < 1:
            raise InputError(f"{r.source}: no estimation samples", source="--split")
        est.append(Record(r.u[:n_est], r.y[:n_est], r.source))
        full.append(r)
        if n_est < r.n and not validation:
            val.append(Segment(r, n_est, i))
    for r in validation:
        val.append(Segment(r, 0, None))
    return est, full, val
