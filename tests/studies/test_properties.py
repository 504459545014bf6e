"""Property-based tests (hypothesis): the scenario loader, the signal generators and the
dead-zone / inverse pair."""

import math
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from nnbc.kernels.plant import input_nl
from nnbc.model import environment as env
from nnbc.scenario.references import REFERENCES, make_reference, reference_options, time_grid
from nnbc.scenario.spec import CONDITION_KEYS, ScenarioError, build, load

FAST = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
#: building a scenario designs the lead and checks margins: fewer examples
LOADER = settings(FAST, max_examples=30)

# ------------------------------------------------------------------ scenario loader
any_value = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                      st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5),
                      st.lists(st.integers(), max_size=2))
cond_keys = st.sampled_from(sorted(CONDITION_KEYS) + ["bogus", "offst"])


@LOADER
@given(st.dictionaries(cond_keys, any_value, max_size=5))
@example({"offset": 1125899906842624.0})  # found by hypothesis: the zone collapsed to a == b
def test_condition_tables_load_or_raise_scenario_error(cond):
    """Any condition table either builds a scenario whose conditions give finite edges
    and inputs, or raises ScenarioError naming the file and the condition -- nothing
    else escapes."""
    try:
        scn = build({"conditions": {"c": cond}, "experiments": {"s": {"kind": "step",
                                                                       "duration": 0.01}}},
                    source="p.toml")
    except ScenarioError as exc:
        assert str(exc).startswith("p.toml: conditions.c"), str(exc)
        return
    t = np.arange(100) * scn.plant.ts
    c = scn.conditions["c"]
    ci = c.inputs(scn.plant, t, scn.noise_std, scn.u_limits)
    kw, events = ci.kwargs(), ci.events
    a, b = (np.broadcast_to(x, t.shape) for x in kw["edges"])
    assert np.all(np.isfinite(a)) and np.all(a < b)
    assert kw["noise_std"] >= 0 and kw["quant"] >= 0 and kw["hysteresis"] >= 0
    assert isinstance(events, list)


finite = st.floats(-1e3, 1e3, allow_nan=False)
valid_cond = st.fixed_dictionaries({}, optional={
    "offset": st.floats(-0.2, 0.2), "temperature": st.floats(-60, 200),
    "pressure": st.floats(0.05, 2.0), "hysteresis": st.floats(0, 0.1),
    "noise_std": st.floats(0, 0.05), "quantization": st.floats(0, 0.01),
    "creep_rate": st.floats(-0.1, 0.1)})


@LOADER
@given(valid_cond)
def test_valid_conditions_round_trip_through_toml(tmp_path_factory, cond):
    path = tmp_path_factory.mktemp("scn") / "s.toml"
    lines = ["[conditions.c]"] + [f"{k} = {v!r}" for k, v in cond.items()]
    lines += ["[experiments.s]", 'kind = "step"', "duration = 0.01"]
    path.write_text("\n".join(lines) + "\n")
    assert tomllib.loads(path.read_text())["conditions"]["c"] == cond
    scn = load(path)
    c = scn.conditions["c"]
    assert c.values == {"offset": 0.0, **cond}
    t = np.arange(50) * scn.plant.ts
    a, b = c.edges(scn.plant, t)
    shift = cond.get("offset", 0.0) + env.null_shift(cond.get("temperature", env.T_REF),
                                                     cond.get("pressure", 1.0))
    shift = shift + env.creep(t, cond.get("creep_rate", 0.0))
    assert np.allclose(a, scn.plant.edges[0] + shift, rtol=0, atol=1e-12)
    assert np.allclose(b - a, scn.plant.edges[1] - scn.plant.edges[0], rtol=0, atol=1e-12)


@LOADER
@given(st.binary(max_size=200))
def test_arbitrary_bytes_never_escape_as_other_errors(tmp_path_factory, raw):
    path = tmp_path_factory.mktemp("scn") / "junk.toml"
    path.write_bytes(raw)
    try:
        load(path)
    except ScenarioError as exc:
        assert str(exc).startswith(str(path))


# ------------------------------------------------------------------ signal generators
@FAST
@given(st.sampled_from(["pulse", "sine", "step", "chirp"]), st.floats(0.001, 0.05),
       st.data())
def test_references_are_finite_with_one_value_per_sample(kind, duration, data):
    opts = {}
    for key, default in reference_options(kind).items():
        if isinstance(default, str) or not data.draw(st.booleans()):
            continue
        opts[key] = data.draw(finite)
    t = time_grid(duration, 1e-4)
    try:
        ref = make_reference(t, kind, opts)
    except ValueError as exc:
        assert str(exc).startswith("reference"), str(exc)
        return
    assert ref.shape == t.shape and np.all(np.isfinite(ref))


