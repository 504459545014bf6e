"""Environment models, condition keys, and one fault-injection test per fault model:
the loop stays finite, the event is recorded in ``meta["events"]``, and the run is
identical to the undisturbed one until the event and differs after it."""

import math

import numpy as np
import pytest

from nnbc.model import environment as env
from nnbc.scenario.spec import CONDITION_KEYS, ScenarioError, build
from nnbc.sim.simulate import simulate
from nnbc.studies.experiments import run_case

PULSE = {"kind": "pulse", "duration": 1.2, "pos_start": 0.1, "pos_end": 0.6,
         "neg_start": 0.7, "neg_end": 1.1}


def test_coefficients_match_the_notes():
    # 2-3 % of rated per 55 K -> 2.5 %; rated current = 1 command unit
    assert env.null_shift(env.T_REF + 55.0) == pytest.approx(0.025 * env.U_RATED)
    # +-2 % over 80-110 % of supply pressure: -2 % at 80 %, +1 % at 110 %
    assert env.null_shift(pressure=0.8) == pytest.approx(-0.02 * env.U_RATED)
    assert env.null_shift(pressure=1.1) == pytest.approx(0.01 * env.U_RATED)
    assert env.null_shift() == 0.0
    assert 0.02 <= env.HYSTERESIS_TYPICAL <= 0.03
    assert set(CONDITION_KEYS) == set(env.KEYS)


def test_profiles():
    t = np.arange(11) * 0.1
    r = env.ramp(t, 20.0, 40.0, 0.2, 0.6)
    assert r[0] == 20.0 and r[-1] == 40.0 and r[4] == pytest.approx(30.0)
    s = env.step(t, 1.0, 0.8, 0.5)
    assert list(s[:5]) == [1.0] * 5 and list(s[5:]) == [0.8] * 6
    c = env.creep(t, 0.1, 0.5)
    assert c[5] == 0.0 and c[-1] == pytest.approx(0.05)
    m, w = env.dropout_mask(1000, 1e-3, 0.1, 20.0, period=0.3)
    assert w == [(100, 120), (400, 420), (700, 720)] and m.sum() == 60
    sp, w = env.spikes(100, 0.01, 0.5, 2.0, samples=3)
    assert w == [(50, 53)] and sp.sum() == pytest.approx(6.0)


def _scn(cond):
    return build({"conditions": {"nominal": {}, "fault": cond},
                  "experiments": {"pulse": PULSE}})


def _first_diff(a, b):
    d = np.flatnonzero(a != b)
    return int(d[0]) if len(d) else None


FAULTS = {
    "thermal_ramp": ({"temperature": 40.0, "temperature_end": 200.0,
                      "temperature_ramp_start": 0.3, "temperature_ramp_end": 0.9}, 0.3),
    "pressure_step": ({"pressure": 1.0, "pressure_step": 0.5, "pressure_step_time": 0.8}, 0.8),
    "creep": ({"creep_rate": 0.2, "creep_start": 0.8}, 0.8),
    "hysteresis": ({"hysteresis": 0.05}, 0.0),
    "dropout": ({"dropout_start": 0.2, "dropout_ms": 30.0}, 0.2),
    "spike": ({"spike_time": 0.3, "spike_amplitude": 0.8, "spike_samples": 2}, 0.3),
}


@pytest.mark.parametrize("kind", sorted(FAULTS))
def test_fault_injection(kind):
    vals, t_event = FAULTS[kind]
    scn = _scn(vals)
    for comp in scn.compensators:
        base = run_case(scn, "nominal", "pulse", comp, 0)
        res = run_case(scn, "fault", "pulse", comp, 0)
        assert not res.diverged, res.cause
        for k in ("y", "u", "r", "diag"):
            assert np.all(np.isfinite(getattr(res, k)))
        assert all(v is None or math.isfinite(v) for v in res.metrics.values())
        ev = [e for e in res.meta["events"] if e["kind"] == kind]
        assert ev, res.meta["events"]
        t0 = ev[0].get("t", ev[0].get("t_start", 0.0))
        assert t0 == pytest.approx(t_event)
        k = _first_diff(base.u, res.u)
        assert k is not None, "the fault changed nothing"
        # the command sees the fault the sample after it acts on the measurement
        # (sensor faults) or once the command crosses the moved edge (zone shifts)
        assert res.t[k] >= t_event - 1e-9


