"""Reading identification data: ``.csv`` (header row), ``.mat`` (``scipy.io.loadmat``),
``.npz``; estimation/validation experiments.

Every problem is one :class:`~nnbc.errors.InputError` line naming the file and the
column (and, for bad values, the sample index).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nnbc.errors import InputError


@dataclass
class Record:
    """One experiment: input ``u`` and measured output ``y`` from ``source``."""

    u: np.ndarray
    y: np.ndarray
    source: str = "data"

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


def _read_csv(path: Path, cols: list[str]) -> dict:
    import csv

    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text CSV file", source=path) from None
    except csv.Error as exc:
        raise InputError(f"malformed CSV ({exc})", source=path) from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise InputError("empty CSV file", source=path)
    header = [h.strip() for h in rows[0]]
    if len(rows) == 1:
        raise InputError("CSV file has a header but no data rows", source=path)
    out = {}
    for col in cols:
        if col not in header:
            raise InputError(f"no such column (columns: {', '.join(header)})",
                             source=path, key=col)
        j = header.index(col)
        vals = []
        for i, r in enumerate(rows[1:]):
            if j >= len(r) or not r[j].strip():
                raise InputError(f"missing value at sample {i}", source=path, key=col)
            try:
                vals.append(float(r[j]))
            except ValueError:
                raise InputError(f"non-numeric value {r[j]!r} at sample {i}",
                                 source=path, key=col) from None
        out[col] = np.asarray(vals, dtype=np.float64)
    return out


def _pick(path, d, names, cols, what: str) -> dict:
    raw = {}
    for col in cols:
        if col not in d:
            raise InputError(f"no such {what} ({what}s: {', '.join(names) or 'none'})",
                             source=path, key=col)
        raw[col] = d[col]
    return raw


def load_data(path, input_col: str, output_col: str) -> tuple[np.ndarray, np.ndarray]:
    """Read input and output columns of one data file.

    Parameters
    ----------
    path : str or Path
        ``.csv`` with a header row, MATLAB ``.mat`` (``scipy.io.loadmat``) or ``.npz``.
    input_col, output_col : str
        Column (CSV) or variable/array names; they must differ.

    Returns
    -------
    u, y : ndarray

    Raises
    ------
    nnbc.errors.InputError
        One line naming the file and the column: unreadable or corrupt file, missing
        column, header only, different lengths, NaN/inf (with the sample index),
        constant signal.
    """
    path = Path(path)
    src = str(path)
    if input_col == output_col:
        raise InputError(f"input and output are the same column {input_col!r}",
                         source="--output")
    if not path.is_file():
        raise InputError("no such data file" if not path.exists() else "not a file",
                         source=src)
    ext = path.suffix.lower()
    cols = [input_col, output_col]
    try:
        if ext == ".csv":
            raw = _read_csv(path, cols)
        elif ext == ".mat":
            import scipy.io

            d = scipy.io.loadmat(path)
            raw = _pick(src, d, [k for k in d if not k.startswith("__")], cols, "variable")
        elif ext == ".npz":
            with np.load(path, allow_pickle=False) as d:
                raw = _pick(src, d, list(d.files), cols, "array")
                raw = {k: np.asarray(v) for k, v in raw.items()}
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
    for col, v in ((input_col, u), (output_col, y)):
        if np.ptp(v) == 0.0:
            raise InputError(f"constant signal ({v[0]:g})", source=src, key=col)
    return u, y


def load_record(path, input_col: str, output_col: str) -> Record:
    """:func:`load_data` as a :class:`Record`."""
    u, y = load_data(path, input_col, output_col)
    return Record(u, y, str(path))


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
