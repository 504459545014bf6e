"""Software in the loop (``nnbc verify-c``, :mod:`nnbc.export.sil`): the generated C,
compiled for the host, equals the compiled kernel bit for bit in double (and stays in
its band in float), faults latch, estimates and warm start agree.

Needs gcc (``apt-get install gcc``); the tests that need more say so when they skip."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from export_helpers import (
    REQUIRED,
    ROOT,
    _define,
    _export,
    needs_cc,
)

from nnbc.compensators.base import Context
from nnbc.export import c as cexp
from nnbc.export import sil
from nnbc.sim.simulate import rngs, simulate


# ------------------------------------------------------------------ SIL
@pytest.fixture(scope="module")
def built(scn, tmp_path_factory):
    """Host builds of the required compensators (double), nn-tracking-sigma and nn-zone
    (float)."""
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc: apt-get install gcc")
    tmp = tmp_path_factory.mktemp("sil")
    out = {}
    for name, real in [(n, "double") for n in REQUIRED] + [("nn-tracking-sigma", "float"),
                                                            ("nn-zone", "float")]:
        d = _export(scn, tmp, name, real)
        out[name, real] = sil.CController(sil.build_shared(d, d / "build", "gcc"), real)
    return out


@pytest.mark.parametrize("name", REQUIRED)
def test_sil_double_bit_identical_pulse_and_shifted_zone(scn, built, name):
    """Double: every logged u, y and diagnostic of the C loop equals the compiled Python
    kernel's bits, on the paper's pulse (nominal) and the sine with the zone shifted."""
    for cond_name, ename in (("nominal", "pulse"), ("bias-offset-plus", "sine")):
        t, ref = scn.experiments[ename].reference(scn.plant.ts)
        edges = scn.conditions[cond_name].edges(scn.plant, t)
        rec = sil.compare_case(built[name, "double"], scn, name, 0, f"{cond_name}/{ename}", t,
                               ref, edges, "double")
        assert rec["bit_identical_u"] and rec["bit_identical_y"] \
            and rec["bit_identical_diag"], rec
        assert rec["c_fault"] == rec["python_fault"] == 0
    # the state size the README states is the compiler's sizeof
    info = json.loads(cexp.generate(scn, name, "double", 0)["nnbc_export.json"])
    assert built[name, "double"].size == info["state_bytes"]


@pytest.mark.parametrize("name", ["adaptive-inverse", "nn-zone"])
def test_estimate_accessors_equal_python_estimates(scn, built, name):
    """The export's estimate accessors (null bias, lower and upper edge) after a run
    equal the compensator's Python ``estimates()`` of the kernel's final state, bit for
    bit (double), on the shifted zone, where the estimates must have moved; at init they
    are the identified edges."""
    ctrl = built[name, "double"]
    ctrl.init()
    a0, b0 = scn.plant.edges
    assert (ctrl.estimate("edge_lo"), ctrl.estimate("edge_hi")) == (a0, b0)
    assert ctrl.estimate("null_bias") == 0.5 * (a0 + b0)
    t, ref = scn.experiments["pulse"].reference(scn.plant.ts)
    edges = scn.conditions["bias-offset-plus"].edges(scn.plant, t)
    rec = sil.compare_case(ctrl, scn, name, 0, "bias-offset-plus/pulse", t, ref, edges,
                           "double")  # leaves the C state at the end of the run
    assert rec["bit_identical_u"], rec
    py = simulate(scn.plant, scn.lead, scn.compensators[name], ref, edges=edges, seed=0,
                      u_limits=scn.u_limits)
    for acc, key in (("edge_lo", "edge_lower_estimate"), ("edge_hi", "edge_upper_estimate"),
                     ("null_bias", "null_bias_estimate")):
        assert ctrl.estimate(acc) == py.metrics[key], acc
    assert ctrl.estimate("edge_hi") != b0 and ctrl.estimate("edge_lo") != a0  # learned
    with pytest.raises(AttributeError):
        ctrl.estimate("tau_hat")


@pytest.mark.parametrize("name", ["constant-bias", "lead-integral-gated",
                                  "nn-tracking-sigma", "nn-zone"])
def test_fault_latches_and_never_returns_nan(scn, built, name):
    """A non-finite measurement or reference latches NNBC_FAULT_POSITION (2) before any
    state is touched; from then on, until init, the step is the degraded mode: the lead
    keeps running on the valid samples and u = r + the identified zone centre, checked
    against the lead filtered independently (scipy.signal.lfilter of Lead.discrete)
    over the valid samples only. Never NaN; the estimates stay finite."""
    from scipy import signal

    ctrl = built[name, "double"]
    ctrl.init()
    rng = np.random.default_rng(5)
    ref = rng.uniform(-1, 1, 40)
    y = rng.uniform(-1, 1, 40)
    u = [ctrl.step(ref[k], y[k]) for k in range(20)]
    assert ctrl.fault() == 0 and np.all(np.isfinite(u))
    (b0, b1), (_, a1) = scn.lead.discrete(scn.plant.ts)
    e = ref - y
    r_before = signal.lfilter([b0, b1], [1.0, a1], e[:20])
    bias = scn.plant.null_bias
    # the bad sample: fault 2, the degraded command on the last valid lead output
    assert ctrl.step(0.0, float("nan")) == r_before[-1] + bias
    assert ctrl.fault() == 2
    assert ctrl.step(float("inf"), 0.0) == r_before[-1] + bias and ctrl.fault() == 2
    # the valid samples after it: the lead continues from its state before the glitch
    r_all = signal.lfilter([b0, b1], [1.0, a1], e)
    for k in range(20, 40):
        uk = ctrl.step(ref[k], y[k])
        assert uk == pytest.approx(r_all[k] + bias, rel=1e-12, abs=1e-12), k
    assert ctrl.fault() == 2
    for acc in ("null_bias", "edge_lo", "edge_hi"):
        try:
            assert np.isfinite(ctrl.estimate(acc)), acc
        except AttributeError:
            pass
    ctrl.init()
    assert ctrl.fault() == 0 and ctrl.step(ref[0], y[0]) == u[0]


def test_sil_detects_one_ulp(scn, tmp_path):
    """The comparison is sensitive: one unit in the last place of one constant (gamma)
    makes the u logs differ."""
    d = _export(scn, tmp_path, "nn-tracking-sigma")
    src = (d / "nnbc_ctrl.c").read_text()
    g = _define(src, "NNBC_GAMMA")
    src = re.sub(r"#define NNBC_GAMMA \S+", f"#define NNBC_GAMMA {np.nextafter(g, 1e9).hex()}",
                 src)
    (d / "nnbc_ctrl.c").write_text(src)
    ctrl = sil.CController(sil.build_shared(d, d / "b", "gcc"), "double")
    t, ref = scn.experiments["pulse"].reference(scn.plant.ts)
    rec = sil.compare_case(ctrl, scn, "nn-tracking-sigma", 0, "pulse", t, ref[:30000],
                           (scn.plant.edges[0], scn.plant.edges[1]), "double")
    assert not rec["bit_identical_u"] and rec["first_diff_sample"] is not None


@pytest.mark.parametrize("name", ["nn-tracking-sigma", "nn-zone"])
def test_sil_float_stays_close(scn, built, name):
    """Float (binary32 throughout) on the pulse: no fault, the command within 0.05 of the
    double kernel's, the integral metrics within the plain 5 %, and every metric within
    the double kernel's band under a binary32-sized measurement disturbance (nn-zone:
    also sse_mean within the plain 5 %; nn-tracking-sigma's sse_mean is not, docs/
    embedded.md)."""
    t, ref = scn.experiments["pulse"].reference(scn.plant.ts)
    rec = sil.compare_case(built[name, "float"], scn, name, 0,
                           "pulse", t, ref, scn.conditions["nominal"].edges(scn.plant, t),
                           "float")
    assert rec["c_fault"] == 0 and rec["c_samples"] == len(ref)
    assert 0 < rec["max_abs_du"] < 0.05
    keys = ["iae", "rms_error", "max_abs_error", "rms_command"]
    if name == "nn-zone":
        keys.append("sse_mean")
        assert rec["pass_strict"], rec
        # the learned zone in binary32 ends within 1 % of the zone's width of the double
        # kernel's (the C accessors against the Python estimates of simulate)
        width = scn.plant.edges[1] - scn.plant.edges[0]
        assert set(rec["estimates"]) == {"null_bias", "edge_lo", "edge_hi"}
        for v in rec["estimates"].values():
            assert v["python"] is not None and v["c"] != v["python"]
            assert v["abs_diff"] == abs(v["c"] - v["python"]) < 0.01 * width
    else:  # the NN laws estimate the null bias only (the bias plus NN1's mean output)
        assert set(rec["estimates"]) == {"null_bias"}
        v = rec["estimates"]["null_bias"]
        assert v["python"] is not None and v["abs_diff"] == abs(v["c"] - v["python"])
    for k in keys:
        assert rec["metrics_rel_diff"][k] <= 0.05, (k, rec["metrics_rel_diff"])
    assert rec["pass"] and all(rec["metrics_in_band"].values()), rec
    band = rec["band"]
    assert band["resolution"] == 2.0**-24 and band["faults"] == [0] * sil.FLOAT_BAND_DRAWS
    for k in sil.FLOAT_METRICS:  # the band holds the undisturbed double run
        lo, hi = band["metrics"][k]
        assert lo <= rec["metrics_python"][k] <= hi


def test_float_band_is_the_kernel_under_binary32_rounding(scn):
    """The band's resolution is half a binary32 ulp at the largest |ref| (numpy's
    float32 spacing), its lower and upper ends are metrics of real disturbed runs
    (recomputed here with simulate and an independent metric), and a value outside the
    band by more than 5 % of its magnitude fails."""
    assert sil.float_resolution(np.array([0.0, -1.0, 0.5])) == 2.0**-24
    assert sil.float_resolution(np.array([0.0, 0.75])) == 2.0**-25
    assert sil.float_resolution(np.array([0.0, 3.0])) == 2.0**-23
    comp = scn.compensators["nn-tracking"]
    t, ref = scn.experiments["pulse"].reference(scn.plant.ts)
    t, ref = t[:20000], ref[:20000]
    edges = scn.plant.edges
    kw = sil._run_inputs(None)
    py = simulate(scn.plant, scn.lead, comp, ref, edges=edges, seed=0)
    mp = sil._metrics(t, ref, py.y, py.u, scn.plant.ts)
    band, faults, h = sil._float_band(scn, comp, 0, t, ref, edges, kw, mp, 2)
    iae = [np.sum(np.abs(ref - py.y)) * scn.plant.ts]
    for j in range(2):
        d = np.random.default_rng(j).uniform(-h, h, len(ref))
        r = simulate(scn.plant, scn.lead, comp, ref, edges=edges, seed=0, extra_noise=d)
        iae.append(np.sum(np.abs(ref - r.y)) * scn.plant.ts)
    assert band["iae"] == pytest.approx([min(iae), max(iae)], rel=1e-12)
    assert faults == [0, 0]
    assert sil._in_band(1.0, [1.0, 1.0]) and sil._in_band(1.049, [1.0, 1.0])
    assert not sil._in_band(1.051, [1.0, 1.0]) and not sil._in_band(0.949, [1.0, 1.0])
    assert sil._in_band(2.09, [1.5, 2.0]) and not sil._in_band(2.11, [1.5, 2.0])


def test_verify_refuses_a_scenario_with_nothing_to_verify(tmp_path):
    """Every condition with command limits of its own: nothing the export can be
    compared on; one error naming the export's info file, and no report written."""
    from nnbc.scenario.spec import build

    scn6 = build({"name": "sat", "conditions": {"tight": {"u_min": 0.45, "u_max": 0.95}}})
    d = _export(scn6, tmp_path, "constant-bias")
    before = sorted(p.name for p in d.iterdir())
    with pytest.raises(sil.VerifyError, match=r"nnbc_export.json: scenario: no case"):
        sil.verify(d, scn6, long_seconds=1.0)
    assert sorted(p.name for p in d.iterdir()) == before
    cases, skipped = sil.cases(scn6, long_seconds=1.0)
    assert cases == [] and len(skipped) == len(scn6.experiments) + 1  # and the train
    assert skipped[-1].startswith("tight/pulse-train-1s: command limits")


