"""FMI 2.0 co-simulation FMUs (src/nnbc/export/fmu/, nnbc export-fmu).

The FMUs are checked with fmpy (an independent FMI master: its XML-schema validation and
its simulation loop) and compiled by the system C compiler.  Needs ``pip install fmpy``
(the ``test`` extra) and a C compiler (``apt-get install gcc``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from nnbc.model.plant import HWModel, load_model, paper_model, save_model, simulate_open_loop

fmpy = pytest.importorskip("fmpy", reason="fmpy not installed: pip install fmpy")
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

if shutil.which(os.environ.get("CC", "cc")) is None:
    pytest.skip("no C compiler: apt-get install gcc", allow_module_level=True)

REPO = Path(__file__).resolve().parents[2]
SRC = REPO / "src"
TS = 1e-4


def _main(*args, capsys):
    """``nnbc`` in this process: (exit status, stdout, stderr)."""
    from nnbc.cli.main import main

    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def _cli(*args, cwd=None):
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    return subprocess.run([sys.executable, "-m", "nnbc", *args], capture_output=True,
                          text=True, env=env, cwd=cwd)


def _export(model, path, **kw):
    from nnbc.export.fmu import export_plant_fmu

    export_plant_fmu(model, path, **kw)
    return str(path)


def _command(n, seed=1, centre=0.6946):
    """A recorded command: slow sine through the dead zone, steps and noise."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    u = centre + 0.25 * np.sin(2 * np.pi * k * TS * 3.0) + 0.03 * rng.standard_normal(n)
    u[n // 3: n // 2] += 0.4
    return u


def _signals(t, **cols):
    dtype = [("time", np.float64)] + [(c, np.float64) for c in cols]
    sig = np.zeros(t.size, dtype=dtype)
    sig["time"] = t
    for c, v in cols.items():
        sig[c] = v
    return sig


def _run_fmpy(path, u, **extra):
    t = np.arange(u.size) * TS
    res = fmpy.simulate_fmu(path, input=_signals(t, u=u, **extra), output=["y"],
                            output_interval=TS, stop_time=t[-1])
    assert res["time"].size == u.size
    np.testing.assert_allclose(res["time"], t, rtol=0, atol=1e-12)
    return res["y"]


def _md(path) -> ET.Element:
    with zipfile.ZipFile(path) as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


@pytest.fixture(scope="module")
def paper_fmu(tmp_path_factory):
    return _export(paper_model(), tmp_path_factory.mktemp("fmu") / "plant.fmu")


# ======================================================================= plant FMU
def test_plant_fmu_validates_and_declares_the_interface(paper_fmu):
    assert validate_fmu(paper_fmu) == []
    md = fmpy.read_model_description(paper_fmu, validate=True)
    assert md.fmiVersion == "2.0"
    assert md.coSimulation is not None and md.modelExchange is None
    assert float(md.defaultExperiment.stepSize) == TS
    v = {x.name: x for x in md.modelVariables}
    assert (v["u"].causality, v["y"].causality) == ("input", "output")
    for e, val in (("a", 0.6447), ("b", 0.7445)):
        assert (v[e].causality, v[e].variability) == ("parameter", "tunable")
        assert float(v[e].start) == val
    assert all(x.description for x in md.modelVariables)
    # strictly proper: y depends on no input at the same communication point
    assert [u.dependencies for u in md.outputs] == [[]]
    root = _md(paper_fmu)
    files = [f.get("name") for f in root.iter("File")]
    with zipfile.ZipFile(paper_fmu) as zf:
        names = set(zf.namelist())
    assert {f"sources/{f}" for f in files} <= names
    assert "binaries/linux64/nnbc_plant.so" in names
    assert {"sources/fmi2Functions.h", "sources/nnbc_plant.c",
            "documentation/licenses/LICENSE-FMI.txt"} <= names


def test_plant_fmu_equals_simulate_open_loop_bit_for_bit(paper_fmu):
    m = paper_model()
    u = _command(20000)
    y_ref, _, _, _ = simulate_open_loop(m, u)
    y = _run_fmpy(paper_fmu, u)
    assert np.array_equal(y, y_ref)
    # the command crossed the zone: the output moved (not a constant comparison)
    assert np.ptp(y_ref) > 1e-3


def test_plant_fmu_time_varying_edges(paper_fmu):
    """a, b set per sample (tunable) act on that sample as simulate_open_loop's arrays."""
    m = paper_model()
    n = 3000  # fmpy treats every change of a tunable value as an event: O(n^2) master
    u = _command(n, seed=2)
    a = 0.6447 + 0.05 * np.sin(np.arange(n) * TS * 70.0)
    b = a + 0.0998 + 0.02 * np.cos(np.arange(n) * TS * 50.0)
    y_ref, _, _, _ = simulate_open_loop(m, u, a=a, b=b)
    y = _run_fmpy(paper_fmu, u, a=a, b=b)
    assert np.array_equal(y, y_ref)
    y_nominal, _, _, _ = simulate_open_loop(m, u)
    assert not np.array_equal(y_ref, y_nominal)


OTHER_MODELS = {
    "printed": paper_model("printed"),
    "saturation-pwl-out": HWModel(input_nl="saturation", input_params=(-0.5, 0.9),
                                  output_nl="pwl",
                                  output_params=(-50.0, 0.0, 80.0, -0.03, 0.01, 0.07)),
    "poly-in-none-out": HWModel(num=(0.0, 0.02, 0.01), den=(1.0, -1.2, 0.35),
                                input_nl="poly", input_params=(0.3, 1.0, 0.0),
                                output_nl="none", output_params=()),
    "pwl-in": HWModel(num=(0.0, 0.0, 0.5), den=(2.0, -1.6, 0.5), input_nl="pwl",
                      input_params=(0.0, 0.6, 0.8, 1.4, -0.6, 0.0, 0.0, 0.6),
                      output_nl="poly", output_params=(0.01, 1.0, 0.0)),
}


@pytest.mark.parametrize("name", sorted(OTHER_MODELS))
def test_plant_fmu_other_structures_bit_for_bit(tmp_path, name):
    m = OTHER_MODELS[name]
    path = _export(m, tmp_path / f"{name}.fmu")
    assert validate_fmu(path) == []
    u = _command(6000, seed=3)
    y_ref, _, _, _ = simulate_open_loop(m, u)
    assert np.all(np.isfinite(y_ref)) and np.ptp(y_ref) > 0
    assert np.array_equal(_run_fmpy(path, u), y_ref)


def test_feedthrough_model_declares_dependency_and_follows_the_input(tmp_path):
    """num[0] != 0 (nk = 0): y depends on the command of the same sample."""
    m = HWModel(num=(0.3, 0.1), den=(1.0, -0.5), input_nl="deadzone",
                input_params=(-0.1, 0.1), output_nl="poly", output_params=(0.5, 1.0, 0.0))
    path = _export(m, tmp_path / "ft.fmu")
    assert validate_fmu(path) == []
    md = fmpy.read_model_description(path)
    u_index = [x.name for x in md.modelVariables].index("u")
    assert [d for d in md.outputs[0].dependencies] == [md.modelVariables[u_index]]
    u = _command(3000, seed=4, centre=0.0)
    y_ref, _, _, _ = simulate_open_loop(m, u)
    y = _drive_low_level(path, md, u)
    assert np.array_equal(y, y_ref)


def _drive_low_level(path, md, u):
    """Master loop: set u[k], read y[k], step (the order a feedthrough output needs)."""
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="t")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    y = np.empty(u.size)
    for k in range(u.size):
        fmu.setReal([vr["u"]], [u[k]])
        y[k] = fmu.getReal([vr["y"]])[0]
        fmu.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)
    return y


