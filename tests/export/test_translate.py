"""The translator from the kernel stages to C99 (:mod:`nnbc.export.translate`): every
stage and line traced, the stage list equal to what the kernel runs, a changed stage
followed with no other edit, what it cannot express named."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys

import pytest
from export_helpers import (
    EXPORTABLE,
    ROOT,
    needs_cc,
)

from nnbc.export import c as cexp


@pytest.mark.parametrize("name", EXPORTABLE)
def test_traceability_comments(scn, name):
    """Every generated function is headed by the kernel stage it is translated from
    (module, name, first paragraph of its docstring), each of those is a real function
    of nnbc.kernels that the loop composes, and every constant says what it is."""
    import importlib
    import inspect

    src = cexp.generate(scn, name, "double", 0)["nnbc_ctrl.c"]
    heads = re.findall(r"^/\* (nnbc\.kernels\.(\w+)\.(\w+))(?:: (.*?))?(?: \[special|"
                       r" \*/)", src.replace("\n   ", " "), re.S | re.M)
    funcs = re.findall(r"^static (?:inline )?\w+ \*?(nnbc_\w+)\(", src, re.M)
    assert heads and len(heads) == len([f for f in funcs if f not in ("nnbc_min",
                                                                    "nnbc_max")])
    for stage, mod, fn, doc in heads:
        obj = getattr(importlib.import_module(f"nnbc.kernels.{mod}"), fn)
        first = (inspect.getdoc(obj.py_func) or "").split("\n\n")[0]
        assert " ".join(first.split())[:40] in " ".join(doc.split()), stage
    for line in src.splitlines():
        if line.startswith("#define NNBC_"):
            assert "/*" in line, line  # every constant says what it is
    step = src[src.index("nnbc_real nnbc_ctrl_step("):]
    assert "nnbc.kernels.lead.lead_tustin" in step and "closed_loop" in step
    assert "lead_step" not in src  # the loop uses lead_tustin (issue #20: traces drifted)
    stages = {h[0] for h in heads}
    if name == "nn-zone":  # docs/zone.md: one function per equation, named with its stage
        for eq, stage in (("Z1", "lowpass_z1"), ("Z2", "direction_neuron_z2"),
                          ("Z3", "output_layer_z3"), ("Z4", "command_z4"),
                          ("Z5a", "rest_law_z5"), ("Z5b", "chatter_law_z5b"),
                          ("Z6", "projection_z6")):
            assert f"nnbc.kernels.zone.{stage}" in stages
            assert f"Eq. ({eq})" in src, eq
    elif name == "nn-null":  # docs/null.md: one function per equation, named with it
        for stage in ("integrator_n1", "lowpass_n2", "side_n3", "unit_n4", "inverse_n5",
                      "command_n6", "transfer_n7", "shrink_n8", "project_n9",
                      "project_width_n9", "give_back_n9", "identify_n10"):
            assert f"nnbc.kernels.null.{stage}" in stages, stage
        for eq in ("N1", "N2", "N3", "N4", "N5", "N6", "N7", "N8", "N9a", "N9b", "N9d",
                   "N10"):
            assert f"Eq. ({eq})" in src, eq
    elif name.startswith("nn-"):  # the kernel's own step comments are carried over
        body = src[src.index("/* nnbc.kernels.nn.nn_step:"):]
        for k in range(1, 7):
            assert re.search(rf"/\* {k}\. ", body), k
        assert "eq. (11)" in body and "eq. (9)" in body and "eq. (14)" in body
        assert "nnbc.kernels.nn._dot" in stages and "nnbc.kernels.nn.euler_update" in stages


_TRACE = r'''
import json, sys
from nnbc.scenario.spec import default
from nnbc.sim.simulate import simulate
from nnbc.kernels import dispatch, loop
scn = default()
t, ref = scn.experiments["pulse"].reference(scn.plant.ts)
# nn-null's transfer (N7) and shrink (N8) stages run only once a side has held for its
# dwell time after the pulse has started: its trace covers the first 3 s
N_OF = {"nn-null": 30000}
steps = {"nn_step"} | {n for n in vars(dispatch) if n.endswith("_step")}
out = {}
for name in sys.argv[1:]:
    seen, depth = set(), [0]
    def prof(frame, event, arg):
        co, mod = frame.f_code, frame.f_globals.get("__name__", "")
        if not mod.startswith("nnbc.kernels") or event not in ("call", "return"):
            return
        stage = mod + "." + co.co_qualname
        if co.co_name in steps and co.co_name != "comp_step":
            depth[0] += 1 if event == "call" else -1
            seen.add(stage)
        elif event == "call" and (depth[0] > 0 or co.co_name in ("lead_tustin",
                                                                 "clip_command")):
            seen.add(stage)
    sys.setprofile(prof)
    simulate(scn.plant, scn.lead, scn.compensators[name], ref[:N_OF.get(name, 1500)],
             seed=0)
    sys.setprofile(None)
    out[name] = sorted(seen)
print(json.dumps(out))
'''


def _c_functions(src: str) -> dict:
    """Stage name -> the body lines of its generated C function."""
    out = {}
    for m in re.finditer(r"^/\* (nnbc\.kernels\.[\w.]+)[: ].*?\*/\n(static [^\n]*)\n\{\n(.*?)\n\}$",
                         src, re.S | re.M):
        out.setdefault(m.group(1), []).extend(m.group(3).splitlines())
    return out


def test_stage_list_matches_the_kernels(scn, tmp_path):
    """The stages in the C are exactly the ones nnbc.kernels runs for each exportable
    compensator: traced in the kernel itself (uncompiled, NUMBA_DISABLE_JIT=1, a profiler
    on the first 0.15 s of the paper's pulse): the step the loop dispatches to, every
    stage called below it and the loop's lead; no stage missing, none extra.  The loop's
    clip_command with the paper's infinite limits is the identity (NaN included), which
    the C leaves out (test_command_limits_bit_identical covers the clip)."""
    (tmp_path / "trace.py").write_text(_TRACE)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    r = subprocess.run([sys.executable, str(tmp_path / "trace.py"), *EXPORTABLE],
                       capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    traced = json.loads(r.stdout.strip().splitlines()[-1])
    assert scn.u_limits is None
    for name in EXPORTABLE:
        src = cexp.generate(scn, name, "double", 0)["nnbc_ctrl.c"]
        got = set(_c_functions(src))
        # stages of integer arguments only (offsets) leave their value and a trace comment
        got |= set(re.findall(r"/\* (nnbc\.kernels\.[\w.]+)\([^)]*\) = .*?: evaluated at "
                              r"generation \*/", src))
        want = set(traced[name])
        assert {"nnbc.kernels.lead.lead_tustin", "nnbc.kernels.sensor.clip_command"} < want
        want.discard("nnbc.kernels.sensor.clip_command")
        assert got == want, (name, sorted(got ^ want))


@pytest.mark.parametrize("name", ["lead-integral-gated", "adaptive-inverse",
                                  "nn-tracking-sigma", "nn-selmic-lewis", "nn-zone"])
def test_every_stage_line_names_its_python_line(scn, name):
    """Each statement of a translated stage ends with ``/* module.py:N */`` and line N of
    that module lies inside the stage the function is headed by (so the trace of every C
    line leads to its stage and line); the frame's lines name their loop step."""
    import importlib
    import inspect

    src = cexp.generate(scn, name, "double", 0)["nnbc_ctrl.c"]
    funcs = _c_functions(src)
    assert funcs
    for stage, body in funcs.items():
        mod, fn = stage.rsplit(".", 1)
        py = getattr(importlib.import_module(mod), fn)
        py = getattr(py, "py_func", py)
        lines, first = inspect.getsourcelines(py)
        span = range(first, first + len(lines))
        base = mod.rsplit(".", 1)[-1] + ".py"
        for ln in body:
            code = re.sub(r"/\*.*?\*/", "", ln).strip()
            if (not code or code in ("}", "} else {", "{") or code.startswith("(void)")
                    or re.fullmatch(r"(nnbc_real|int|double|float) [\w, ]+;", code)
                    or code.startswith("return ") and "/*" not in ln):
                continue  # braces, declarations, the return after its out-pointers
            m = re.search(rf"/\* {re.escape(base)}:(\d+) \*/$", ln)
            if m is None and code.startswith("*out"):
                continue  # a tuple return's further values: tagged on its first line
            assert m, (stage, ln)
            assert int(m.group(1)) in span, (stage, ln)
    step = src[src.index("nnbc_real nnbc_ctrl_step("):]
    for k in (2, 3, 4):
        assert f"loop step {k}" in step


# ------------------------------------------------------------------ translation
_FOLLOW = r'''
import json, sys
from pathlib import Path
import numpy as np
from nnbc.export import c as cexp, sil
from nnbc.scenario.spec import default
from nnbc.sim.simulate import simulate
scn = default()
out = Path(sys.argv[1])
files = cexp.generate(scn, "nn-zone", "double", 0)
cexp.write_export(files, out / "export")
ctrl = sil.CController(sil.build_shared(out / "export", out / "b", "gcc"), "double")
t, ref = scn.experiments["pulse"].reference(scn.plant.ts)
t, ref = t[:30000], ref[:30000]
edges = scn.conditions["bias-offset-plus"].edges(scn.plant, t)
rec = sil.compare_case(ctrl, scn, "nn-zone", 0, "pulse", t, ref, edges, "double")
py = simulate(scn.plant, scn.lead, scn.compensators["nn-zone"], ref, edges=edges, seed=0)
print(json.dumps({"identical": bool(rec["bit_identical_u"] and rec["bit_identical_diag"]),
                  "u": [float(v) for v in py.u[::500]]}))
'''


@needs_cc
def test_generated_c_follows_a_changed_stage(tmp_path):
    """Scale one constant in nn-zone's rest law (Z5a) in a copy of the package: the
    generated C of the copy changes in that stage only, with no other edit, and still
    equals the changed kernel bit for bit (software in the loop; both sides run
    uncompiled, NUMBA_DISABLE_JIT=1, which the kernels document as the same bits)."""
    src = tmp_path / "src"
    shutil.copytree(ROOT / "src" / "nnbc", src / "nnbc",
                    ignore=shutil.ignore_patterns("__pycache__"))
    zone = src / "nnbc" / "kernels" / "zone.py"
    text = zone.read_text()
    old = "    g = 1.0 / (1.0 + q * q)\n    rp = r_l if r_l > 0.0 else 0.0\n"
    assert text.count(old) == 1
    zone.write_text(text.replace(old, old.replace("g = 1.0 /", "g = 1.5 /")))
    (tmp_path / "follow.py").write_text(_FOLLOW)
    runs = {}
    for label, path in (("original", ROOT / "src"), ("changed", src)):
        env = dict(os.environ, PYTHONPATH=str(path), NUMBA_DISABLE_JIT="1")
        r = subprocess.run([sys.executable, str(tmp_path / "follow.py"),
                            str(tmp_path / label)], capture_output=True, text=True,
                           env=env, timeout=900)
        assert r.returncode == 0, r.stderr[-2000:]
        runs[label] = json.loads(r.stdout.strip().splitlines()[-1])
        runs[label]["c"] = (tmp_path / label / "export" / "nnbc_ctrl.c").read_text()
    a, b = runs["original"], runs["changed"]
    assert a["identical"] and b["identical"]
    assert a["u"] != b["u"]  # the change matters to the kernel's run
    import difflib

    diff = [ln for ln in difflib.unified_diff(a["c"].splitlines(), b["c"].splitlines(),
                                              lineterm="", n=0)
            if ln[:1] in "+-" and not ln.startswith(("+++", "---"))]
    line = 1 + next(i for i, ln in enumerate(text.splitlines()) if "g = 1.0 / (1.0 + q" in ln)
    assert diff == [f"-    g = 1.0 / (1.0 + (q * q)); /* zone.py:{line} */",
                    f"+    g = 1.5 / (1.0 + (q * q)); /* zone.py:{line} */"]


def test_translator_names_stage_and_line_of_what_it_cannot_express():
    """A stage using something outside the translated subset: one error naming the
    stage, its file and the line."""
    from numba import njit

    from nnbc.export.translate import TranslateError, Translator

    @njit
    def bad_stage(x):
        y = x ** 2
        return y

    with pytest.raises(TranslateError, match=r"bad_stage \(.*test_translate.py:\d+\): "
                                             r"operator Pow"):
        Translator().translate(bad_stage, {})