@needs_cc
@pytest.mark.parametrize("name", ["nn-tracking-sigma", "nn-zone", "lead-integral"])
def test_sil_sensor_and_valve_bit_identical(tmp_path, name):
    """The SIL loop has the kernel's sensor and valve: white noise (the seed's noise
    generator), quantisation, a dropout, a spike and valve hysteresis, with the zone
    shifted; double stays bit-identical in u, y and the diagnostics, for seed 3, and the
    sensor really acts (the same export with an ideal sensor gives another u)."""
    from nnbc.scenario.spec import build

    scn5 = build({"name": "sensor", "conditions": {"rig": {
        "noise_std": 0.002, "quantization": 0.001, "dropout_start": 0.6, "dropout_ms": 20.0,
        "spike_time": 0.9, "spike_amplitude": 0.3, "hysteresis": 0.03, "offset": 0.05}},
        "experiments": {"pulse": {"kind": "pulse", "duration": 1.5, "pos_start": 0.2,
                                  "pos_end": 0.8, "neg_start": 1.0, "neg_end": 1.4}}})
    d = _export(scn5, tmp_path, name, seed=3)
    ctrl = sil.CController(sil.build_shared(d, d / "b", "gcc"), "double")
    (label, t, ref, edges, kw), = sil.cases(scn5, long_seconds=0)[0]
    assert kw["noise_std"] == 0.002 and kw["quant"] == 0.001 and kw["hysteresis"] == 0.03
    assert np.count_nonzero(kw["hold"]) == 200 and np.count_nonzero(kw["extra_noise"]) == 1
    rec = sil.compare_case(ctrl, scn5, name, 3, label, t, ref, edges, "double", inputs=kw)
    assert rec["bit_identical_u"] and rec["bit_identical_y"] \
        and rec["bit_identical_diag"] and rec["c_fault"] == 0, rec
    ideal = sil.compare_case(ctrl, scn5, name, 3, label, t, ref, edges, "double")
    assert ideal["bit_identical_u"] and ideal["max_abs_du"] == 0.0  # both ideal
    a, b = (np.broadcast_to(np.asarray(e, dtype=float), ref.shape) for e in edges)
    y, u, *_ = sil.run_loop(ctrl, scn5.plant, ref, a, b)
    py = simulate(scn5.plant, scn5.lead, scn5.compensators[name], ref, edges=edges, seed=3,
                  **kw)
    assert not np.array_equal(u, py.u)  # the ideal-sensor run is another run


