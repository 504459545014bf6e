"""The controller FMU and the closed-loop FMU, built on the C export of the controller
(:func:`nnbc.export.c.generate`: ``nnbc_ctrl.h/.c``, lead + compensator + clip, double).

Controller FMU: inputs ``ref`` (position reference) and ``y`` (measured position),
outputs ``u`` (valve command), ``compensation`` (``u - r``) and ``fault``.  The outputs at
a communication point are those of the current sample for the inputs set at that point
(direct feedthrough, declared): a master that reads the plant's ``y``, sets the
controller's inputs, reads ``u`` and sets the plant's ``u`` before stepping both runs the
loop in nnbc's order (``kernels/loop.py``) with no extra delay.  ``doStep`` commits the
sample.

Loop FMU: the controller and the plant (:mod:`nnbc.export.fmu.plant_c`) closed in C in
the loop order of ``nnbc.kernels.loop.closed_loop`` (ideal sensor, no hysteresis):
input ``ref``; tunable true dead-zone edges ``a``, ``b``; outputs ``y`` (the position of
the current sample: it depends on past commands only), ``u``, ``compensation`` and
``fault`` of the sample just completed (the command held over the last step).

A compensator fault (non-finite command, weight bound, ...) stops an nnbc run; the C
controller then latches the fault and continues with the constant null bias (its
degraded mode, see docs/embedded.md).  The FMU reports the fault in ``fault`` (an
integer code: FMI 2.0 ``Integer``, FMI 3.0 ``Int32``, discrete), logs a warning and
returns ``fmi2Warning`` from that step; a non-finite position is an error from the step
that produces it.
"""

from __future__ import annotations

import json
import math

from nnbc.export.fmu.plant_c import plant_sources
from nnbc.export.fmu.spec import FmuSpec, Variable

__all__ = ["control_spec", "DEFAULT_COMPENSATOR"]

DEFAULT_COMPENSATOR = "constant-bias"

_FAULT = ("controller fault code: 0 none, 1 non-finite command, 2 non-finite or "
          "out-of-range input (ref, y; see ref_limit, y_limit), "
          "3 weight bound, 4 non-finite state (latched; the controller then holds the "
          "null bias)")

_STEP_FAULT = """\
/* the compensation output: the kernel's u - r, or after a fault the degraded mode's
   (the failed sample's diagnostic may be inf; the command applied is finite) */
static double compensation(const nnbc_ctrl_state *s)
{
    return nnbc_ctrl_fault(s) == NNBC_FAULT_NONE ? nnbc_ctrl_compensation(s) : s->u - s->r;
}

static int fault_status(nnbc_fmu_model_t *m, const char **msg)
{
    static const char *const why[] = {"none", "non-finite command",
                                      "non-finite or out-of-range input (ref, y)",
                                      "weight norm beyond its bound",
                                      "non-finite compensator state"};
    int f = nnbc_ctrl_fault(&m->ctrl);
    if (f != NNBC_FAULT_NONE && !m->warned) {
        m->warned = 1;
        *msg = (f >= 1 && f <= 4) ? why[f] : "controller fault";
        return NNBC_STEP_WARNING;
    }
    return NNBC_STEP_OK;
}
"""


def _controller_c() -> tuple[str, str]:
    h = """\
#include "nnbc_ctrl.h"

typedef struct {
    nnbc_ctrl_state ctrl;
    int warned; /* the fault warning was logged */
} nnbc_fmu_model_t;
"""
    c = _STEP_FAULT + """
void nnbc_fmu_model_init(nnbc_fmu_model_t *m, const double *r)
{
    (void)r;
    nnbc_ctrl_init(&m->ctrl);
    m->warned = 0;
}

const char *nnbc_fmu_model_check(const double *r)
{
    if (!isfinite(r[VR_REF]) || !isfinite(r[VR_Y])) return "non-finite input";
    return NULL;
}

/* commit sample k: nnbc_ctrl_step with the inputs ref[k], y[k] */
int nnbc_fmu_model_step(nnbc_fmu_model_t *m, double *r, const char **msg)
{
    (void)nnbc_ctrl_step(&m->ctrl, r[VR_REF], r[VR_Y]);
    return fault_status(m, msg);
}

/* u[k] for the current inputs, from a copy of the state (the state is committed by the
   step) */
void nnbc_fmu_model_outputs(const nnbc_fmu_model_t *m, double *r)
{
    nnbc_ctrl_state s = m->ctrl;
    r[VR_U] = nnbc_ctrl_step(&s, r[VR_REF], r[VR_Y]);
    r[VR_COMPENSATION] = compensation(&s);
    r[VR_FAULT] = (double)nnbc_ctrl_fault(&s);
}
"""
    return h, c


