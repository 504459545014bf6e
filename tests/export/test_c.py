"""The C export of the controller (``nnbc export-c``, :mod:`nnbc.export.c`): what is
generated (weights, constants, errors), that it compiles clean on gcc, clang and
cppcheck, and the command line."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from export_helpers import (
    EXPORTABLE,
    ROOT,
    _array,
    _compile,
    _define,
    _export,
    needs_cc,
)

from nnbc.compensators.base import Context
from nnbc.export import c as cexp
from nnbc.export import sil
from nnbc.kernels import nn as knn
from nnbc.sim.simulate import rngs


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
             "NNBC_WMIN": kz.ZP.wmin, "NNBC_N_DWELL": kz.ZP.n_dwell,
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


def test_errors(scn, tmp_path):
    with pytest.raises(cexp.ExportError, match="oracle-inverse cannot be exported"):
        cexp.generate(scn, "oracle-inverse")
    with pytest.raises(cexp.ExportError, match="not a compensator"):
        cexp.generate(scn, "nope")
    with pytest.raises(cexp.ExportError, match="--real"):
        cexp.generate(scn, "constant-bias", "half")
    with pytest.raises(cexp.ExportError, match="--seed"):
        cexp.generate(scn, "constant-bias", "double", -1)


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
