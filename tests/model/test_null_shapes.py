"""The valve's real null regions (docs/model.md, "Real valve null regions"): the compiled
plant stage against an independent numpy evaluation written here, continuity,
monotonicity, the limits, the wiring into the single-run and lanes loops (the logged
position rebuilt from the logged command with scipy.signal.lfilter), and the scenario
keys' errors."""

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from nnbc.kernels.codes import NullShape
from nnbc.kernels.plant import eq1_dead_zone, valve_null_flow
from nnbc.kernels.records import IDEAL_NULL, ValveNull
from nnbc.model import environment as env
from nnbc.scenario.spec import ScenarioError, build

A, B = 0.6447, 0.7445
H = 0.5 * (B - A)
C = 0.5 * (A + B)


def _numpy_flow(u, shape, a=A, b=B, s=0.0, p=1.0, g=1.0, fg=1.0, sr=1.0):
    """Independent evaluation of each shape (not the kernel's formulas: numpy's
    logaddexp for the softplus, np.interp through the underlap's breakpoints)."""
    u = np.asarray(u, dtype=float)
    if shape == "ideal":
        up, lo = np.clip(u - b, 0, None), np.clip(a - u, 0, None)
    elif shape == "smooth":
        up = s * np.logaddexp(0.0, (u - b) / s)
        lo = s * np.logaddexp(0.0, (a - u) / s)
    elif shape == "overlap":
        up, lo = np.clip(u - b, 0, None) ** p, np.clip(a - u, 0, None) ** p
    elif shape == "underlap":
        c, h, far = 0.5 * (a + b), 0.5 * (b - a), 100.0
        up = np.interp(u, [c, b, b + far], [0.0, g * h, g * h + far])
        lo = np.interp(u, [a - far, a, c], [g * h + far, g * h, 0.0])
    return fg * (up - sr * lo)


_CODE = {"ideal": 0, "smooth": 1, "overlap": 2, "underlap": 3}  # docs/model.md


def test_shape_codes_spelled_as_the_condition_key():
    assert {s.spelled: int(s) for s in NullShape} == _CODE
    assert env.NULL_SHAPES == {s.spelled: s for s in NullShape}


def _kernel_flow(u, shape, a=A, b=B, s=0.0, p=1.0, g=1.0, fg=1.0, sr=1.0):
    return np.array([valve_null_flow(float(x), a, b, _CODE[shape], s, p, g, fg, sr)
                     for x in np.asarray(u, dtype=float)])


CASES = [("ideal", {}), ("ideal", {"fg": 0.7, "sr": 0.5}),
         ("smooth", {"s": H / 4}), ("smooth", {"s": 0.003, "fg": 1.3, "sr": 2.0}),
         ("overlap", {"p": 1.5}), ("overlap", {"p": 2.5, "fg": 0.6, "sr": 0.8}),
         ("underlap", {"g": 3.0}), ("underlap", {"g": 1.7, "fg": 0.9, "sr": 1.4})]


@pytest.mark.parametrize("shape,par", CASES)
def test_kernel_stage_equals_independent_numpy(shape, par):
    u = np.concatenate([np.linspace(A - 1.5, B + 1.5, 3001), [A, B, C],
                        np.linspace(A - 1e-3, B + 1e-3, 1001)])
    want = _numpy_flow(u, shape, **par)
    got = _kernel_flow(u, shape, **par)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("shape,par", CASES)
def test_continuous_and_monotonic(shape, par):
    u = np.linspace(A - 0.3, B + 0.3, 20001)
    w = _kernel_flow(u, shape, **par)
    assert np.all(np.diff(w) >= 0.0), "the flow never decreases with the command"
    du = u[1] - u[0]
    slope_max = par.get("fg", 1.0) * max(1.0, par.get("sr", 1.0)) * max(
        par.get("g", 1.0), par.get("p", 1.0) * 0.3 ** (par.get("p", 1.0) - 1.0) + 1.0)
    assert np.max(np.abs(np.diff(w))) <= 1.01 * slope_max * du  # no jump anywhere
    for edge in (A, B, C):  # both sides of each breakpoint meet
        eps = 1e-12
        lo, hi = _kernel_flow([edge - eps, edge + eps], shape, **par)
        assert abs(hi - lo) <= 1e-10