def _loop_c() -> tuple[str, str]:
    h = """\
#include "nnbc_plant.h"
#include "nnbc_ctrl.h"

typedef struct {
    nnbc_plant_t plant;
    nnbc_ctrl_state ctrl;
    int warned; /* the fault warning was logged */
} nnbc_fmu_model_t;
"""
    c = _STEP_FAULT + """
void nnbc_fmu_model_init(nnbc_fmu_model_t *m, const double *r)
{
    (void)r;
    nnbc_plant_init(&m->plant);
    nnbc_ctrl_init(&m->ctrl);
    m->warned = 0;
}

const char *nnbc_fmu_model_check(const double *r)
{
    if (!isfinite(r[VR_REF])) return "non-finite reference ref";
    if (!(r[VR_A] < r[VR_B])) return "dead-zone edges need a < b";
    return NULL;
}

/* one sample of nnbc.kernels.loop.closed_loop (ideal sensor, no hysteresis) */
int nnbc_fmu_model_step(nnbc_fmu_model_t *m, double *r, const char **msg)
{
    double y, u;
    y = nnbc_plant_y(&m->plant);                 /* 1: y[k] = f_out(z[0]) */
    if (!isfinite(y)) {
        *msg = "non-finite position y";
        return NNBC_STEP_ERROR;
    }
    u = nnbc_ctrl_step(&m->ctrl, r[VR_REF], y);  /* 2-4: error, lead, compensator, clip */
    /* 5: dead zone with the true edges, the linear block advances */
    nnbc_plant_update(&m->plant, nnbc_plant_w(u, r[VR_A], r[VR_B]));
    /* the position this step produces (the next sample's y, the output at the end of
       the step): a non-finite one fails this step, not the next */
    if (!isfinite(nnbc_plant_y(&m->plant))) {
        *msg = "non-finite position y";
        return NNBC_STEP_ERROR;
    }
    return fault_status(m, msg);
}

void nnbc_fmu_model_outputs(const nnbc_fmu_model_t *m, double *r)
{
    r[VR_Y] = nnbc_plant_y(&m->plant);
    r[VR_U] = m->ctrl.u;
    r[VR_COMPENSATION] = compensation(&m->ctrl);
    r[VR_FAULT] = (double)nnbc_ctrl_fault(&m->ctrl);
}
"""
    return h, c