def test_noise_quantisation_and_saturation_events():
    scn = _scn({"noise_std": 0.01, "quantization": 0.01, "u_min": 0.3, "u_max": 1.1})
    for comp in scn.compensators:
        res = run_case(scn, "fault", "pulse", comp, 2)
        assert not res.diverged
        assert np.all(np.isfinite(res.y))
        assert res.u.min() >= 0.3 and res.u.max() <= 1.1
        assert res.u.max() == 1.1  # saturation active


def test_repeated_dropout_events_recorded():
    scn = _scn({"dropout_start": 0.1, "dropout_ms": 5.0, "dropout_period": 0.25})
    res = run_case(scn, "fault", "pulse", "constant-bias", 0)
    dr = [e for e in res.meta["events"] if e["kind"] == "dropout"]
    assert [round(e["t_start"], 6) for e in dr] == [0.1, 0.35, 0.6, 0.85, 1.1]
    assert all(e["samples"] == 50 for e in dr)


def test_nonfinite_injection_stops_the_run_and_records_it():
    scn = _scn({})
    t, ref = scn.experiments["pulse"].reference(scn.plant.ts)
    spike = np.zeros(len(t))
    spike[3000] = np.inf
    res = simulate(scn.plant, scn.lead, scn.compensators["lead-integral"], ref,
                   extra_noise=spike)
    assert res.diverged and res.fault_time == pytest.approx(0.3)
    assert res.cause == "non-finite EHSV command"
    assert np.all(np.isfinite(res.y))


BAD = [
    ({"temperature": "hot"}, "temperature: expected a number"),
    ({"temperature": 500.0}, "temperature: 500.0 degC is outside"),
    ({"temperature_end": 80.0}, "temperature_end: needs temperature"),
    ({"temperature": 20.0, "temperature_end": 80.0, "temperature_ramp_start": 5.0,
      "temperature_ramp_end": 1.0}, "temperature_ramp_end: must be after"),
    ({"pressure_step": 0.8}, "pressure_step: needs pressure_step_time"),
    ({"pressure_step_time": 1.0}, "pressure_step_time: needs pressure_step"),
    ({"pressure": 0.0}, "pressure: relative supply pressure 0.0 is outside"),
    ({"creep_start": 1.0}, "creep_start: needs creep_rate"),
    ({"hysteresis": -0.1}, "hysteresis: must be >= 0"),
    ({"noise_std": -1.0}, "noise_std: must be >= 0"),
    ({"quantization": float("nan")}, "quantization: must be finite"),
    ({"u_min": 1.0, "u_max": 0.5}, "u_min: must be below u_max"),
    ({"dropout_ms": 10.0}, "dropout_ms: needs dropout_start"),
    ({"dropout_start": 1.0, "dropout_ms": 0.0}, "dropout_ms: must be positive"),
    ({"dropout_start": 1.0, "dropout_ms": 100.0, "dropout_period": 0.05},
     "dropout_period: must be longer"),
    ({"spike_time": 1.0}, "spike_time: needs spike_amplitude"),
    ({"spike_amplitude": 1.0}, "spike_amplitude: needs spike_time"),
    ({"spike_time": 1.0, "spike_amplitude": 1.0, "spike_samples": 1.5},
     "spike_samples: expected an integer"),
    ({"spike_time": 1.0, "spike_amplitude": 1.0, "spike_samples": 0},
     "spike_samples: must be at least 1"),
    ({"temprature": 20.0}, "temprature: unknown key"),
    ({"offset": 1125899906842624.0}, "offset: |offset| must be at most 1"),
    ({"creep_rate": -5.0}, "creep_rate: |creep_rate| must be at most 1"),
]


@pytest.mark.parametrize("cond,msg", BAD)
def test_bad_condition_keys_name_file_and_key(cond, msg):
    with pytest.raises(ScenarioError) as exc:
        build({"conditions": {"c": cond}}, source="x.toml")
    text = str(exc.value)
    assert text.startswith("x.toml: conditions.c.") and msg in text, text


def test_condition_limits_combine_with_plant_limits():
    with pytest.raises(ScenarioError, match="conditions.c.u_max"):
        build({"plant": {"u_min": 0.5}, "conditions": {"c": {"u_max": 0.4}}})
    scn = build({"plant": {"u_min": 0.2, "u_max": 1.2}, "conditions": {"c": {"u_max": 1.0}}})
    kw = scn.conditions["c"].inputs(scn.plant, np.arange(10) * 1e-4, 0.0, scn.u_limits).kwargs()
    assert kw["u_limits"] == (0.2, 1.0)