@pytest.mark.parametrize("shape,par", CASES)
def test_zero_flow_at_the_null_and_signs(shape, par):
    """Flow 0 at the centre for symmetric sides (and inside [a, b] for ideal/overlap);
    positive above the zone, negative below."""
    w_c = _kernel_flow([C], shape, **par)[0]
    if par.get("sr", 1.0) == 1.0:
        assert abs(w_c) <= 1e-15  # (C - b and a - C differ by a rounding)
    assert _kernel_flow([B + 0.1], shape, **par)[0] > 0
    assert _kernel_flow([A - 0.1], shape, **par)[0] < 0
    if shape in ("ideal", "overlap"):
        assert np.all(_kernel_flow(np.linspace(A, B, 101), shape, **par) == 0.0)


def test_ideal_with_unit_gains_is_eq1_bit_for_bit():
    u = np.concatenate([np.linspace(-2, 3, 5001), [A, B, C, np.nextafter(A, 0),
                                                    np.nextafter(B, 9)]])
    for x in u:
        assert valve_null_flow(x, A, B, NullShape.IDEAL, 0.0, 1.0, 1.0, 1.0, 1.0) == \
            eq1_dead_zone(x, A, B)


def test_smooth_tends_to_eq1():
    """The softplus is centred on the edges: its largest distance to eq. (1) is s ln 2,
    at the edges, so it tends to eq. (1) as the smoothing goes to 0."""
    u = np.linspace(A - 0.5, B + 0.5, 4001)
    eq1 = _numpy_flow(u, "ideal")
    for s in (0.02, 0.005, 1e-4, 1e-6):
        w = _kernel_flow(u, "smooth", s=s)
        err = np.max(np.abs(w - eq1))
        assert err <= s * math.log(2) * (1 + 1e-9)
        at_b = s * (math.log(2) - math.log1p(math.exp(-2 * H / s)))  # minus the lower side
        assert abs(_kernel_flow([B], "smooth", s=s)[0] - at_b) <= 1e-15
    far = _kernel_flow([B + 1.0, A - 1.0], "smooth", s=H / 4)
    assert np.allclose(far, [1.0, -1.0], atol=1e-12)


def test_shape_gains():
    """What "gain" means: underlap's slope inside the band is null_gain times the slope
    outside; overlap's flow equals the ideal's one command unit beyond the edge, its
    slope there is the exponent; flow_gain scales, side_gain_ratio the lower side."""
    d = 1e-6
    for g in (1.5, 3.0):
        w = _kernel_flow([C, C + d, B + 0.2, B + 0.2 + d], "underlap", g=g)
        assert abs((w[1] - w[0]) / d - g) < 1e-6
        assert abs((w[3] - w[2]) / d - 1.0) < 1e-6
    w = _kernel_flow([B + 1.0, B + 1.0 + d], "overlap", p=1.5)
    assert abs(w[0] - 1.0) < 1e-15 and abs((w[1] - w[0]) / d - 1.5) < 1e-5
    u = np.linspace(A - 0.5, B + 0.5, 101)
    for shape, par in (CASES[0], CASES[4], CASES[6]):  # one side flows at a time
        base = _kernel_flow(u, shape, **par)
        scaled = _kernel_flow(u, shape, **{**par, "fg": 0.5, "sr": 0.25})
        np.testing.assert_allclose(scaled, np.where(base > 0, 0.5, 0.125) * base,
                                   rtol=1e-14)


# ---------------------------------------------------------------- condition keys
def test_condition_keys_build_the_record():
    assert env.valve_null({}, A, B) == IDEAL_NULL
    assert env.valve_null({"null_shape": "ideal", "flow_gain": 1.0}, A, B) == IDEAL_NULL
    vn = env.valve_null({"null_shape": "smooth"}, A, B)
    assert vn.shape == NullShape.SMOOTH and vn.smoothing == pytest.approx(H / 4, rel=1e-15)
    vn = env.valve_null({"null_shape": "smooth", "width_scale": 0.4}, A, B)
    assert vn.smoothing == pytest.approx(0.4 * H / 4, rel=1e-15)
    assert env.valve_null({"null_shape": "overlap"}, A, B).exponent == 1.5
    assert env.valve_null({"null_shape": "underlap"}, A, B).gain == 3.0
    vn = env.valve_null({"flow_gain": math.sqrt(0.8), "side_gain_ratio": 0.7}, A, B)
    assert (vn.shape, vn.flow_gain, vn.side_ratio) == (NullShape.IDEAL, math.sqrt(0.8), 0.7)