def control_spec(kind: str, model, scenario=None, compensator: str | None = None,
                 identifier: str | None = None, stop_time: float = 8.0,
                 units=(None, None), seed: int = 0,
                 input_range_factor: float | None = None) -> FmuSpec:
    """The :class:`~nnbc.export.fmu.spec.FmuSpec` of the controller or the loop FMU.

    Parameters
    ----------
    kind : {"controller", "loop"}
    model : HWModel
        The plant closed in the loop FMU (the scenario's plant).
    scenario : Scenario
        Lead, command limits and compensator options (e.g.
        ``nnbc.scenario.spec.default()``, the paper's); the export layer does not
        import :mod:`nnbc.studies`, the caller passes it.
    compensator : str, optional
        The scenario's compensator to export (default ``"constant-bias"``).
    identifier : str, optional
        ``modelIdentifier`` (default ``nnbc_<kind>``).
    stop_time : float
        Default experiment stop time [s].
    units : (str or None, str or None)
        Units of the command and of the position.
    seed : int
        Seed of the initial weights of a stochastic compensator (the draw of ``nnbc
        run`` with this seed).
    input_range_factor : float, optional
        The physical range of the controller's inputs, as a multiple of the largest
        ``|ref|`` of the scenario's experiments (default: the C export's default): an
        input beyond it latches fault 2 and the loop stays closed in the degraded mode
        (the check is the C export's own, ``nnbc_ctrl.c``); the FMU states the range as
        the constants ``ref_limit`` and ``y_limit``.
    """
    from nnbc.errors import InputError
    from nnbc.export.c import generate

    if kind not in ("controller", "loop"):
        raise InputError(f"unknown kind {kind!r} (controller, loop)", key="kind")
    if scenario is None:
        raise InputError(f"export-fmu {kind}: needs a scenario (lead, compensators), e.g. "
                         "nnbc.scenario.spec.default()", key="scenario")
    scn = scenario
    name = compensator or DEFAULT_COMPENSATOR
    if name not in scn.compensators:
        raise InputError(f"not a compensator of the scenario (it has: "
                         f"{', '.join(sorted(scn.compensators))})", source="--compensator")
    extra = {} if input_range_factor is None else {"input_range_factor": input_range_factor}
    ctrl = generate(scn, name, real="double", seed=seed, **extra)
    limit = json.loads(ctrl["nnbc_export.json"]).get("input_limit")
    limits = () if limit is None or not math.isfinite(limit) else (
        Variable("ref_limit", "constant", float(limit),
                 "physical range of |ref| (the C export's NNBC_REF_LIMIT): beyond it the "
                 "controller latches fault 2 and holds the loop closed", units[1]),
        Variable("y_limit", "constant", float(limit),
                 "physical range of |y| (the C export's NNBC_Y_LIMIT): beyond it the "
                 "controller latches fault 2 and holds the loop closed", units[1]))
    if abs(model.ts - scn.plant.ts) > 0:
        raise InputError(f"the plant's Ts {model.ts} differs from the "
                         f"controller's {scn.plant.ts}", key="model.ts")
    u_unit, y_unit = units
    y0 = float(_f_out0(model))
    if kind == "controller":
        variables = (
            Variable("ref", "input", 0.0, "position reference", y_unit),
            Variable("y", "input", y0, "measured actuator (LVDT) position", y_unit),
            Variable("u", "output", 0.0, "valve command for the current sample", u_unit),
            Variable("compensation", "output", 0.0,
                     "bias compensation u - r (r: lead output) of the current sample "
                     "(after a fault: of the degraded mode)", u_unit),
            Variable("fault", "output", 0.0, _FAULT, integer=True),
            Variable("Ts", "constant", float(scn.plant.ts), "sample time", "s"),
            *limits,
        )
        h, c = _controller_c()
        feed = {v: ("ref", "y") for v in ("u", "compensation", "fault")}
        sources = {}
        desc = (f"nnbc controller: lead + {name} (scenario {scn.name}), the C export of "
                "nnbc export-c; sampled")
    else:
        a, b = model.edges
        if not model.has_deadzone:
            raise InputError("the plant has no dead zone (a, b)", key="model.input_nl")
        variables = (
            Variable("ref", "input", 0.0, "position reference", y_unit),
            Variable("y", "output", y0, "actuator (LVDT) position at the current sample",
                     y_unit),
            Variable("u", "output", 0.0, "valve command applied over the last step", u_unit),
            Variable("compensation", "output", 0.0,
                     "bias compensation u - r of the last step (after a fault: of the "
                     "degraded mode)", u_unit),
            Variable("fault", "output", 0.0, _FAULT, integer=True),
            Variable("a", "tunable", a, "true lower dead-zone edge of the valve (eq. 1)",
                     u_unit),
            Variable("b", "tunable", b, "true upper dead-zone edge of the valve (eq. 1)",
                     u_unit),
            Variable("Ts", "constant", float(model.ts), "sample time", "s"),
            *limits,
        )
        h, c = _loop_c()
        feed = {}
        sources = plant_sources(model)
        desc = (f"nnbc closed loop: lead + {name} (scenario {scn.name}) and the actuator "
                f"model '{model.name}', sampled")
    sources = {**sources, "nnbc_ctrl.h": ctrl["nnbc_ctrl.h"], "nnbc_ctrl.c": ctrl["nnbc_ctrl.c"]}
    return FmuSpec(
        identifier=identifier or f"nnbc_{kind}",
        model_name=f"nnbc {kind} {name}",
        description=f"{desc} at {scn.plant.ts:g} s",
        variables=variables,
        model_h=h,
        model_c=c,
        sources=sources,
        feedthrough=feed,
        ts=float(scn.plant.ts),
        stop_time=stop_time,
        documentation={"nnbc_ctrl.md": ctrl.get("README.md", "")},
    )


def _f_out0(model) -> float:
    from nnbc.model.plant import simulate_open_loop

    return simulate_open_loop(model, [model.null_bias])[0][0]
