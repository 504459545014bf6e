"""C export of the controller (nnbc export-c), its software-in-the-loop verification
against the compiled Python kernel (nnbc verify-c) and the Cortex-M build under QEMU.

Needs a C compiler (gcc); clang, cppcheck and the ARM tool chain are optional:
``apt-get install clang cppcheck gcc-arm-none-eabi libnewlib-arm-none-eabi
qemu-system-arm`` (the tests that need them say so when they skip).
"""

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

from nnbc.compensators.base import Context
from nnbc.export import c as cexp
from nnbc.export import pil, sil
from nnbc.kernels import nn as knn
from nnbc.scenario.spec import default
from nnbc.sim.simulate import rngs, simulate

ROOT = Path(__file__).resolve().parents[2]
EXPORTABLE = ("constant-bias", "lead-integral", "lead-integral-gated", "adaptive-inverse",
              "nn-paper", "nn-sat", "nn-selmic-lewis", "nn-tracking", "nn-tracking-sigma",
              "nn-zone")
#: the compensators the issue requires bit-identical in double
REQUIRED = ("constant-bias", "lead-integral", "lead-integral-gated", "adaptive-inverse",
            "nn-tracking-sigma", "nn-zone")

needs_cc = pytest.mark.skipif(shutil.which("gcc") is None,
                              reason="needs gcc: apt-get install gcc")


@pytest.fixture(scope="module")
def scn():
    return default()


def _export(scn, tmp_path, name, real="double", seed=0):
    d = tmp_path / f"{name}-{real}-{seed}"
    cexp.write_export(cexp.generate(scn, name, real, seed), d)
    return d


# ------------------------------------------------------------------ generation
_HEX = re.compile(r"\(?(-?0x[0-9a-f]+(?:\.[0-9a-f]*)?p[+-]\d+)f?\)?")


def _array(src: str, name: str) -> np.ndarray:
    m = re.search(rf"static const nnbc_real {name}\[(\d+)\] = \{{(.*?)\}};", src, re.S)
    assert m, name
    vals = [float.fromhex(x) for x in _HEX.findall(m.group(2))]
    assert len(vals) == int(m.group(1))
    return np.array(vals)


def _define(src: str, name: str) -> float:
    m = re.search(rf"#define {name} \(?(-?0x[0-9a-fp.+-]+?)f?\)? /\*", src)
    assert m, name
    return float.fromhex(m.group(1))


@pytest.mark.parametrize("seed", [0, 3])
def test_weights_are_the_seeded_draw(scn, seed):
    """The baked weights are exactly nnbc run's draw for that seed (the independent
    numpy generator behind Compensator.init_weights, in its documented order)."""
    comp = scn.compensators["nn-tracking-sigma"]
    src = cexp.generate(scn, "nn-tracking-sigma", "double", seed)["nnbc_ctrl.c"]
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])
    n1, n2 = comp.n1, comp.n2
    V = rng.uniform(-comp.v_range, comp.v_range, n1)
    v0 = rng.uniform(-comp.v0_range, comp.v0_range, n1)
    Vi = rng.uniform(-comp.v_range, comp.v_range, (2, n2))
    v0i = rng.uniform(-comp.v0_range, comp.v0_range, n2)
    W = rng.uniform(-comp.w_range, comp.w_range, n1)
    Wi = rng.uniform(-comp.wi_range, comp.wi_range, n2)
    for name, ref in (("NNBC_V", V), ("NNBC_V0", v0), ("NNBC_VI0", Vi[0]),
                      ("NNBC_VI1", Vi[1]), ("NNBC_V0I", v0i), ("NNBC_W_INIT", W),
                      ("NNBC_WI_INIT", Wi)):
        np.testing.assert_array_equal(_array(src, name), ref, err_msg=name)


def test_constants_exact_and_float_rounded(scn):
    """Every scalar constant is the pack() value (double) or its binary32 rounding."""
    comp = scn.compensators["nn-tracking-sigma"]
    p, _ = comp.pack(Context(plant=scn.plant, lead=scn.lead, ts=scn.plant.ts), rngs(0)[0])
    (b0, b1), (_, a1) = scn.lead.discrete(scn.plant.ts)
    for real, cast in (("double", float), ("float", lambda v: float(np.float32(v)))):
        src = cexp.generate(scn, "nn-tracking-sigma", real, 0)["nnbc_ctrl.c"]
        for name, v in (("NNBC_GAMMA", p[knn.NP.gamma]), ("NNBC_E0", p[knn.NP.e0]),
                        ("NNBC_TS", p[knn.NP.ts]), ("NNBC_SIGMA", p[knn.NP.sigma]),
                        ("NNBC_DALPHA", p[knn.NP.de_alpha]), ("NNBC_LEAD_B0", b0),
                        ("NNBC_LEAD_B1", b1), ("NNBC_LEAD_A1", a1)):
            assert _define(src, name) == cast(v), (real, name)
        if real == "float":  # no double literal or double libm call in a float build
            code = re.sub(r"/\*.*?\*/", "", src, flags=re.S)
            assert not re.search(r"(?<![\w.])\d+\.\d+(?![\w.f])", code)
            assert not re.search(r"\b(tanh|sqrt|fabs)\(", code)