def test_plant_fmu_multi_sample_steps_and_state_restore(paper_fmu):
    """A communication step of 10 Ts = 10 samples with the input held; an FMU state
    saved and restored (serialised) replays the same samples."""
    m = paper_model()
    md = fmpy.read_model_description(paper_fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(paper_fmu)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                    modelIdentifier="nnbc_plant", instanceName="t")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    blocks = 300
    ub = _command(blocks, seed=5)
    y = []
    for j in range(blocks):
        if j == 150:
            state = fmu.serializeFMUstate(fmu.getFMUstate())
        fmu.setReal([vr["u"]], [ub[j]])
        fmu.doStep(currentCommunicationPoint=j * 10 * TS, communicationStepSize=10 * TS)
        y.append(fmu.getReal([vr["y"]])[0])
    fmu.setFMUstate(fmu.deSerializeFMUstate(state))
    y2 = []
    for j in range(150, blocks):
        fmu.setReal([vr["u"]], [ub[j]])
        fmu.doStep(currentCommunicationPoint=j * 10 * TS, communicationStepSize=10 * TS)
        y2.append(fmu.getReal([vr["y"]])[0])
    # a step that is not a whole number of samples is refused
    with pytest.raises(Exception, match=r"fmi2DoStep failed with status 3 \(error\)"):
        fmu.doStep(currentCommunicationPoint=blocks * 10 * TS, communicationStepSize=0.5 * TS)
    fmu.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)
    y_ref, _, _, _ = simulate_open_loop(m, np.repeat(ub, 10))
    assert np.array_equal(np.array(y[:-1]), y_ref[10::10])
    assert np.array_equal(np.array(y2), np.array(y[150:]))


def _one_step_error(path, setter):
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="t")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    try:
        setter(fmu, vr)
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=5 * TS)
    finally:
        fmu.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)


