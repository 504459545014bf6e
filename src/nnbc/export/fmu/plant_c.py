"""C source of a Hammerstein-Wiener plant (:class:`nnbc.model.plant.HWModel`).

The generated ``nnbc_plant.h`` / ``nnbc_plant.c`` perform, operation for operation, what
the compiled kernels of :mod:`nnbc.kernels.plant` do: the input nonlinearity of
``input_nl``, the linear block in scipy.signal.lfilter's DF-II transposed form of
``lin_step`` (with the numerator and denominator normalised and padded by
:meth:`HWModel.pack`), the output polynomial by Horner's rule as ``_horner`` and the
piecewise-linear maps as ``_pwl``.  Compiled without contraction of multiply-adds
(``-ffp-contract=off``) and without fast-math, the results are those of nnbc in double
precision bit for bit.  The coefficients are written with ``repr`` (shortest round-trip
decimal), so the C compiler reads back the very same doubles.
"""

from __future__ import annotations

import math

from nnbc.model.plant import HWModel

__all__ = ["plant_sources", "c_double", "c_comment"]


def c_comment(text) -> str:
    """``text`` safe inside a C block comment (no ``*/``, one line)."""
    return " ".join(str(text).replace("*/", "* /").replace("/*", "/ *").split())


def c_double(v: float) -> str:
    """A C literal that reads back as exactly the double ``v``."""
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"cannot write the non-finite coefficient {v} to C")
    s = repr(v)
    if "e" not in s and "." not in s and "inf" not in s:
        s += ".0"
    return s


def _array(name: str, vals) -> str:
    vals = [c_double(v) for v in vals]
    body = ", ".join(vals) if vals else "0.0"
    return f"static const double {name}[{max(len(vals), 1)}] = {{{body}}};"


_HORNER = """\
/* _horner: acc = acc * x + c over the coefficients, highest power first */
static double horner(const double *c, int n, double x)
{
    double acc = 0.0;
    int i;
    for (i = 0; i < n; i++) acc = acc * x + c[i];
    return acc;
}
"""

_PWL = """\
/* _pwl: breakpoints par[0..n-1], values par[n..2n-1]; linear extrapolation outside */
static double pwl(const double *par, int n, double x)
{
    int i;
    double x0, x1, y0, y1;
    if (x <= par[0]) {
        i = 0;
    } else if (x >= par[n - 1]) {
        i = n - 2;
    } else {
        i = 0;
        while (par[i + 1] < x) i++;
    }
    x0 = par[i];
    x1 = par[i + 1];
    y0 = par[n + i];
    y1 = par[n + i + 1];
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0);
}
"""


def _input_nl(model: HWModel, in_par) -> tuple[str, set]:
    kind = model.input_nl
    need = set()
    if kind == "deadzone":
        body = ("    /* continuous dead zone (eq. 1 read as the toolbox block) */\n"
                "    if (u < a) return u - a;\n"
                "    if (u > b) return u - b;\n"
                "    return 0.0;")
    elif kind == "deadzone-printed":
        body = ("    /* eq. (1) as printed: w = u outside [a, b] */\n"
                "    if (a <= u && u <= b) return 0.0;\n"
                "    return u;")
    elif kind == "saturation":
        body = ("    /* saturation: min(max(u, lo), hi) with Python's min/max */\n"
                "    double m = u;\n"
                "    (void)a;\n    (void)b;\n"
                "    if (IN_PAR[0] > m) m = IN_PAR[0];\n"
                "    if (IN_PAR[1] < m) m = IN_PAR[1];\n"
                "    return m;")
    elif kind == "pwl":
        need.add("pwl")
        body = ("    (void)a;\n    (void)b;\n"
                f"    return pwl(IN_PAR, {len(in_par) // 2}, u);")
    elif kind == "poly":
        need.add("horner")
        body = ("    (void)a;\n    (void)b;\n"
                f"    return horner(IN_PAR, {len(in_par)}, u);")
    elif kind == "none":
        body = "    (void)a;\n    (void)b;\n    return u;"
    else:  # pragma: no cover - HWModel validates the kind
        raise ValueError(f"plant.input_nl: no C code for {kind!r}")
    return body, need


def _output_nl(model: HWModel, out_par) -> tuple[str, set]:
    kind = model.output_nl
    if kind == "poly":
        return f"    return horner(OUT_PAR, {len(out_par)}, x);", {"horner"}
    if kind == "pwl":
        return f"    return pwl(OUT_PAR, {len(out_par) // 2}, x);", {"pwl"}
    return "    return x;", set()