def test_zone_constants_are_pack_exactly(scn):
    """nn-zone: every constant of the step is its pack() value (double) or its binary32
    rounding (float), the initial edges are the identified ones, and the float build
    names no double literal nor double libm call."""
    from nnbc.kernels import zone as kz

    comp = scn.compensators["nn-zone"]
    p, s = comp.pack(Context(plant=scn.plant, lead=scn.lead, ts=scn.plant.ts), rngs(0)[0])
    names = {"NNBC_GAMMA_TS": kz.ZP.gamma_ts, "NNBC_H": kz.ZP.h, "NNBC_DELTA": kz.ZP.delta,
             "NNBC_ALPHA_R": kz.ZP.alpha_r, "NNBC_ALPHA_L": kz.ZP.alpha_l,
             "NNBC_R0": kz.ZP.r0, "NNBC_LO": kz.ZP.lo, "NNBC_HI": kz.ZP.hi,
             "NNBC_WMIN": kz.ZP.wmin, "NNBC_NDWELL": kz.ZP.n_dwell,
             "NNBC_SHRINK": kz.ZP.shrink}
    assert len(names) == kz.ZP_SIZE
    # independent of pack(): the documented rules (docs/zone.md) from the identified zone
    a0, b0 = scn.plant.edges
    assert p[kz.ZP.h] == pytest.approx(0.1 * 0.5 * (b0 - a0))
    assert p[kz.ZP.n_dwell] == round(2 * np.pi / np.sqrt(scn.lead.wz * scn.lead.wp)
                                    / scn.plant.ts)
    for real, cast in (("double", float), ("float", lambda v: float(np.float32(v)))):
        src = cexp.generate(scn, "nn-zone", real, 0)["nnbc_ctrl.c"]
        for name, i in names.items():
            assert _define(src, name) == cast(p[i]), (real, name)
        init = src[src.index("void nnbc_ctrl_init"):]
        for field, v in (("a_hat", a0), ("b_hat", b0)):
            m = re.search(rf"s->{field} = \(?(-?0x[0-9a-fp.+-]+?)f?\)?;", init)
            assert m and float.fromhex(m.group(1)) == cast(v), field
        if real == "float":
            code = re.sub(r"/\*.*?\*/", "", src, flags=re.S)
            assert not re.search(r"(?<![\w.])\d+\.\d+(?![\w.f])", code)
            assert not re.search(r"\b(tanh|sqrt|fabs)\(", code)
            assert "tanhf(" in src


@pytest.mark.parametrize("name", EXPORTABLE)
def test_traceability_comments(scn, name):
    """Every block of the compensator step names the Python stage it comes from."""
    src = cexp.generate(scn, name, "double", 0)["nnbc_ctrl.c"]
    body = src[src.index("static nnbc_real nnbc_comp_step"):src.index("size_t nnbc_ctrl")]
    assert "nnbc.kernels." in body
    for line in src.splitlines():
        if line.startswith("#define NNBC_"):
            assert "/*" in line, line  # every constant says what it is
    step = src[src.index("nnbc_real nnbc_ctrl_step("):]
    assert "nnbc.kernels.lead.lead_step" in step and "closed_loop" in step
    if name == "nn-zone":  # docs/zone.md: one block per equation, named with its stage
        for eq, stage in (("Z1", "lowpass_z1"), ("Z2", "direction_neuron_z2"),
                          ("Z3", "output_layer_z3"), ("Z4", "command_z4"),
                          ("Z5a", "rest_law_z5"), ("Z5b", "chatter_law_z5b"),
                          ("Z6", "projection_z6")):
            assert f"eq. ({eq})" in body and f"zone.{stage}" in body, eq
    elif name.startswith("nn-"):
        for k in range(1, 7):
            assert f"{k}. " in body and f"step {k}" in body, k
        assert "eq. (11)" in body and "eq. (9)" in body and "eq. (14)" in body


def test_errors(scn, tmp_path):
    with pytest.raises(cexp.ExportError, match="oracle-inverse cannot be exported"):
        cexp.generate(scn, "oracle-inverse")
    with pytest.raises(cexp.ExportError, match="not a compensator"):
        cexp.generate(scn, "nope")
    with pytest.raises(cexp.ExportError, match="--real"):
        cexp.generate(scn, "constant-bias", "half")
    with pytest.raises(cexp.ExportError, match="--seed"):
        cexp.generate(scn, "constant-bias", "double", -1)