@pytest.mark.parametrize("case", ["nan-input", "inf-edge", "edges-crossed", "overflow",
                                  "set-output"])
def test_plant_fmu_refuses_bad_values(paper_fmu, case, capfd):
    setters = {
        "nan-input": lambda f, vr: f.setReal([vr["u"]], [float("nan")]),
        "inf-edge": lambda f, vr: f.setReal([vr["a"]], [float("inf")]),
        "edges-crossed": lambda f, vr: f.setReal([vr["a"], vr["b"]], [0.8, 0.7]),
        # a finite command whose position overflows: the step fails, no inf output
        "overflow": lambda f, vr: f.setReal([vr["u"]], [1e200]),
        "set-output": lambda f, vr: f.setReal([vr["y"]], [1.0]),
    }
    logged = {"nan-input": "non-finite value for u", "inf-edge": "non-finite value for a",
              "edges-crossed": "a < b", "overflow": "non-finite plant output",
              "set-output": "y cannot be set"}
    with pytest.raises(Exception, match=r"failed with status 3 \(error\)"):
        _one_step_error(paper_fmu, setters[case])
    out = capfd.readouterr()
    assert logged[case] in out.out + out.err


def test_export_is_deterministic_and_source_matches_model(tmp_path):
    p1 = _export(paper_model(), tmp_path / "a.fmu")
    p2 = _export(paper_model(), tmp_path / "b.fmu")
    assert Path(p1).read_bytes() == Path(p2).read_bytes()
    with zipfile.ZipFile(p1) as zf:
        c = zf.read("sources/nnbc_plant.c").decode()
    # the paper's coefficients of eqs. (2)-(3), as printed, appear in the C
    for v in ("-1.0104", "-0.9678", "0.9782", "-0.9854", "6.4162e-08", "0.00070066",
              "0.0115"):
        assert re.search(rf"(?<![\d.]){re.escape(v)}(?![\d])", c), v
    assert oct(Path(p1).stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m


def test_source_fmu_compiles_warning_free_and_is_complete(tmp_path):
    """The sources listed in the source FMU compile on their own (-Werror -pedantic)."""
    path = _export(paper_model(), tmp_path / "src.fmu", binary=False)
    assert validate_fmu(path) == []
    with zipfile.ZipFile(path) as zf:
        assert not any(n.startswith("binaries/") for n in zf.namelist())
        zf.extractall(tmp_path / "x")
    files = [f.get("name") for f in _md(path).iter("File")]
    src = tmp_path / "x" / "sources"
    lib = tmp_path / "lib.so"
    cmd = [os.environ.get("CC", "cc"), "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror",
           "-shared", "-fPIC", "-O2", "-ffp-contract=off", "-o", str(lib),
           *(str(src / f) for f in files), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    nm = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True,
                        text=True)
    if nm.returncode == 0:
        for fn in ("fmi2Instantiate", "fmi2DoStep", "fmi2GetReal", "fmi2SetReal"):
            assert fn in nm.stdout


# ===================================================================== command line
def test_cli_identified_model_end_to_end(tmp_path):
    """identify -> model file -> nnbc export-fmu -> fmpy: the FMU reproduces the
    identified model bit for bit and the data it was identified from."""
    import nnbc.identify as ident

    truth = paper_model()
    ref = ident.random_pulse_train(12000, TS, seed=1, hold=(0.1, 0.3))
    u, y, _ = ident.closed_loop_data(truth, ref)
    res = ident.identify(u, y, TS, orders=(2, 3, 3), input_nl="deadzone", output_nl="poly2",
                         split=0.7, n_starts=1, integrator=True)
    model_file = tmp_path / "model.toml"
    # the [fit] table as nnbc identify writes it (flat values)
    fit = {k: v for k, v in res.summary().items()
           if v is not None and not isinstance(v, (list, dict))}
    save_model(res.model, model_file, extra={"fit": fit})
    out = tmp_path / "identified.fmu"
    proc = _cli("export-fmu", "plant", str(model_file), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "u, y, a, b, Ts" in proc.stdout
    assert validate_fmu(str(out)) == []
    model = load_model(model_file)
    y_model, _, _, _ = simulate_open_loop(model, u)
    y_fmu = _run_fmpy(str(out), u)
    assert np.array_equal(y_fmu, y_model)
    assert ident.fit_percent(y, y_fmu) > 99.0
    v = {x.name: x for x in fmpy.read_model_description(str(out)).modelVariables}
    assert (float(v["a"].start), float(v["b"].start)) == model.edges


def test_cli_scenario_source_and_units(tmp_path, capsys):
    out = tmp_path / "p.fmu"
    rc, _, err = _main("export-fmu", "plant", str(REPO / "scenarios" / "paper.toml"), "--out",
                       str(out), "--u-unit", "V", "--y-unit", "mm", "--no-binary",
                       capsys=capsys)
    assert rc == 0, err
    assert validate_fmu(str(out)) == []
    md = fmpy.read_model_description(str(out))
    units = {v.name: v.unit for v in md.modelVariables}
    assert units == {"u": "V", "y": "mm", "a": "V", "b": "V", "Ts": "s"}
    assert {u.name for u in md.unitDefinitions} == {"V", "mm", "s"}


@pytest.mark.parametrize("case", ["bad-key", "missing", "suffix", "malformed"])
def test_cli_bad_input_one_line_exit_2_nothing_written(tmp_path, case, capsys):
    out = tmp_path / "out" / "p.fmu"
    src = tmp_path / "model.toml"
    if case == "bad-key":
        save_model(paper_model(), src)
        src.write_text(src.read_text().replace("input_nl =", "input_nonlin ="))
        expect = ["model.toml", "model.input_nonlin"]
    elif case == "malformed":
        src.write_text("[model\nts = 1")
        expect = ["model.toml", "malformed"]
    elif case == "missing":
        src = tmp_path / "nope.toml"
        expect = ["nope.toml"]
    else:
        save_model(paper_model(), src)
        out = tmp_path / "out" / "p.zip"
        expect = ["--out"]
    rc, _, err = _main("export-fmu", "plant", str(src), "--out", str(out), capsys=capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    for word in expect:
        assert word in lines[0]
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


# ================================================================ controller, loop

def _sequential_metrics(t, ref, y, u, ts):
    """nnbc's metrics recomputed from the traces, the running sums accumulated sample by
    sample (independently of the kernel's accumulator)."""
    from nnbc.kernels.loop import ACC_SIZE
    from nnbc.sim.metrics import compute_metrics

    s_abs = s_sq = s_max = s_u2 = s_tv = 0.0
    prev = None
    for r, yk, uk in zip(ref.tolist(), y.tolist(), u.tolist(), strict=True):
        e = r - yk
        s_abs += abs(e)
        s_sq += e * e
        s_max = max(s_max, abs(e))
        s_u2 += uk * uk
        if prev is not None:
            s_tv += abs(uk - prev)
        prev = uk
    acc = np.zeros(ACC_SIZE)
    acc[:] = [s_abs, s_sq, s_max, s_u2, s_tv, prev, len(y)]
    return compute_metrics(t, ref, y, acc, ts)[0]


@pytest.mark.parametrize("comp, cond", [("constant-bias", "nominal"),
                                        ("nn-tracking-sigma", "bias-offset-plus"),
                                        ("nn-zone", "bias-offset-plus")])
def test_loop_fmu_reproduces_nnbc_run_pulse(tmp_path, scn, comp, cond):
    """The loop FMU under fmpy gives the traces of nnbc run's pulse case bit for bit,
    hence its metrics; the condition's shifted true zone is set through a, b."""
    from nnbc.export.fmu import export_fmu
    from nnbc.studies.experiments import run_case

    res = run_case(scn, cond, "pulse", comp, 0)
    path = str(tmp_path / "loop.fmu")
    export_fmu("loop", scn.plant, path, scenario=scn, compensator=comp)
    assert validate_fmu(path) == []
    n, ts = res.y.size, scn.plant.ts
    t = np.arange(n + 1) * ts
    off = scn.conditions[cond].values.get("offset", 0.0)
    a, b = scn.plant.edges
    out = fmpy.simulate_fmu(path, input=_signals(t, ref=np.append(res.ref, res.ref[-1])),
                            output=["y", "u", "compensation", "fault"], output_interval=ts,
                            stop_time=n * ts, start_values={"a": a + off, "b": b + off})
    assert out.size == n + 1
    y, u = out["y"][:n], out["u"][1:]  # u at t_k+1: the command held over [t_k, t_k+1)
    assert np.array_equal(y, res.y) and np.array_equal(u, res.u)
    assert np.array_equal(out["compensation"][1:], res.diag[:, 0])
    assert not out["fault"].any() and not res.fault
    m = _sequential_metrics(res.t, res.ref, y, u, ts)
    est = {"null_bias_estimate", "edge_lower_estimate", "edge_upper_estimate",
           "edge_lower_identified", "edge_upper_identified"}
    assert set(res.metrics) - set(m) == est  # the zone estimates are no loop output
    assert m == {k: v for k, v in res.metrics.items() if k not in est}
    assert 0 < m["sse_mean"] < 0.1  # a loop that tracks, not a trivial comparison


def test_controller_fmu_with_plant_fmu_in_a_master(tmp_path, scn):
    """Controller FMU + plant FMU coupled by a hand-written master (read y, set the
    controller's inputs, read u, set the plant's u, step both) = nnbc's loop."""
    from nnbc.export.fmu import export_fmu
    from nnbc.studies.experiments import run_case

    comp = "lead-integral"
    res = run_case(scn, "nominal", "pulse", comp, 0)
    cpath, ppath = str(tmp_path / "c.fmu"), str(tmp_path / "p.fmu")
    export_fmu("controller", scn.plant, cpath, scenario=scn, compensator=comp)
    export_fmu("plant", scn.plant, ppath)
    assert validate_fmu(cpath) == []
    mdc = fmpy.read_model_description(cpath)
    names = [v.name for v in mdc.modelVariables]
    deps = {names[o.variable.valueReference]: sorted(d.name for d in o.dependencies)
            for o in mdc.outputs}
    assert deps == {"u": ["ref", "y"], "compensation": ["ref", "y"], "fault": ["ref", "y"]}
    n = 25000  # 2.5 s: through the first pulse edge at 1 s
    fmus, vrs = [], []
    for path in (cpath, ppath):
        md = fmpy.read_model_description(path)
        f = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        fmus.append(f)
        vrs.append({v.name: v.valueReference for v in md.modelVariables})
    c, p = fmus
    vc, vp = vrs
    y, u = np.empty(n), np.empty(n)
    for k in range(n):
        y[k] = p.getReal([vp["y"]])[0]
        c.setReal([vc["ref"], vc["y"]], [res.ref[k], y[k]])
        u[k] = c.getReal([vc["u"]])[0]
        p.setReal([vp["u"]], [u[k]])
        for f in fmus:
            f.doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
    for f in fmus:
        f.terminate()
        f.freeInstance()
    assert np.array_equal(y, res.y[:n]) and np.array_equal(u, res.u[:n])
    assert np.ptp(y) > 0.5


def test_loop_fmu_reports_a_controller_fault(tmp_path, scn, capfd):
    """A compensator fault makes the step return fmi2Warning with a logged reason and
    sets the fault output; the command stays finite (the C controller's degraded mode)."""
    from nnbc.export.fmu import export_fmu

    path = str(tmp_path / "loop.fmu")
    export_fmu("loop", scn.plant, path, scenario=scn, compensator="constant-bias")
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path),
                  modelIdentifier="nnbc_loop", instanceName="x")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    # a reference so large that the lead's command overflows to inf: a command fault;
    # with an input range stated in the export (ref_limit) it is beyond it: fault 2
    f.setReal([vr["ref"]], [1e308])
    status = f.fmi2DoStep(f.component, 0.0, 10 * TS, 1)
    assert status == 1  # fmi2Warning
    (fault,) = f.getInteger([vr["fault"]])
    u, comp = f.getReal([vr["u"], vr["compensation"]])
    ranged = "ref_limit" in vr
    assert fault == (2 if ranged else 1) and np.isfinite(u) and np.isfinite(comp)
    assert ("out-of-range input" if ranged else "non-finite command") in capfd.readouterr().out
    f.freeInstance()


# ------------------------------------------------------ FMU edge cases (issue #23)
def _instance(path, version, stop_time=None):
    """An initialised co-simulation instance of ``path`` (fmpy's FMU2Slave or
    FMU3Slave) and the value references by name."""
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(path)
    if version == "2.0":
        f = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="e")
        f.instantiate()
        f.setupExperiment(startTime=0.0, stopTime=stop_time)
        f.enterInitializationMode()
    else:
        from fmpy.fmi3 import FMU3Slave

        f = FMU3Slave(guid=md.guid, unzipDirectory=unzipped,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="e")
        f.instantiate()
        f.enterInitializationMode(startTime=0.0, stopTime=stop_time)
    return f, vr