def plant_sources(model: HWModel) -> dict[str, str]:
    """The C files of ``model``: ``{"nnbc_plant.h": ..., "nnbc_plant.c": ...}``.

    Parameters
    ----------
    model : HWModel
        The plant (the paper's model or an identified one).

    Returns
    -------
    dict of str to str
        File name to text.  The interface (``nnbc_plant.h``)::

            nnbc_plant_init(p)          zero linear state
            w = nnbc_plant_w(u, a, b)   input nonlinearity (a, b: dead-zone edges,
                                        ignored by the other kinds)
            x = nnbc_plant_x(p, w)      lin_step's x for input w (state unchanged)
            nnbc_plant_update(p, w)     one sample of the linear block
            y = nnbc_plant_f_out(x)     output nonlinearity
            y = nnbc_plant_y(p)         f_out(z[0]): the output in nnbc's loop order
    """
    pk = model.pack()
    num = [float(v) for v in pk.num]
    den = [float(v) for v in pk.den]
    nz = len(num) - 1
    in_par = [float(v) for v in pk.in_par]
    out_par = [float(v) for v in pk.out_par]
    in_body, need_in = _input_nl(model, in_par)
    out_body, need_out = _output_nl(model, out_par)
    need = need_in | need_out
    strictly_proper = num[0] == 0.0
    from nnbc import __version__

    title = c_comment(model.name)
    header = f"""\
/* nnbc_plant.h: Hammerstein-Wiener actuator model '{title}', generated by nnbc {__version__}.
 *
 *   u -> f_in ({model.input_nl}) -> w -> G(z) (order {nz}, DF-II transposed) -> x
 *     -> f_out ({model.output_nl}) -> y,        sample time Ts = {c_double(model.ts)} s
 *
 * {"Strictly proper" if strictly_proper else "Not strictly proper"}: num[0] = {c_double(num[0])}.
 * Computes what nnbc.kernels.plant does, in the same order of operations; compile with
 * -ffp-contract=off and without fast-math for results equal to nnbc's bit for bit.
 */
#ifndef NNBC_PLANT_H
#define NNBC_PLANT_H

#define NNBC_PLANT_TS {c_double(model.ts)}
#define NNBC_PLANT_NZ {nz}
#define NNBC_PLANT_HAS_DEADZONE {1 if model.has_deadzone else 0}
#define NNBC_PLANT_STRICTLY_PROPER {1 if strictly_proper else 0}
/* the model's dead-zone edges (lower and upper limit for a saturation) */
#define NNBC_PLANT_A {c_double(in_par[0]) if len(in_par) == 2 else "0.0"}
#define NNBC_PLANT_B {c_double(in_par[1]) if len(in_par) == 2 else "0.0"}

typedef struct {{
    double z[{max(nz, 1)}]; /* linear-block state (scipy.signal.lfilter's zi) */
}} nnbc_plant_t;

void nnbc_plant_init(nnbc_plant_t *p);
double nnbc_plant_w(double u, double a, double b);
double nnbc_plant_x(const nnbc_plant_t *p, double w);
void nnbc_plant_update(nnbc_plant_t *p, double w);
double nnbc_plant_f_out(double x);
double nnbc_plant_y(const nnbc_plant_t *p);

#endif
"""
    parts = [
        f"/* nnbc_plant.c: generated by nnbc {__version__} from the model "
        f"'{title}'. */",
        '#include "nnbc_plant.h"',
        "",
        "/* linear block, coefficients of z^-k normalised by den[0] (HWModel.pack) */",
        _array("NUM", num),
        _array("DEN", den),
    ]
    if model.input_nl in ("saturation", "pwl", "poly"):
        parts.append("/* input nonlinearity parameters (HWModel.input_params) */")
        parts.append(_array("IN_PAR", in_par))
    if model.output_nl in ("poly", "pwl"):
        parts.append("/* output nonlinearity parameters (HWModel.output_params) */")
        parts.append(_array("OUT_PAR", out_par))
    parts.append("")
    if "horner" in need:
        parts.append(_HORNER)
    if "pwl" in need:
        parts.append(_PWL)
    if nz > 0:
        lin_x = "    return NUM[0] * w + p->z[0];"
        upd = (
            "    double x = NUM[0] * w + p->z[0];\n"
            "    int i;\n"
            f"    for (i = 0; i < {nz - 1}; i++)\n"
            "        p->z[i] = NUM[i + 1] * w + p->z[i + 1] - DEN[i + 1] * x;\n"
            f"    p->z[{nz - 1}] = NUM[{nz}] * w - DEN[{nz}] * x;"
        )
        y_loop = "    return nnbc_plant_f_out(p->z[0]);"
    else:  # static gain: lin_step's x = num[0] * w + 0.0, no state
        lin_x = "    (void)p;\n    return NUM[0] * w + 0.0;"
        upd = "    (void)p;\n    (void)w;"
        y_loop = "    (void)p;\n    return nnbc_plant_f_out(0.0);"
    parts += [
        "void nnbc_plant_init(nnbc_plant_t *p)",
        "{",
        "    int i;",
        f"    for (i = 0; i < {max(nz, 1)}; i++) p->z[i] = 0.0;",
        "}",
        "",
        "/* input_nl: eq. (1) */",
        "double nnbc_plant_w(double u, double a, double b)",
        "{",
        in_body,
        "}",
        "",
        "/* lin_step's return value x[k] for the input w[k] */",
        "double nnbc_plant_x(const nnbc_plant_t *p, double w)",
        "{",
        lin_x,
        "}",
        "",
        "/* lin_step: one sample of G(z), eq. (2), state updated in place */",
        "void nnbc_plant_update(nnbc_plant_t *p, double w)",
        "{",
        upd,
        "}",
        "",
        "/* output_nl: eq. (3) */",
        "double nnbc_plant_f_out(double x)",
        "{",
        out_body,
        "}",
        "",
        "/* the loop's y[k] = f_out(z[0]): computed before u[k] is applied */",
        "double nnbc_plant_y(const nnbc_plant_t *p)",
        "{",
        y_loop,
        "}",
        "",
    ]
    return {"nnbc_plant.h": header, "nnbc_plant.c": "\n".join(parts)}