# ------------------------------------------------------------------ compilers
def _compile(cc, d, extra=()):
    return subprocess.run([cc, *sil.HOST_FLAGS, *extra, "-c", str(d / "nnbc_ctrl.c"), "-o",
                           str(d / f"x-{Path(cc).name}.o")], capture_output=True, text=True)


@needs_cc
@pytest.mark.parametrize("real", ["double", "float"])
def test_compiles_clean_gcc_clang_cppcheck(scn, tmp_path, real):
    """Zero warnings with -Wall -Wextra -Wpedantic -Werror on gcc and clang, and none from
    cppcheck, for every exportable compensator."""
    have_clang = shutil.which("clang") is not None
    have_cppcheck = shutil.which("cppcheck") is not None
    for name in EXPORTABLE:
        d = _export(scn, tmp_path, name, real)
        for cc in ["gcc"] + (["clang"] if have_clang else []):
            r = _compile(cc, d)
            assert r.returncode == 0 and not r.stderr, (name, cc, r.stderr)
        if have_cppcheck:
            r = subprocess.run(["cppcheck", "--enable=warning,style,portability",
                                "--error-exitcode=1", "-q", "--std=c99",
                                str(d / "nnbc_ctrl.c")], capture_output=True, text=True)
            assert r.returncode == 0 and not r.stderr.strip(), (name, r.stderr)
    if not (have_clang and have_cppcheck):
        pytest.skip("gcc checked; clang/cppcheck missing: apt-get install clang cppcheck")