def _step_status(f, version, t, h):
    """The status code of one doStep (0 OK, 1 warning, 3 error)."""
    from fmpy.fmi1 import FMICallException

    try:
        if version == "2.0":
            return f.fmi2DoStep(f.component, t, h, 1)
        from ctypes import byref

        from fmpy.fmi3 import fmi3Boolean, fmi3Float64

        a, b, c, last = fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64()
        return f.fmi3DoStep(f.component, t, h, True, byref(a), byref(b), byref(c),
                            byref(last))
    except FMICallException as exc:
        return exc.status


def _get(f, version, vrs):
    return f.getReal(vrs) if version == "2.0" else f.getFloat64(vrs)


def _set(f, version, vrs, values):
    return f.setReal(vrs, values) if version == "2.0" else f.setFloat64(vrs, values)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_loop_fmu_errors_at_the_step_that_makes_a_nonfinite_output(tmp_path, scn, version,
                                                                   capfd):
    """A plant whose position overflows (an output polynomial of gain 1e306: finite
    commands, y = inf within a few samples, whatever the controller does): every step
    that returns OK (or a warning) has finite outputs, and the step that produces the
    non-finite position is the one that returns the error (before, it returned OK and the
    next step failed)."""
    import dataclasses

    from nnbc.export.fmu import export_fmu

    hot = dataclasses.replace(scn.plant, output_params=(1e306, 0.0, 0.0))
    path = str(tmp_path / "loop.fmu")
    export_fmu("loop", hot, path, scenario=scn, compensator="constant-bias",
               fmi_version=version)
    f, vr = _instance(path, version)
    f.exitInitializationMode()
    if version == "3.0":
        f.enterStepMode()
    _set(f, version, [vr["ref"]], [0.1])
    status, k, y = 0, 0, 0.0
    while k < 10000:
        status = _step_status(f, version, k * TS, TS)
        k += 1
        if status == 3:
            break
        y, u, comp = _get(f, version, [vr["y"], vr["u"], vr["compensation"]])
        assert np.isfinite([y, u, comp]).all(), k
    assert status == 3 and k > 1
    out = capfd.readouterr().out
    assert "non-finite" in out and "at t = " in out
    f.freeInstance()


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("kind", ["plant", "loop"])
def test_step_past_the_stop_time_is_an_error(tmp_path, scn, version, kind, capfd):
    """FMI 2.0 (fmi2SetupExperiment) and FMI 3.0 (fmi3EnterInitializationMode): with a
    stop time defined, a step that would end past it returns an error; up to it, OK;
    without one, the same steps are OK."""
    from nnbc.export.fmu import export_fmu

    path = str(tmp_path / f"{kind}.fmu")
    export_fmu(kind, scn.plant, path, scenario=scn, fmi_version=version)
    for stop in (10 * TS, None):
        f, vr = _instance(path, version, stop_time=stop)
        f.exitInitializationMode()
        if version == "3.0":
            f.enterStepMode()
        got = [_step_status(f, version, 0.0, 5 * TS), _step_status(f, version, 5 * TS, 5 * TS),
               _step_status(f, version, 10 * TS, TS)]
        f.freeInstance()
        assert got == ([0, 0, 3] if stop is not None else [0, 0, 0]), (stop, got)
    assert "past the stop time" in capfd.readouterr().out
    # a stop time before the start time is refused
    md = fmpy.read_model_description(path)
    if version == "2.0":
        f = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="e")
        f.instantiate()
        with pytest.raises(Exception, match=r"status 3"):
            f.fmi2SetupExperiment(f.component, 0, 0.0, 1.0, 1, 0.5)
        f.freeInstance()


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("kind", ["controller", "loop"])
def test_fault_is_a_discrete_integer(tmp_path, scn, version, kind):
    """``fault`` is a code: FMI 2.0 ``Integer`` and FMI 3.0 ``Int32``, both with
    variability discrete, read from the XML itself; the archive passes fmpy's validation
    (the standards' XML schemas and its rules)."""
    from nnbc.export.fmu import export_fmu

    path = str(tmp_path / f"{kind}.fmu")
    export_fmu(kind, scn.plant, path, scenario=scn, fmi_version=version, binary=False)
    assert validate_fmu(path) == []
    root = _md(path)
    if version == "2.0":
        (sv,) = [v for v in root.iter("ScalarVariable") if v.get("name") == "fault"]
        assert sv.get("variability") == "discrete" and sv.get("causality") == "output"
        assert [c.tag for c in sv] == ["Integer"]
        reals = [v for v in root.iter("ScalarVariable") if v.find("Real") is not None]
        assert all(v.get("variability") != "discrete" for v in reals)
    else:
        (el,) = [v for v in root.find("ModelVariables") if v.get("name") == "fault"]
        assert el.tag == "Int32" and el.get("variability") == "discrete"
        assert el.get("causality") == "output"
    md = fmpy.read_model_description(path, validate=True)
    (fault,) = [v for v in md.modelVariables if v.name == "fault"]
    assert fault.type in ("Integer", "Int32") and fault.variability == "discrete"


