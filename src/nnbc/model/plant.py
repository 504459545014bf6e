"""The identified Hammerstein-Wiener actuator model (paper Section II.B).

Structure: EHSV command ``u`` -> input nonlinearity (dead zone, eq. 1) -> ``w``
-> discrete linear block ``G(z)`` (eq. 2) -> ``x`` -> output polynomial (eq. 3)
-> LVDT position ``y``. Sample time 1e-4 s.

The compiled stages of eqs. (1)-(3) live in :mod:`nnbc.kernels.plant` (with the open-loop
kernel); :class:`HWModel` packs a model into the arrays they take
(:class:`PackedPlant`).  See ``docs/model.md`` for the equations and the reading of
eq. (1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nnbc.errors import InputError
from nnbc.kernels.codes import InputNL, OutputNL
from nnbc.kernels.plant import _out_slope, open_loop_kernel

#: Sample time of the identified model [s] (paper: "0.0001 sec").
TS = 1e-4
#: Dead-zone edges of eq. (1).
DZ_A = 0.6447
DZ_B = 0.7445
#: Zone centre: the nominal null-bias command.
DZ_CENTRE = 0.5 * (DZ_A + DZ_B)
#: Linear block of eq. (2), coefficients of z^-k, k = 0, 1, ...
LIN_NUM = (0.0, 0.0, 0.0, -0.9854, 1.0)
LIN_DEN = (1.0, -1.0104, -0.9678, 0.9782)
#: Output polynomial of eq. (3), highest power first (numpy.polyval order).
OUT_POLY = (6.4162e-8, 7.0066e-4, 0.0115)

#: model-file spelling -> the kernels' codes (:class:`~nnbc.kernels.codes.InputNL`,
#: :class:`~nnbc.kernels.codes.OutputNL`)
INPUT_NL = {k.spelled: k for k in InputNL}
OUTPUT_NL = {k.spelled: k for k in OutputNL}


@dataclass(frozen=True)
class HWModel:
    """A discrete Hammerstein-Wiener model.

    Parameters
    ----------
    ts : float
        Sample time [s].
    num, den : tuple of float
        Linear block ``G(z) = num(z^-1) / den(z^-1)``, coefficients of ``z^-k``
        (scipy.signal.lfilter convention); ``den[0]`` must be non-zero.
    input_nl : str
        One of ``"deadzone"`` (continuous: ``u - a`` below ``a``, 0 inside, ``u - b``
        above ``b``; the default), ``"deadzone-printed"`` (eq. 1 as printed: ``u``
        outside the zone), ``"saturation"``, ``"pwl"``, ``"poly"`` or ``"none"``.
    input_params : tuple of float
        ``(a, b)`` for the dead zones and the saturation (lower, upper limit);
        breakpoints then values ``(x1..xn, y1..yn)`` for ``"pwl"``; coefficients,
        highest power first, for ``"poly"``; empty for ``"none"``.
    output_nl : str
        ``"poly"``, ``"pwl"`` or ``"none"``.
    output_params : tuple of float
        Polynomial coefficients (highest power first) or pwl breakpoints and values.
    name : str
        A label (written to model files and reports).
    """

    ts: float = TS
    num: tuple = LIN_NUM
    den: tuple = LIN_DEN
    input_nl: str = "deadzone"
    input_params: tuple = (DZ_A, DZ_B)
    output_nl: str = "poly"
    output_params: tuple = OUT_POLY
    name: str = field(default="paper", compare=False)

    def __post_init__(self):
        if not (np.isfinite(self.ts) and self.ts > 0):
            raise InputError(f"sample time must be positive and finite, got {self.ts}",
                             key="plant.ts")
        if self.input_nl not in INPUT_NL:
            raise InputError(f"unknown input nonlinearity {self.input_nl!r}; "
                             f"expected one of {sorted(INPUT_NL)}", key="plant.input_nl")
        if self.output_nl not in OUTPUT_NL:
            raise InputError(f"unknown output nonlinearity {self.output_nl!r}; "
                             f"expected one of {sorted(OUTPUT_NL)}", key="plant.output_nl")
        for key in ("num", "den", "input_params", "output_params"):
            arr = np.asarray(getattr(self, key), dtype=float)
            if not np.all(np.isfinite(arr)):
                raise InputError("coefficients must be finite", key=f"plant.{key}")
        if len(self.den) == 0 or self.den[0] == 0.0:
            raise InputError("the leading denominator coefficient must be non-zero",
                             key="plant.den")
        if len(self.num) == 0:
            raise InputError("empty numerator", key="plant.num")
        p = self.input_params
        if self.input_nl in ("deadzone", "deadzone-printed", "saturation"):
            if len(p) != 2:
                raise InputError(f"{self.input_nl} takes (a, b), got {p}", key="plant.input_params")
            if not p[0] < p[1]:
                raise InputError(f"need a < b, got a = {p[0]}, b = {p[1]}",
                                 key="plant.input_params")
        for key, kind in (("input_params", self.input_nl), ("output_params", self.output_nl)):
            q = getattr(self, key)
            if kind == "pwl":
                if len(q) < 4 or len(q) % 2:
                    raise InputError("pwl takes breakpoints then values, 2n >= 4",
                                     key=f"plant.{key}")
                xs = np.asarray(q[: len(q) // 2])
                if np.any(np.diff(xs) <= 0):
                    raise InputError("pwl breakpoints must increase strictly", key=f"plant.{key}")
            if kind == "poly" and len(q) == 0:
                raise InputError("empty polynomial", key=f"plant.{key}")

    # ------------------------------------------------------------------ packing
    @property
    def has_deadzone(self) -> bool:
        """Whether the input nonlinearity is a dead zone (eq. 1 or its printed form)."""
        return self.input_nl in ("deadzone", "deadzone-printed")

    @property
    def edges(self) -> tuple[float, float]:
        """Dead-zone edges ``(a, b)`` (NaN for a model without a dead zone)."""
        if self.has_deadzone:
            return float(self.input_params[0]), float(self.input_params[1])
        return float("nan"), float("nan")

    @property
    def null_bias(self) -> float:
        """Nominal null-bias command: the zone centre (0 without a dead zone)."""
        return 0.5 * sum(self.edges) if self.has_deadzone else 0.0

    def pack(self) -> "PackedPlant":
        """Arrays for the compiled kernels (numerator and denominator normalised, padded)."""
        num = np.asarray(self.num, dtype=np.float64)
        den = np.asarray(self.den, dtype=np.float64)
        n = max(len(num), len(den))
        nump = np.zeros(n)
        denp = np.zeros(n)
        nump[: len(num)] = num / den[0]
        denp[: len(den)] = den / den[0]
        return PackedPlant(
            in_kind=INPUT_NL[self.input_nl],
            in_par=np.asarray(self.input_params, dtype=np.float64).reshape(-1),
            num=nump,
            den=denp,
            out_kind=OUTPUT_NL[self.output_nl],
            out_par=np.asarray(self.output_params, dtype=np.float64).reshape(-1),
        )

    def initial_state(self) -> np.ndarray:
        """Zero initial state of the linear block (DF-II transposed, lfilter's ``zi``)."""
        return np.zeros(max(len(self.num), len(self.den)) - 1)

    # --------------------------------------------------------------- analysis
    def output_slope(self, x0: float = 0.0) -> float:
        """dy/dx of the output nonlinearity at ``x0``."""
        return float(_out_slope(OUTPUT_NL[self.output_nl],
                                np.asarray(self.output_params, dtype=float), x0))

    def linearize(self, x0: float = 0.0):
        """The plant linearised at linear-block output ``x0`` as a python-control
        discrete transfer function: ``dy/dx(x0) * G(z)`` (input-nonlinearity slope 1,
        i.e. outside the dead zone)."""
        import control

        num, den = self.tf_z()
        return control.tf(self.output_slope(x0) * num, den, self.ts)

    def tf_z(self) -> tuple[np.ndarray, np.ndarray]:
        """``G`` as polynomials in ``z`` (positive powers, highest first)."""
        pk = self.pack()
        return pk.num.copy(), pk.den.copy()

    def poles(self) -> np.ndarray:
        """Poles of the linear block in z."""
        return np.roots(self.tf_z()[1])

    def zeros(self) -> np.ndarray:
        """Zeros of the linear block in z."""
        return np.roots(np.trim_zeros(self.tf_z()[0], "f"))

    def output_turning_point(self) -> float:
        """Position ``y`` at which a quadratic output polynomial turns over (dy/dx = 0);
        NaN if the output map is monotonic."""
        if self.output_nl == "poly" and len(self.output_params) == 3 and self.output_params[0] != 0:
            c2, c1, c0 = self.output_params
            x = -c1 / (2 * c2)
            return float(c2 * x * x + c1 * x + c0)
        return float("nan")

    def with_edges(self, a: float, b: float) -> "HWModel":
        """The same model with dead-zone edges ``a``, ``b``."""
        from dataclasses import replace

        return replace(self, input_params=(float(a), float(b)))


@dataclass(frozen=True)
class PackedPlant:
    """The model as the compiled kernels read it: nonlinearity codes and parameters, the
    linear block's coefficients."""
    in_kind: int
    in_par: np.ndarray
    num: np.ndarray
    den: np.ndarray
    out_kind: int
    out_par: np.ndarray


def paper_model(form: str = "continuous") -> HWModel:
    """The paper's identified model, eqs. (1)-(3).

    Parameters
    ----------
    form : {"continuous", "printed"}
        ``"continuous"`` (default) reads eq. (1) as the identification toolbox's
        continuous dead zone; ``"printed"`` takes eq. (1) literally (``w = u`` outside
        the zone).  See docs/model.md.

    Returns
    -------
    HWModel
    """
    if form not in ("continuous", "printed"):
        raise InputError(f"expected 'continuous' or 'printed', got {form!r}",
                         key="plant.deadzone_form")
    kind = "deadzone" if form == "continuous" else "deadzone-printed"
    return HWModel(input_nl=kind, name=f"paper-{form}")


def simulate_open_loop(model: HWModel, u, a=None, b=None, zi=None):
    """Simulate the model for the command sequence ``u``.

    Parameters
    ----------
    model : HWModel
    u : array_like
        EHSV command, one value per sample.
    a, b : float or array_like, optional
        Dead-zone edges, constant or per sample (default: the model's).
    zi : ndarray, optional
        Initial linear state (default zero); not modified.

    Returns
    -------
    y, x, w, zf : ndarray
        Output, linear-block output, input-nonlinearity output, final state.
    """
    u = np.ascontiguousarray(u, dtype=np.float64)
    if u.ndim != 1:
        raise InputError("expected a 1-D command sequence", key="u")
    if not np.all(np.isfinite(u)):
        k = int(np.flatnonzero(~np.isfinite(u))[0])
        raise InputError(f"non-finite command at sample {k}", key="u")
    n = u.shape[0]
    a0, b0 = model.edges
    a = np.broadcast_to(np.asarray(a0 if a is None else a, dtype=np.float64), (n,)).copy()
    b = np.broadcast_to(np.asarray(b0 if b is None else b, dtype=np.float64), (n,)).copy()
    pk = model.pack()
    z = model.initial_state() if zi is None else np.array(zi, dtype=np.float64)
    y = np.empty(n)
    x = np.empty(n)
    w = np.empty(n)
    open_loop_kernel(pk.in_kind, pk.in_par, pk.num, pk.den, pk.out_kind, pk.out_par,
                     z, u, a, b, y, x, w)
    return y, x, w, z


# ==================================================================== model files
MODEL_KEYS = ("ts", "num", "den", "input_nl", "input_params", "output_nl", "output_params", "name")


def model_from_dict(d: dict, where: str = "model") -> HWModel:
    """Build an :class:`HWModel` from a mapping (a model file's ``[model]`` table),
    rejecting unknown keys and wrong types with a message naming the key."""
    if not isinstance(d, dict):
        raise InputError("expected a table", key=where)
    unknown = sorted(set(d) - set(MODEL_KEYS))
    if unknown:
        raise InputError(f"unknown key (allowed: {', '.join(MODEL_KEYS)})",
                         key=f"{where}.{unknown[0]}")
    kw = {}
    for key, val in d.items():
        if key in ("input_nl", "output_nl", "name"):
            if not isinstance(val, str):
                raise InputError(f"expected a string, got {val!r}", key=f"{where}.{key}")
            kw[key] = val
        elif key == "ts":
            if isinstance(val, bool) or not isinstance(val, (int, float)):
                raise InputError(f"expected a number, got {val!r}", key=f"{where}.ts")
            kw[key] = float(val)
        else:
            if not isinstance(val, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in val
            ):
                raise InputError("expected a list of numbers", key=f"{where}.{key}")
            kw[key] = tuple(float(v) for v in val)
    try:
        return HWModel(**kw)
    except InputError as exc:
        raise exc.rooted(where) from None


def load_model(path) -> HWModel:
    """Load a model file.

    Parameters
    ----------
    path : str or Path
        TOML with a ``[model]`` table of :class:`HWModel` fields (other top-level
        tables, e.g. ``[fit]`` written by ``nnbc identify``, are ignored).

    Returns
    -------
    HWModel
    """
    import tomllib

    try:
        with open(path, "rb") as fh:
            doc = tomllib.loads(fh.read().decode("utf-8-sig"))  # a byte-order mark is fine
    except OSError as exc:
        raise InputError(f"cannot read model file ({exc.strerror})", source=path) from None
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text", source=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"malformed TOML ({exc})", source=path) from None
    if "model" not in doc:
        raise InputError("no [model] table", source=path)
    try:
        return model_from_dict(doc["model"])
    except InputError as exc:
        raise exc.located(source=str(path)) from None


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if not np.isfinite(f):
            return "nan" if np.isnan(f) else ("inf" if f > 0 else "-inf")
        return repr(f)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def model_to_toml(model: HWModel, extra: dict | None = None) -> str:
    """Text of a model file for ``model``; ``extra`` maps table names to flat dicts
    (e.g. ``{"fit": {...}}``) appended after ``[model]``."""
    lines = ["# Hammerstein-Wiener actuator model (nnbc model file)", "[model]"]
    for key in MODEL_KEYS:
        lines.append(f"{key} = {_toml_value(getattr(model, key))}")
    for table, items in (extra or {}).items():
        lines += ["", f"[{table}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in items.items()]
    return "\n".join(lines) + "\n"


def save_model(model: HWModel, path, extra: dict | None = None) -> None:
    """Write a model file atomically (temporary file, then rename).

    Parameters
    ----------
    model : HWModel
        The model.
    path : str or Path
        The file to write.
    extra : dict, optional
        Table name -> flat dict of further tables (e.g. ``{"fit": {...}}``).
    """
    from nnbc.fileio import atomic_write_text

    atomic_write_text(path, model_to_toml(model, extra))