@needs_cc
def test_no_libm_no_globals_in_nn_step(scn, tmp_path):
    """The NN export calls no libm function and has no writable global (only code and
    read-only tables): nm shows no undefined math symbol and no data/bss symbol."""
    d = _export(scn, tmp_path, "nn-tracking-sigma")
    assert _compile("gcc", d).returncode == 0
    nm = subprocess.run(["nm", str(d / "x-gcc.o")], capture_output=True, text=True).stdout
    kinds = {ln.split()[-1]: ln.split()[-2] for ln in nm.splitlines() if ln.strip()}
    undefined = {s for s, k in kinds.items() if k == "U"}
    assert not undefined & {"tanh", "exp", "sqrt", "fabs", "copysign", "tanhf", "expf"}
    assert not [s for s, k in kinds.items() if k in "dDbBC"], kinds
    a = _export(scn, tmp_path, "adaptive-inverse")
    assert _compile("gcc", a).returncode == 0
    nm = subprocess.run(["nm", "-u", str(a / "x-gcc.o")], capture_output=True, text=True)
    assert "tanh" in nm.stdout.split()  # the law needs it, as math.tanh in the kernel
    z = _export(scn, tmp_path, "nn-zone")
    assert _compile("gcc", z).returncode == 0
    nm = subprocess.run(["nm", str(z / "x-gcc.o")], capture_output=True, text=True).stdout
    kinds = {ln.split()[-1]: ln.split()[-2] for ln in nm.splitlines() if ln.strip()}
    assert {s for s, k in kinds.items() if k == "U"} <= {"tanh"}  # Z2's math.tanh only
    assert not [s for s, k in kinds.items() if k in "dDbBC"], kinds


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
    for cname, ename in (("nominal", "pulse"), ("bias-offset-plus", "sine")):
        t, ref = scn.experiments[ename].reference(scn.plant.ts)
        edges = scn.conditions[cname].edges(scn.plant, t)
        rec = sil.compare_case(built[name, "double"], scn, name, 0, f"{cname}/{ename}", t,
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


# ------------------------------------------------------------------ CLI
def _cli(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    return subprocess.run([sys.executable, "-m", "nnbc", *args], capture_output=True,
                          text=True, env=env, timeout=600)


def test_cli_export_and_bad_input(tmp_path):
    out = tmp_path / "ok"
    r = _cli("export-c", "paper", "--compensator", "lead-integral-gated", "--real", "float",
             "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["README.md", "manifest.json",
                                                     "nnbc_ctrl.c", "nnbc_ctrl.h",
                                                     "nnbc_export.json"]
    mask = os.umask(0)
    os.umask(mask)
    assert (out / "nnbc_ctrl.c").stat().st_mode & 0o777 == 0o666 & ~mask  # the umask's
    readme = (out / "README.md").read_text()
    assert "nnbc_ctrl_step" in readme and "Ts = 0.0001 s" in readme
    for args, what in ((["paper", "--compensator", "oracle-inverse"], "oracle-inverse"),
                       (["missing.toml", "--compensator", "constant-bias"], "missing.toml")):
        bad = tmp_path / "bad"
        r = _cli("export-c", *args, "--out", str(bad))
        assert r.returncode == 2 and what in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
        assert not bad.exists()
    r = _cli("verify-c", str(tmp_path))
    assert r.returncode == 2 and "nnbc_export.json" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


# ------------------------------------------------------------------ Cortex-M
@pytest.mark.skipif(bool(pil.missing_tools()),
                    reason=f"needs {', '.join(pil.missing_tools())}: {pil.INSTALL}")
def test_cortex_m_qemu_equals_host(scn, tmp_path):
    """M7 (double) and M4F (float) under QEMU reproduce the host build bit for bit on a
    recorded closed-loop sequence; the M7 run equals the Python kernel; NN step under
    20 kB of code and 2 kB of stack (nn-tracking-sigma and nn-zone)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import embedded
    finally:
        sys.path.pop(0)
    # nn-zone over 5000 samples: its chatter law (Z5b) moves both edges in the sequence
    for name, n in (("nn-tracking-sigma", 600), ("nn-zone", 5000)):
        for target in ("cortex-m7", "cortex-m4f"):
            r = embedded.run_one(scn, name, target, n, tmp_path)
            assert r["qemu_status"] == "done" and r["qemu_lines"] == n + 1
            assert r["qemu_equals_host"] and r["host_equals_sil"], r
            assert r["code_bytes"] + r["rodata_bytes"] < 20_000
            assert r["stack_bound_bytes"] < 2048
            assert r["stack_kinds"] == ["static"]
            assert r["data_bytes"] == r["bss_bytes"] == 0  # no mutable global
            if target == "cortex-m7":
                assert r["qemu_equals_python_kernel"]
            info = json.loads(cexp.generate(scn, name, r["real"])["nnbc_export.json"])
            assert r["state_bytes"] == info["state_bytes"]


def test_cli_lists_the_export_reals():
    """The parser repeats the scalar types (so that ``nnbc --help`` imports no kernel)."""
    from nnbc.cli import export as cli_export
    from nnbc.export import c

    assert cli_export.REALS == c.REALS


def test_one_compiler_lookup_for_verify_c_and_export_fmu(tmp_path, capsys, monkeypatch):
    """export/_cc.py is the one lookup: a missing compiler is one line naming --cc, the
    compiler and what to install (export-fmu adds the source-only alternative)."""
    from nnbc.cli.main import main
    from nnbc.export import _cc
    from nnbc.export.fmu import build

    assert sil.find_cc is _cc.find_cc and build.find_cc is _cc.find_cc
    monkeypatch.setenv("CC", "no-such-cc")
    with pytest.raises(ValueError, match=r"^--cc: no C compiler 'no-such-cc' on PATH "
                                         r"\(install one: apt-get install gcc\)$"):
        _cc.find_cc()
    d = tmp_path / "exp"
    assert main(["export-c", "paper", "--compensator", "constant-bias", "--out", str(d)]) == 0
    capsys.readouterr()
    assert main(["verify-c", str(d), "--long", "0", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("nnbc verify-c: error: --cc: no C compiler 'no-such-cc' on PATH "
                   "(install one: apt-get install gcc)"), err
    assert not (d / "verification.md").exists()
    assert main(["export-fmu", "plant", "--out", str(tmp_path / "p.fmu")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("nnbc export-fmu: error: --cc: no C compiler 'no-such-cc' on PATH "
                   "(install one: apt-get install gcc), or export a source-only FMU with "
                   "--no-binary"), err
    assert not (tmp_path / "p.fmu").exists()


@needs_cc
def test_cli_verify_c_prints_the_scenario_warnings(tmp_path):
    """verify-c runs the scenario's experiments, so it says what nnbc run says of them: a
    pulse of 2 s cuts the positive step short and never reaches the negative one, one
    warning line each, naming the scenario key."""
    f = tmp_path / "short.toml"
    f.write_text('name = "short"\n[experiments.pulse]\nkind = "pulse"\nduration = 2.0\n'
                 '[compensators.constant-bias]\n')
    d = tmp_path / "x"
    r = _cli("export-c", str(f), "--compensator", "constant-bias", "--out", str(d))
    assert r.returncode == 0, r.stderr
    r = _cli("verify-c", str(d), "--long", "0", "--quiet")
    assert r.returncode == 0, r.stdout + r.stderr
    warnings = [x for x in r.stderr.splitlines() if "warning" in x]
    assert len(warnings) == 2, r.stderr
    assert all(w.startswith(f"nnbc verify-c: warning: {f}: experiments.pulse")
               for w in warnings), warnings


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
