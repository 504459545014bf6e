"""The classical loop (lead + constant null bias + Hammerstein-Wiener plant) built from
python-control's own blocks, as a reference for the compiled kernel.

* the plant is a discrete :func:`control.nlsys`: state = the four DF-II-transposed states
  of the linear block, update = dead zone then :func:`plant.lin_step`'s recurrence, output
  = the output polynomial of the first state.  The output does not depend on the current
  input (``num[0] == 0``), so the loop has no algebraic loop;
* the lead is the discrete LTI system :meth:`controllers.Lead.tf` (Tustin);
* the bias and the error are static blocks (``u = r + bias``, ``e = ref - y``);
* :func:`control.interconnect` wires them and :func:`control.input_output_response`
  runs the loop.

Sample ordering: python-control's discrete response gives ``y[k] = h(x[k])`` and
``x[k+1] = f(x[k], u[k])``, the kernel's order (``y[k]`` from the state before the
command of sample ``k``), so the two agree sample for sample, no shift.  The lead's
state-space realisation differs from the kernel's DF-II-transposed one, so the numbers
agree to rounding (about 1e-12), not bit for bit.

This path is slow (about 0.2 ms per sample); it exists to check and benchmark the kernel.
"""

from __future__ import annotations

import numpy as np

from nnbc.errors import InputError
from nnbc.model.plant import HWModel


def _check_plant(plant: HWModel):
    if plant.input_nl not in ("deadzone", "deadzone-printed", "none"):
        raise InputError(f"pyctrl: {plant.input_nl!r} not supported", key="plant.input_nl")
    if plant.output_nl not in ("poly", "none"):
        raise InputError(f"pyctrl: {plant.output_nl!r} not supported", key="plant.output_nl")
    if plant.pack().num[0] != 0.0:
        raise InputError("pyctrl: the plant needs at least one sample of delay (num[0] = 0)",
                         key="plant.num")


def plant_nlsys(plant: HWModel):
    """The plant as a discrete python-control ``nlsys`` (input ``u``, output ``y``)."""
    import control

    _check_plant(plant)
    pk = plant.pack()
    num, den = pk.num, pk.den
    nz = len(num) - 1
    a, b = plant.edges
    printed = plant.input_nl == "deadzone-printed"
    has_dz = plant.has_deadzone
    coeffs = np.asarray(plant.output_params, dtype=float) if plant.output_nl == "poly" else None

    def deadzone(u):
        if not has_dz:
            return u
        if printed:
            return 0.0 if a <= u <= b else u
        if u < a:
            return u - a
        if u > b:
            return u - b
        return 0.0

    def update(t, z, u, params):
        w = deadzone(float(u[0]))
        x = num[0] * w + z[0]
        zn = np.empty(nz)
        for i in range(nz - 1):
            zn[i] = num[i + 1] * w + z[i + 1] - den[i + 1] * x
        zn[nz - 1] = num[nz] * w - den[nz] * x
        return zn

    def output(t, z, u, params):
        x = z[0]  # num[0] == 0: x[k] depends on past commands only
        if coeffs is None:
            return np.array([x])
        acc = 0.0
        for c in coeffs:
            acc = acc * x + c
        return np.array([acc])

    return control.nlsys(update, output, inputs=["u"], outputs=["y"],
                         states=[f"z{i}" for i in range(nz)], dt=plant.ts, name="plant")


def classical_loop_system(plant: HWModel, lead, bias: float):
    """The interconnected closed loop: input ``ref``; outputs ``y``, ``r``, ``u``."""
    import control

    ts = plant.ts
    P = plant_nlsys(plant)
    C = control.tf2ss(lead.tf(ts), inputs=["e"], outputs=["r"], name="lead")
    bias = float(bias)
    B = control.nlsys(None, lambda t, x, r, p: np.array([r[0] + bias]), inputs=["r"],
                      outputs=["u"], dt=ts, name="bias")
    E = control.summing_junction(inputs=["ref", "-y"], output="e", dt=ts, name="error")
    return control.interconnect([P, C, B, E], inputs=["ref"], outputs=["y", "r", "u"],
                                dt=ts, name="classical-loop")


def python_control_loop(plant: HWModel, lead, bias: float, ref) -> dict:
    """Run the classical loop ``u = lead(ref - y) + bias`` on ``plant`` with python-control
    (zero initial state); returns ``{"t", "y", "r", "u"}`` arrays, one value per sample."""
    import control

    ref = np.asarray(ref, dtype=float)
    sys = classical_loop_system(plant, lead, bias)
    t = np.arange(len(ref)) * plant.ts
    resp = control.input_output_response(sys, t, ref, X0=0.0)
    out = np.atleast_2d(resp.outputs)
    return {"t": np.asarray(resp.time), "y": out[0], "r": out[1], "u": out[2]}
