"""The plant FMU: the Hammerstein-Wiener actuator model as a co-simulation unit.

Variables: ``u`` (input, EHSV command), ``y`` (output, LVDT position), ``a``, ``b``
(tunable parameters, the dead-zone edges; only for a model with a dead zone) and the
constant ``Ts``.  At a communication point ``t_k = k Ts`` the output is the plant's
output of sample ``k``; a step of ``n Ts`` applies the input held at its value for ``n``
samples.  With the paper's strictly proper linear block (three samples of delay),
``y[k]`` depends on past commands only: nnbc's loop order (``kernels/loop.py``).  A model
with ``num[0] != 0`` (an identified model with delay ``nk = 0``) has direct feedthrough:
``y`` then follows the input set at the current point, as ``simulate_open_loop`` does,
and the modelDescription declares the dependency.
"""

from __future__ import annotations

from nnbc.export.fmu.plant_c import plant_sources
from nnbc.export.fmu.spec import FmuSpec, Variable
from nnbc.model.plant import HWModel

__all__ = ["plant_spec", "plant_variables"]


def plant_variables(model: HWModel, u_start: float | None = None, units=(None, None)):
    """The plant's FMU variables: ``u``, ``y``, (``a``, ``b``), ``Ts``."""
    u_unit, y_unit = units
    if u_start is None:
        u_start = model.null_bias
    y0 = _initial_output(model, u_start)
    vs = [
        Variable("u", "input", float(u_start),
                 "EHSV (servo-valve) command, held over a communication step", u_unit),
        Variable("y", "output", y0,
                 "LVDT actuator position at the current sample (plant output, eq. 3)", y_unit),
    ]
    if model.has_deadzone:
        a, b = model.edges
        vs += [
            Variable("a", "tunable", a, "lower dead-zone edge of the valve (eq. 1)", u_unit),
            Variable("b", "tunable", b, "upper dead-zone edge of the valve (eq. 1)", u_unit),
        ]
    vs.append(Variable("Ts", "constant", float(model.ts), "sample time of the model", "s"))
    return tuple(vs)


def _initial_output(model: HWModel, u: float) -> float:
    """``y`` from the zero state before any step, for the command ``u``."""
    from nnbc.model.plant import simulate_open_loop

    y, _, _, _ = simulate_open_loop(model, [u])
    return float(y[0])


_MODEL_H = """\
#include "nnbc_plant.h"

typedef struct {
    nnbc_plant_t plant;
} nnbc_fmu_model_t;
"""


def _edges(has_dz: bool) -> tuple[str, str]:
    return ("r[VR_A]", "r[VR_B]") if has_dz else ("NNBC_PLANT_A", "NNBC_PLANT_B")


def _model_c(model: HWModel) -> str:
    a, b = _edges(model.has_deadzone)
    check_dz = (
        "    if (!(r[VR_A] < r[VR_B])) return \"dead-zone edges need a < b\";\n"
        if model.has_deadzone else "")
    return f"""\
void nnbc_fmu_model_init(nnbc_fmu_model_t *m, const double *r)
{{
    (void)r;
    nnbc_plant_init(&m->plant);
}}

const char *nnbc_fmu_model_check(const double *r)
{{
    if (!isfinite(r[VR_U])) return "non-finite command u";
{check_dz}    return NULL;
}}

/* sample k: w[k] = f_in(u[k]), the linear block advances (lin_step) */
int nnbc_fmu_model_step(nnbc_fmu_model_t *m, double *r, const char **msg)
{{
    double w = nnbc_plant_w(r[VR_U], {a}, {b});
    double y;
    nnbc_plant_update(&m->plant, w);
    y = nnbc_plant_f_out(nnbc_plant_x(&m->plant, nnbc_plant_w(r[VR_U], {a}, {b})));
    if (!isfinite(y)) {{
        *msg = "non-finite plant output y";
        return NNBC_STEP_ERROR;
    }}
    return NNBC_STEP_OK;
}}

/* y[k] = f_out(x[k]), x[k] = num[0] w[k] + z[0] (lin_step's x; = z[0] for a strictly
   proper model, whose output then does not depend on the current input) */
void nnbc_fmu_model_outputs(const nnbc_fmu_model_t *m, double *r)
{{
    r[VR_Y] = nnbc_plant_f_out(nnbc_plant_x(&m->plant, nnbc_plant_w(r[VR_U], {a}, {b})));
}}
"""


def plant_spec(model: HWModel, identifier: str = "nnbc_plant", stop_time: float = 1.0,
               u_start: float | None = None, units=(None, None)) -> FmuSpec:
    """The :class:`~nnbc.export.fmu.spec.FmuSpec` of the plant FMU of ``model``.

    Parameters
    ----------
    model : HWModel
        The paper's model (``paper_model()``) or one loaded from a model file.
    identifier : str
        ``modelIdentifier`` (library name).
    stop_time : float
        Default experiment length [s].
    u_start : float, optional
        Start value of the command (default: the model's null bias, the zone centre).
    units : (str or None, str or None)
        Units of the command and of the position (the paper states none).
    """
    pk = model.pack()
    strictly_proper = float(pk.num[0]) == 0.0
    sources = plant_sources(model)
    return FmuSpec(
        identifier=identifier,
        model_name=f"nnbc plant {model.name}",
        description=(f"Hammerstein-Wiener EHSV actuator model '{model.name}' "
                     f"({model.input_nl} / linear order {len(pk.num) - 1} / "
                     f"{model.output_nl}), sampled at {model.ts:g} s (nnbc)"),
        variables=plant_variables(model, u_start, units),
        model_h=_MODEL_H,
        model_c=_model_c(model),
        sources=sources,
        feedthrough={} if strictly_proper else {"y": ("u",)},
        ts=float(model.ts),
        stop_time=stop_time,
    )