@pytest.mark.parametrize("cond,key", [
    ({"null_shape": "round"}, "null_shape"),
    ({"null_shape": 1}, "null_shape"),
    ({"null_smoothing": 0.01}, "null_smoothing"),
    ({"null_shape": "smooth", "null_smoothing": 0.0}, "null_smoothing"),
    ({"null_shape": "smooth", "null_smoothing": -0.01}, "null_smoothing"),
    ({"null_shape": "overlap", "null_exponent": 0.5}, "null_exponent"),
    ({"null_shape": "underlap", "null_exponent": 2.0}, "null_exponent"),
    ({"null_shape": "underlap", "null_gain": 0.5}, "null_gain"),
    ({"null_gain": 2.0}, "null_gain"),
    ({"side_gain_ratio": 0.0}, "side_gain_ratio"),
    ({"flow_gain": -1.0}, "flow_gain"),
    ({"flow_gain": "high"}, "flow_gain"),
    ({"flow_gain": math.inf}, "flow_gain"),
])
def test_bad_condition_keys_name_the_key(cond, key):
    with pytest.raises(ScenarioError) as exc:
        build({"conditions": {"v": cond}}, source="s.toml")
    assert str(exc.value).startswith(f"s.toml: conditions.v.{key}:"), str(exc.value)


def test_a_real_null_needs_the_continuous_dead_zone():
    from nnbc.errors import InputError
    from nnbc.model.plant import paper_model
    from nnbc.sim.simulate import simulate

    scn = build({})
    vn = env.valve_null({"null_shape": "overlap"}, A, B)
    with pytest.raises(InputError, match="continuous dead zone"):
        simulate(paper_model("printed"), scn.lead, None, np.zeros(10), valve_null=vn)
    with pytest.raises(InputError):
        simulate(scn.plant, scn.lead, None, np.zeros(10),
                 valve_null=ValveNull(NullShape.SMOOTH, 0.0, 1.0, 1.0, 1.0, 1.0))


# ------------------------------------------------------------------- loop wiring
_SHAPES = [{"null_shape": "smooth", "side_gain_ratio": 0.8},
           {"null_shape": "overlap", "flow_gain": 0.9},
           {"null_shape": "underlap", "null_gain": 2.0},
           {"flow_gain": math.sqrt(0.7), "side_gain_ratio": 1.2}]


def _numpy_plant(scn, u, vals, a, b):
    """The position the plant gives for the logged commands, rebuilt independently:
    the numpy shape, scipy.signal.lfilter's linear block, numpy's polynomial."""
    shape = vals.get("null_shape", "ideal")
    par = {"fg": vals.get("flow_gain", 1.0), "sr": vals.get("side_gain_ratio", 1.0)}
    if shape == "smooth":
        par["s"] = vals.get("null_smoothing", 0.25 * 0.5 * (b - a))
    if shape == "overlap":
        par["p"] = vals.get("null_exponent", 1.5)
    if shape == "underlap":
        par["g"] = vals.get("null_gain", 3.0)
    w = _numpy_flow(u, shape, a=a, b=b, **par)
    x = lfilter(scn.plant.num, scn.plant.den, w)
    return np.polyval(scn.plant.output_params, x)


@pytest.mark.parametrize("vals", _SHAPES)
def test_single_run_loop_applies_the_shape(vals):
    from nnbc.sim.simulate import simulate

    scn = build({"conditions": {"v": {**vals, "offset": 0.01}}})
    t, ref = scn.experiments["pulse"].reference(scn.plant.ts)
    ci = scn.conditions["v"].inputs(scn.plant, t)
    kw, events = ci.kwargs(), ci.events
    assert any(e["kind"] == "valve_null" for e in events)
    res = simulate(scn.plant, scn.lead, scn.compensators["lead-integral"], ref, **kw)
    assert res.fault == 0
    a, b = A + 0.01, B + 0.01
    y = _numpy_plant(scn, res.u, vals, a, b)
    np.testing.assert_allclose(res.y, y, rtol=0, atol=1e-9)
    ideal = simulate(scn.plant, scn.lead, scn.compensators["lead-integral"], ref,
                     edges=(a, b))
    assert not np.array_equal(ideal.y, res.y)  # the shape is applied