@needs_cc
def test_full_tanh_and_libm_branches_bit_identical(tmp_path):
    """The kernel's other tanh branches: pre-activations beyond fasttanh.SMALL (full fast
    tanh, wider init ranges) and ``tanh = "libm"``, through verify() on a scenario built
    in memory (rebuilt from the document stored in the export)."""
    from nnbc.scenario.spec import build

    scn2 = build({"name": "wide", "conditions": {"nominal": {}},
                  "experiments": {"pulse": {"kind": "pulse", "duration": 3.0,
                                            "pos_start": 0.5, "pos_end": 1.5,
                                            "neg_start": 2.0, "neg_end": 2.8}},
                  "compensators": {"nn-tracking-sigma": {"v_range": 0.6, "v0_range": 0.5},
                                   "nn-selmic-lewis": {"tanh": "libm"}}})
    for name, mode in (("nn-tracking-sigma", "full"), ("nn-selmic-lewis", "libm")):
        d = _export(scn2, tmp_path, name, "double", 1)
        assert json.loads((d / "nnbc_export.json").read_text())["tanh"] == mode
        from nnbc.cli.export import export_scenario

        rebuilt = export_scenario(sil.read_info(d))
        assert rebuilt.compensators[name] == scn2.compensators[name]
        rep = sil.verify(d, rebuilt, cc="gcc", long_seconds=0.0)
        assert rep["pass"] and rep["stale_files"] == [], rep
        assert [e["experiment"] for e in rep["experiments"]] == ["nominal/pulse"]
        assert (d / "verification.md").read_text().count("PASS") == 1