def test_cli_controller_and_loop_from_scenario_and_model_file(tmp_path, capsys):
    model_file = tmp_path / "m.toml"
    save_model(paper_model(), model_file)
    for kind, src in (("controller", str(REPO / "scenarios" / "paper.toml")),
                      ("loop", str(model_file))):
        out = tmp_path / f"{kind}.fmu"
        rc, stdout, err = _main("export-fmu", kind, src, "--compensator", "nn-tracking",
                                "--seed", "3", "--out", str(out), "--no-binary",
                                capsys=capsys)
        assert rc == 0, err
        assert "compensator nn-tracking (seed 3)" in stdout  # the summary says what went in
        assert validate_fmu(str(out)) == []
        with zipfile.ZipFile(out) as zf:
            c = zf.read("sources/nnbc_ctrl.c").decode()
        assert "seed 3" in c
    for bad, key in ((["loop", "--compensator", "no-such"], "--compensator"),
                     (["loop", "--compensator", "oracle-inverse"], "oracle-inverse"),
                     (["plant", "--cc", "no-such-cc"], "--cc"),
                     (["plant", "--stop-time", "nan"], "--stop-time"),
                     (["plant", "--identifier", "a-b"], "--identifier")):
        rc, _, err = _main("export-fmu", *bad, "--out", str(tmp_path / "x.fmu"),
                           capsys=capsys)
        assert rc == 2 and key in err and len(err.strip().splitlines()) == 1, (bad, err)
        assert not (tmp_path / "x.fmu").exists()