def test_lanes_apply_the_shape_and_equal_single_runs(monkeypatch):
    import nnbc.sim.driver as driver
    from nnbc.sim.simulate import MIN_LANES, simulate, simulate_lanes

    used = []

    class Spy(driver.Lanes):
        def __init__(self, loops, cols=None):
            used.append(len(loops))
            super().__init__(loops, cols)

    monkeypatch.setattr(driver, "Lanes", Spy)

    vals = {"null_shape": "underlap", "side_gain_ratio": 0.9}
    scn = build({"conditions": {"v": vals},
                 "experiments": {"p": {"kind": "pulse", "duration": 1.2, "pos_start": 0.1,
                                       "pos_end": 0.6, "neg_start": 0.7,
                                       "neg_end": 1.1}}})
    t, ref = scn.experiments["p"].reference(scn.plant.ts)
    kw = scn.conditions["v"].inputs(scn.plant, t).kwargs()
    comp = scn.compensators["nn-tracking"]
    seeds = list(range(MIN_LANES))
    lanes = simulate_lanes(scn.plant, scn.lead, comp, ref, seeds, **kw)
    assert used == [MIN_LANES]  # the lanes kernel ran them
    for s in (0, MIN_LANES - 1):
        one = simulate(scn.plant, scn.lead, comp, ref, seed=s, **kw)
        for k in ("y", "u", "r", "diag"):
            assert np.array_equal(getattr(one, k), getattr(lanes[s], k)), k
        y = _numpy_plant(scn, lanes[s].u, vals, A, B)
        np.testing.assert_allclose(lanes[s].y, y, rtol=0, atol=1e-9)


@pytest.mark.skipif(__import__("shutil").which("gcc") is None,
                    reason="needs gcc (apt-get install gcc; .ci/install-system)")
@pytest.mark.parametrize("name", ["lead-integral", "nn-zone"])
def test_sil_loop_has_the_real_null_region(tmp_path, name):
    """The C controller closed with the plant stages (``nnbc verify-c``'s SIL loop) sees
    the condition's null region: bit-identical to the kernel's run, and not the ideal
    valve's run."""
    from nnbc.export import c as cexp
    from nnbc.export import sil
    from nnbc.sim.simulate import simulate

    scn = build({"name": "valve", "conditions": {"rig": {
        "null_shape": "smooth", "side_gain_ratio": 0.8, "flow_gain": 0.9, "offset": 0.02}},
        "experiments": {"pulse": {"kind": "pulse", "duration": 1.5, "pos_start": 0.2,
                                  "pos_end": 0.8, "neg_start": 1.0, "neg_end": 1.4}}})
    d = tmp_path / name
    cexp.write_export(cexp.generate(scn, name, "double", 0), d)
    ctrl = sil.CController(sil.build_shared(d, d / "b", "gcc"), "double")
    (label, t, ref, edges, kw), = sil.cases(scn, long_seconds=0)[0]
    assert kw["valve_null"].shape == NullShape.SMOOTH
    rec = sil.compare_case(ctrl, scn, name, 0, label, t, ref, edges, "double", inputs=kw)
    assert rec["bit_identical_u"] and rec["bit_identical_y"] and rec["c_fault"] == 0, rec
    a, b = (np.broadcast_to(np.asarray(e, dtype=float), ref.shape) for e in edges)
    _, u_ideal, *_ = sil.run_loop(ctrl, scn.plant, ref, a, b)
    py = simulate(scn.plant, scn.lead, scn.compensators[name], ref, **kw)
    assert not np.array_equal(u_ideal, py.u)


def test_simulate_condition_sets_the_null_region():
    """simulate(..., condition={...}) takes the null-region keys as the scenario does:
    the same run as the record given directly, an unknown shape or a key of another
    shape one error naming it, and the record beside a condition refused."""
    from nnbc.errors import InputError
    from nnbc.scenario.spec import default
    from nnbc.sim.simulate import simulate

    scn = default()
    t, ref = scn.experiments["pulse"].reference(scn.plant.ts)
    ref = ref[:8000]
    cond = {"null_shape": "overlap", "null_exponent": 2.0, "flow_gain": 0.8}
    by_cond = simulate(scn.plant, scn.lead, "lead-integral", ref, condition=cond)
    vn = env.valve_null(cond, *scn.plant.edges)
    assert vn == ValveNull(int(NullShape.OVERLAP), 0.0, 2.0, 1.0, 0.8, 1.0)
    direct = simulate(scn.plant, scn.lead, "lead-integral", ref, valve_null=vn)
    assert np.array_equal(by_cond.y, direct.y) and np.array_equal(by_cond.u, direct.u)
    assert any(e["kind"] == "valve_null" for e in by_cond.meta["events"])
    for bad, key in (({"null_shape": "round"}, "condition.null_shape"),
                     ({"null_shape": "smooth", "null_gain": 2.0}, "condition.null_gain"),
                     ({"flow_gain": 0.0}, "condition.flow_gain")):
        with pytest.raises(InputError) as ei:
            simulate(scn.plant, scn.lead, "lead-integral", ref, condition=bad)
        assert ei.value.key == key, (bad, ei.value.key)
    with pytest.raises(InputError) as ei:
        simulate(scn.plant, scn.lead, "lead-integral", ref, condition=cond, valve_null=vn)
    assert ei.value.key == "valve_null"