@needs_cc
def test_command_limits_bit_identical(tmp_path):
    """With plant.u_min/u_max the exported clip is the kernel's: the limits are hit
    (hundreds of samples) and u stays bit-identical."""
    from nnbc.scenario.spec import build

    scn3 = build({"plant": {"u_min": -1.5, "u_max": 2.5}})
    d = _export(scn3, tmp_path, "nn-tracking-sigma")
    assert "NNBC_U_MIN" in (d / "nnbc_ctrl.c").read_text()
    ctrl = sil.CController(sil.build_shared(d, d / "b", "gcc"), "double")
    t, ref = scn3.experiments["pulse"].reference(scn3.plant.ts)
    y, u, _, _, fault, k = sil.run_loop(ctrl, scn3.plant, ref, np.full(len(ref), 0.6447),
                                        np.full(len(ref), 0.7445))
    assert fault == 0 and np.sum(u == -1.5) > 100 and np.sum(u == 2.5) > 100
    rec = sil.compare_case(ctrl, scn3, "nn-tracking-sigma", 0, "pulse", t, ref,
                           scn3.plant.edges, "double")
    assert rec["bit_identical_u"] and rec["bit_identical_y"], rec


@needs_cc
def test_zone_projection_branches_bit_identical(tmp_path):
    """nn-zone's projection Z6 in all its branches: with ``wmin`` above the identified
    width the midpoint branch acts from the first sample (width = wmin), and with the true
    zone 0.3 above the identified one ``b_hat`` is held at ``b0 + span``; u and the
    diagnostics stay bit-identical and the C estimates end where the kernel's do."""
    from nnbc.scenario.spec import build

    scn4 = build({"name": "zone-proj", "conditions": {"far": {"offset": 0.3}},
                  "experiments": {"pulse": {"kind": "pulse", "duration": 4.0,
                                            "pos_start": 0.5, "pos_end": 1.8,
                                            "neg_start": 2.2, "neg_end": 3.6}},
                  "compensators": {"nn-zone": {"span": 0.1, "wmin": 0.15}}})
    d = _export(scn4, tmp_path, "nn-zone")
    ctrl = sil.CController(sil.build_shared(d, d / "b", "gcc"), "double")
    a0, b0 = scn4.plant.edges
    ctrl.init()
    assert ctrl.estimate("edge_hi") - ctrl.estimate("edge_lo") == pytest.approx(b0 - a0)
    ctrl.step(0.0, 0.0)
    assert ctrl.estimate("edge_hi") - ctrl.estimate("edge_lo") == pytest.approx(0.15)
    t, ref = scn4.experiments["pulse"].reference(scn4.plant.ts)
    edges = scn4.conditions["far"].edges(scn4.plant, t)
    rec = sil.compare_case(ctrl, scn4, "nn-zone", 0, "far/pulse", t, ref, edges, "double")
    assert rec["bit_identical_u"] and rec["bit_identical_diag"] and rec["c_fault"] == 0, rec
    assert ctrl.estimate("edge_hi") == pytest.approx(b0 + 0.1, abs=1e-12)  # at the bound
    py = simulate(scn4.plant, scn4.lead, scn4.compensators["nn-zone"], ref, edges=edges,
                  seed=0)
    assert ctrl.estimate("edge_lo") == py.metrics["edge_lower_estimate"]
    assert ctrl.estimate("edge_hi") == py.metrics["edge_upper_estimate"]