@FAST
@given(st.floats(-5, 5), st.floats(-2, 2), st.floats(0, 0.5), st.floats(0.01, 0.5))
def test_pulse_takes_only_three_levels(amp, offset, start, width):
    t = time_grid(1.5, 1e-3)
    ref = make_reference(t, "pulse", {"amplitude": amp, "offset": offset, "pos_start": start,
                                      "pos_end": start + width, "neg_start": start + width,
                                      "neg_end": start + 2 * width})
    assert set(np.unique(ref)) <= {offset, offset + amp, offset - amp}


@FAST
@given(st.floats(0.01, 2), st.floats(0.01, 20), st.floats(-2, 2))
def test_sine_is_bounded(amp, f, offset):
    t = time_grid(0.5, 1e-4)
    ref = make_reference(t, "sine", {"amplitude": amp, "frequency": f, "offset": offset})
    assert np.all(np.abs(ref - offset) <= amp * (1 + 1e-12))


@FAST
@given(st.floats(-100, 100), st.floats(-100, 100), st.floats(0, 2), st.floats(0, 2))
def test_ramp_stays_between_its_ends(v0, v1, t0, dt):
    t = np.linspace(0, 3, 301)
    r = env.ramp(t, v0, v1, t0, t0 + dt)
    lo, hi = min(v0, v1), max(v0, v1)
    assert np.all((r >= lo - 1e-9) & (r <= hi + 1e-9))
    if t0 + dt <= 3:  # the ramp has ended by the last sample
        assert r[-1] == pytest.approx(v1)
    if t0 > 0:  # and has not begun at the first
        assert r[0] == pytest.approx(v0)


@FAST
@given(st.integers(1, 5000), st.floats(0, 1), st.floats(0.1, 100), st.floats(0, 0.5))
def test_dropout_windows_are_inside_and_sized(n, start, ms, period):
    ts = 1e-4
    assume(period == 0 or period > ms * 1e-3)
    mask, wins = env.dropout_mask(n, ts, start, ms, period)
    assert mask.shape == (n,) and mask.sum() == sum(k1 - k0 for k0, k1 in wins)
    for k0, k1 in wins:
        assert 0 <= k0 < k1 <= n
        assert k1 - k0 <= max(1, round(ms * 1e-3 / ts))


# ---------------------------------------------------------- dead zone and its inverse
edges = st.tuples(st.floats(-10, 10), st.floats(1e-6, 10)).map(lambda p: (p[0], p[0] + p[1]))


def _D(u, a, b, form="continuous"):
    kind = 1 if form == "continuous" else 2
    return input_nl(kind, np.zeros(2), float(u), a, b)  # the compiled plant kernel


@FAST
@given(st.floats(-50, 50).filter(lambda w: w != 0), edges)
def test_deadzone_of_inverse_is_w_to_rounding(w, ab):
    a, b = ab
    u = float(env.deadzone_inverse(w, a, b))
    got = _D(u, a, b)
    assert got == float(env.deadzone(u, a, b))  # compiled kernel == numpy reference
    # D(D^-1(w)) = fl(fl(b + w) - b): two roundings, half an ulp of the command u = b + w
    # and half an ulp of the result (the subtraction is exact when b and u are within a
    # factor 2, Sterbenz)
    assert abs(got - w) <= 0.5 * math.ulp(u) + 0.5 * math.ulp(w)
    assert math.copysign(1, got) == math.copysign(1, w) or got == 0


@FAST
@given(st.integers(-2**20, 2**20).filter(lambda i: i != 0), st.integers(-2**20, 2**20),
       st.integers(1, 2**20))
def test_deadzone_of_inverse_is_exact_on_dyadic_values(iw, ia, iwidth):
    """With w, a, b multiples of 2^-20 below 2^21 every operation is exact: D(D^-1(w)) == w."""
    s = 2.0 ** -20
    w, a, b = iw * s, ia * s, (ia + iwidth) * s
    for form in ("continuous", "printed"):
        if form == "printed" and w != 0 and a <= w <= b:
            with pytest.raises(ValueError):
                env.deadzone_inverse(w, a, b, form)
            continue
        if form == "printed" and not (w < a or w > b):
            continue
        u = float(env.deadzone_inverse(w, a, b, form))
        assert _D(u, a, b, form) == w


@FAST
@given(st.floats(-50, 50), edges)
def test_inverse_of_deadzone_outside_the_zone(u, ab):
    a, b = ab
    w = _D(u, a, b)
    if a <= u <= b:
        assert w == 0.0
        assert a <= float(env.deadzone_inverse(w, a, b)) <= b
    else:
        assert abs(float(env.deadzone_inverse(w, a, b)) - u) <= math.ulp(u) + math.ulp(b) \
            + math.ulp(a)


def test_inverse_rejects_bad_edges_and_forms():
    with pytest.raises(ValueError, match="a < b"):
        env.deadzone_inverse(0.1, 1.0, 1.0)
    with pytest.raises(ValueError, match="form"):
        env.deadzone_inverse(0.1, 0.0, 1.0, "smooth")


def test_known_references_covered():
    assert {"pulse", "sine", "step", "chirp"} <= set(REFERENCES)