def test_source_fmu_built_by_fmpy_is_bit_identical(tmp_path, scn):
    """The source FMU is complete for another build system: fmpy compiles it with CMake
    (its own flags) and the loop still gives nnbc's pulse traces bit for bit."""
    pytest.importorskip("fmpy.build", reason="fmpy >= 0.3.20 builds source FMUs")
    if shutil.which("cmake") is None:
        pytest.skip("no cmake: pip install cmake (fmpy builds source FMUs with it)")
    from fmpy.build import build_platform_binary

    from nnbc.export.fmu import export_fmu
    from nnbc.studies.experiments import run_case

    path = tmp_path / "loop.fmu"
    export_fmu("loop", scn.plant, path, scenario=scn, compensator="nn-tracking-sigma",
               binary=False)
    unzipped = tmp_path / "unzipped"
    fmpy.extract(str(path), str(unzipped))
    assert not (unzipped / "binaries").exists()
    build_platform_binary(unzipped.resolve())
    assert (unzipped / "binaries" / "linux64" / "nnbc_loop.so").is_file()
    res = run_case(scn, "nominal", "pulse", "nn-tracking-sigma", 0)
    n = 15000  # through the first pulse edge at 1 s
    t = np.arange(n + 1) * TS
    out = fmpy.simulate_fmu(str(unzipped.resolve()), input=_signals(t, ref=res.ref[: n + 1]),
                            output=["y", "u"], output_interval=TS, stop_time=n * TS)
    assert np.array_equal(out["y"][:n], res.y[:n])
    assert np.array_equal(out["u"][1:], res.u[:n])