@pytest.mark.slow
def test_verify_c_cli_long_run(scn, tmp_path):
    """nnbc verify-c on the paper experiments (3 conditions x pulse, sine) and the 60 s
    pulse train: PASS, report written."""
    d = _export(scn, tmp_path, "nn-tracking-sigma")
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    r = subprocess.run([sys.executable, "-m", "nnbc", "verify-c", str(d), "--quiet"],
                       capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    rep = json.loads((d / "verification.json").read_text())
    assert rep["pass"] and len(rep["experiments"]) == 7
    assert rep["experiments"][-1]["samples"] == 600_000
    assert all(e["max_abs_du"] == 0.0 for e in rep["experiments"])


@needs_cc
def test_zone_warm_start_equals_python_option(scn, built):
    """nnbc_ctrl_init_estimates(edge_lo, edge_hi) is nn-zone's a_init, b_init: the end
    estimates of a run on the shifted zone, fed back as the start of the next run (a
    warm start after power-down), give the same u as the Python kernel started there,
    bit for bit; values outside the projection set, unordered or NaN are refused (-1,
    plain init) as the Python option refuses them."""
    import ctypes

    from nnbc.compensators.zone import NNZone
    from nnbc.errors import InputError

    ctrl = built["nn-zone", "double"]
    fn = ctrl.lib.nnbc_ctrl_init_estimates
    fn.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double]
    fn.restype = ctypes.c_int
    t, ref = scn.experiments["pulse"].reference(scn.plant.ts)
    edges = scn.conditions["bias-offset-plus"].edges(scn.plant, t)
    first = simulate(scn.plant, scn.lead, scn.compensators["nn-zone"], ref, edges=edges)
    lo, hi = first.metrics["edge_lower_estimate"], first.metrics["edge_upper_estimate"]
    warm = NNZone(a_init=lo, b_init=hi)
    py = simulate(scn.plant, scn.lead, warm, ref, edges=edges)
    # it starts where it ended: a smaller transient error than the cold start's, and
    # end estimates nearer the true edges (the steady-state error is not the measure:
    # it is at the 1e-4 level with the true zone known too, docs/zone.md "Warm start")
    assert py.metrics["iae"] < first.metrics["iae"]
    true_lo, true_hi = (float(np.ravel(e)[0]) for e in edges)
    err = lambda m: max(abs(m["edge_lower_estimate"] - true_lo),  # noqa: E731
                        abs(m["edge_upper_estimate"] - true_hi))
    assert err(py.metrics) < err(first.metrics)
    a = np.full(len(ref), edges[0])
    b = np.full(len(ref), edges[1])
    ctrl.init = lambda: fn(ctrl.ptr, lo, hi)  # run_loop's init, the warm one
    try:
        y, u, *_, fault, k = sil.run_loop(ctrl, scn.plant, ref, a, b)
    finally:
        del ctrl.init
    assert fault == 0 and k == len(ref)
    assert np.array_equal(u.view(np.uint64), py.u.view(np.uint64))
    a0, b0 = scn.plant.edges
    for bad in ((np.nan, hi), (hi, lo), (a0 - 0.31, b0), (a0, b0 + 0.31)):
        assert fn(ctrl.ptr, *bad) == -1
        assert (ctrl.estimate("edge_lo"), ctrl.estimate("edge_hi")) == (a0, b0)
        with pytest.raises(InputError, match="compensator.[ab]_init"):
            NNZone(a_init=bad[0], b_init=bad[1]).pack(
                Context(plant=scn.plant, lead=scn.lead, ts=scn.plant.ts), rngs(0)[0])


def test_verify_refuses_a_long_run_beyond_the_memory_limit(scn):
    """verify-c --long 1e7 (1e11 samples, terabytes of logs): refused before any array
    exists, naming --long (the size guard of nnbc run), not a MemoryError."""
    from nnbc.errors import InputError

    with pytest.raises(InputError, match=r"^--long: 1e\+07 s at ts = 0.0001 s") as exc:
        sil.cases(scn, long_seconds=1e7)
    assert exc.value.source == "--long"


@needs_cc
def test_absurd_input_latches_the_position_fault(scn, built):
    """A finite but absurd measurement (1e300, 1e30) or reference beyond the export's
    physical range latches NNBC_FAULT_POSITION at once and the loop stays closed in the
    degraded mode (u = r + the zone centre, finite); the range is 10 x the largest |ref|
    of the scenario's experiments, stated in the README."""
    ctrl = built["nn-zone", "double"]
    info = json.loads(cexp.generate(scn, "nn-zone", "double", 0)["nnbc_export.json"])
    top = max(np.max(np.abs(e.reference(scn.plant.ts)[1])) for e in scn.experiments.values())
    assert info["input_limit"] == 10 * top and info["input_range_factor"] == 10
    for bad in ((0.0, 1e300), (0.0, 1e30), (10 * top * (1 + 1e-12), 0.0)):
        ctrl.init()
        for _ in range(5):
            ctrl.step(0.5, 0.4)
        assert ctrl.fault() == 0
        u = ctrl.step(*bad)
        assert ctrl.fault() == 2 and np.isfinite(u) and abs(u) < 10, bad
        for _ in range(50):
            assert np.isfinite(ctrl.step(0.5, 0.5)) and ctrl.fault() == 2
    ctrl.init()
    ctrl.step(10 * top, -10 * top)  # at the range: valid
    assert ctrl.fault() == 0
    files = cexp.generate(scn, "nn-zone", "double", 0, input_range_factor=100.0)
    assert "NNBC_REF_LIMIT" in files["nnbc_ctrl.c"] and "100 times" in files["README.md"]
    with pytest.raises(cexp.ExportError, match="--input-range-factor"):
        cexp.generate(scn, "nn-zone", "double", 0, input_range_factor=0.5)