def test_docs_example(tmp_path, monkeypatch, capsys):
    """The fmpy example of docs/fmu.md runs as written (its asserts included)."""
    text = (REPO / "docs" / "fmu.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 1
    monkeypatch.chdir(tmp_path)
    exec(compile(blocks[0], "docs/fmu.md", "exec"), {"__name__": "docs_example"})
    assert "pulse, constant bias: max |ref - y|" in capsys.readouterr().out
    assert (tmp_path / "plant.fmu").is_file() and (tmp_path / "loop.fmu").is_file()


# ========================================================================== FMI 3.0
def test_fmi3_plant_validates_and_equals_simulate_open_loop(tmp_path):
    from nnbc.export.fmu import export_fmu

    m = paper_model()
    path = str(tmp_path / "p3.fmu")
    export_fmu("plant", m, path, fmi_version="3.0")
    assert validate_fmu(path) == []
    md = fmpy.read_model_description(path, validate=True)
    assert md.fmiVersion == "3.0" and md.coSimulation is not None
    v = {x.name: x for x in md.modelVariables}
    assert v["time"].causality == "independent"
    assert (v["a"].variability, v["b"].variability) == ("tunable", "tunable")
    assert float(md.coSimulation.fixedInternalStepSize) == TS
    with zipfile.ZipFile(path) as zf:
        assert "binaries/x86_64-linux/nnbc_plant.so" in zf.namelist()
    u = _command(8000, seed=6)
    n = 3000
    a = np.full(u.size, 0.6447)
    a[n:] = 0.62  # a drift of the lower edge from sample n on (tunable)
    y_ref, _, _, _ = simulate_open_loop(m, u, a=a)
    assert np.array_equal(_run_fmpy(path, u, a=a), y_ref)


def test_fmi3_loop_reproduces_nnbc_run_and_exports_the_whole_interface(tmp_path, scn):
    from nnbc.export.fmu import export_fmu
    from nnbc.studies.experiments import run_case

    path = tmp_path / "loop3.fmu"
    export_fmu("loop", scn.plant, path, scenario=scn, compensator="nn-tracking-sigma",
               fmi_version="3.0")
    assert validate_fmu(str(path)) == []
    res = run_case(scn, "nominal", "pulse", "nn-tracking-sigma", 0)
    n = 15000
    t = np.arange(n + 1) * TS
    out = fmpy.simulate_fmu(str(path), input=_signals(t, ref=res.ref[: n + 1]),
                            output=["y", "u"], output_interval=TS, stop_time=n * TS)
    assert np.array_equal(out["y"][:n], res.y[:n]) and np.array_equal(out["u"][1:], res.u[:n])
    # every function the FMI 3.0 header declares is defined (unsupported ones as stubs),
    # and the sources compile warning-free
    with zipfile.ZipFile(path) as zf:
        zf.extractall(tmp_path / "x")
    src = tmp_path / "x" / "sources"
    declared = set(re.findall(r"FMI3_Export (fmi3\w+)TYPE",
                              (src / "fmi3Functions.h").read_text()))
    assert len(declared) > 70
    lib = tmp_path / "lib3.so"
    proc = subprocess.run([os.environ.get("CC", "cc"), "-std=c99", "-pedantic", "-Wall",
                           "-Wextra", "-Werror", "-shared", "-fPIC", "-O2",
                           "-ffp-contract=off", "-o", str(lib), *map(str, src.glob("*.c")),
                           "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    nm = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True,
                        text=True)
    if nm.returncode != 0:
        pytest.skip("no nm (binutils): apt-get install binutils")
    exported = set(re.findall(r"\bT (fmi3\w+)", nm.stdout))
    assert exported == declared


def test_fmi3_controller_validates(tmp_path, scn):
    from nnbc.export.fmu import export_fmu

    path = str(tmp_path / "c3.fmu")
    export_fmu("controller", scn.plant, path, scenario=scn, compensator="nn-tracking",
               fmi_version="3.0", binary=False)
    assert validate_fmu(path) == []
    md = fmpy.read_model_description(path)
    deps = {o.variable.name: sorted(d.name for d in o.dependencies) for o in md.outputs}
    assert deps == {"u": ["ref", "y"], "compensation": ["ref", "y"], "fault": ["ref", "y"]}


def test_model_name_cannot_break_the_generated_c(tmp_path):
    """A model file's free-text name ends up in C comments: it is neutralised."""
    import dataclasses

    m = dataclasses.replace(paper_model(), name="evil */ int x = ; /* name")
    path = _export(m, tmp_path / "evil.fmu")
    assert validate_fmu(path) == []
    u = _command(2000, seed=7)
    assert np.array_equal(_run_fmpy(path, u), simulate_open_loop(m, u)[0])


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_controller_fmu_latches_an_input_beyond_its_range_and_keeps_the_loop(tmp_path, scn,
                                                                             version):
    """One absurd but finite measurement (1e300, then 1e30: issue #23) in a master loop
    of the controller FMU and the plant FMU: the controller latches fault 2 at that
    sample, its command stays bounded, and the loop stays closed (the position settles
    on the reference again).  The range is the C export's, stated in the FMU as the
    constants ref_limit and y_limit: 10 x the largest |ref| of the scenario's
    experiments (computed here from the references)."""
    from nnbc.export.fmu import export_fmu

    ctrl, plant = str(tmp_path / "c.fmu"), str(tmp_path / "p.fmu")
    export_fmu("controller", scn.plant, ctrl, scenario=scn, fmi_version=version)
    export_fmu("plant", scn.plant, plant, fmi_version=version)
    md = fmpy.read_model_description(ctrl)
    starts = {v.name: v.start for v in md.modelVariables}
    if "y_limit" not in starts:
        pytest.skip("this C export states no input range (the range check comes with the "
                    "translated C of nnbc.export.c, issue #23)")
    top = max(float(np.max(np.abs(e.reference(scn.plant.ts)[1])))
              for e in scn.experiments.values())
    assert float(starts["y_limit"]) == float(starts["ref_limit"]) == 10.0 * top
    for bad in (1e300, 1e30):
        c, cv = _instance(ctrl, version)
        p, pv = _instance(plant, version)
        for f in (c, p):
            f.exitInitializationMode()
            if version == "3.0":
                f.enterStepMode()
        ref, n, k_bad = 0.5, 20000, 5000
        ys, us, faults, statuses = [], [], [], []
        for k in range(n):
            (y,) = _get(p, version, [pv["y"]])
            y_meas = bad if k == k_bad else y
            _set(c, version, [cv["ref"], cv["y"]], [ref, y_meas])
            (u,) = _get(c, version, [cv["u"]])
            (fault,) = (c.getInteger if version == "2.0" else c.getInt32)([cv["fault"]])
            _set(p, version, [pv["u"]], [u])
            statuses.append(_step_status(c, version, k * TS, TS))
            assert _step_status(p, version, k * TS, TS) == 0
            ys.append(y)
            us.append(u)
            faults.append(fault)
        c.freeInstance()
        p.freeInstance()
        ys, us, faults = map(np.asarray, (ys, us, faults))
        assert not faults[:k_bad].any() and (faults[k_bad:] == 2).all(), bad
        assert statuses[k_bad] == 1 and set(statuses[:k_bad]) == {0}  # warning, logged
        assert np.isfinite(us).all() and np.max(np.abs(us)) < 10.0, bad
        assert abs(ys[-1] - ref) < 0.05 and abs(ys[k_bad - 1] - ref) < 0.05, bad