def _has_fma() -> bool:
    try:
        return " fma " in Path("/proc/cpuinfo").read_text().replace("\n", " ")
    except OSError:
        return False


@needs_cc
@pytest.mark.parametrize("name", ["nn-tracking-sigma", "nn-zone"])
def test_contraction_off_by_the_file_itself(scn, tmp_path, name):
    """The generated C switches contraction off itself: built by gcc WITH
    -ffp-contract=fast -march=native (fused multiply-add available on this host) it
    still equals the kernel bit for bit, and the same file without its pragmas does not
    (so the host does contract); clang compiles the pragma cleanly."""
    if not _has_fma():
        pytest.skip("the host CPU has no FMA: contraction cannot change bits here")
    d = _export(scn, tmp_path, name)
    src = (d / "nnbc_ctrl.c").read_text()
    assert "#pragma STDC FP_CONTRACT OFF" in src
    assert '#pragma GCC optimize ("fp-contract=off")' in src
    flags = [*sil.WARN_FLAGS, "-O2", "-ffp-contract=fast", "-march=native"]
    t, ref = scn.experiments["pulse"].reference(scn.plant.ts)
    t, ref = t[:30000], ref[:30000]
    edges = scn.conditions["bias-offset-plus"].edges(scn.plant, t)
    ctrl = sil.CController(sil.build_shared(d, d / "fast", "gcc", flags=flags), "double")
    rec = sil.compare_case(ctrl, scn, name, 0, "pulse", t, ref, edges, "double")
    assert rec["bit_identical_u"] and rec["bit_identical_diag"], rec
    nop = tmp_path / "nopragma"
    nop.mkdir()
    (nop / "nnbc_ctrl.h").write_text((d / "nnbc_ctrl.h").read_text())
    (nop / "nnbc_ctrl.c").write_text(re.sub(r"#pragma (STDC FP_CONTRACT OFF|GCC optimize.*)",
                                            "", src))
    ctrl2 = sil.CController(sil.build_shared(nop, nop / "fast", "gcc", flags=flags),
                            "double")
    rec2 = sil.compare_case(ctrl2, scn, name, 0, "pulse", t, ref, edges, "double")
    assert not rec2["bit_identical_u"]
    if shutil.which("clang"):
        r = subprocess.run(["clang", *sil.HOST_FLAGS, "-ffp-contract=on", "-c",
                            str(d / "nnbc_ctrl.c"), "-o", str(tmp_path / "c.o")],
                           capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr, r.stderr
