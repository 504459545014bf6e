"""``nnbc heldout`` (a reduced run: --quick, three compensators, two seeds) and its bad input.

The full suite (docs/heldout.md) is not part of the test run: ``nnbc heldout``."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from nnbc.cli.main import main

ROOT = Path(__file__).resolve().parents[2]


def test_heldout_quick_writes_report(tmp_path):
    out = tmp_path / "h"
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    p = subprocess.run([sys.executable, "-m", "nnbc", "heldout", "--quick", "--seeds", "2",
                        "--compensators", "constant-bias,lead-integral,nn-zone", "--workers",
                        "1", "--quiet", "--out", str(out)], env=env, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    names = {f.name for f in out.iterdir()}
    for f in ("heldout.md", "heldout_runs.csv", "heldout_runs.json", "heldout_summary.csv",
              "flight.csv", "paper.csv", "targets.json", "errors.png", "estimates.png",
              "traces.png", "cases_runs.csv", "cases_runs.json", "cases_summary.csv",
              "case_checks.csv", "case_checks.json", "cases.png"):
        assert f in names
    runs = json.loads((out / "heldout_runs.json").read_text())
    # 3 families x 5 zones x 2 noises x 3 compensators x 2 seeds
    assert len(runs) == 180
    assert not any(r["diverged"] for r in runs)
    zone = [r for r in runs if r["compensator"] == "nn-zone"]
    assert all(r["edge_lower_estimate"] < r["edge_upper_estimate"] for r in zone)
    for r in runs:  # the true edges recorded are those of the zone condition
        w = r["true_b"] - r["true_a"]
        scale = {"width0.6": 0.6, "width1.5": 1.5}.get(r["zone"], 1.0)
        assert w == pytest.approx(scale * 0.0998, rel=1e-9)
    _check_cases(out)
    checks = json.loads((out / "targets.json").read_text())
    assert checks and all(set(c) == {"target", "where", "value", "bound", "ok"}
                          for c in checks)
    md = (out / "heldout.md").read_text()
    assert "pulse experiment only" in md and "quick" in md
    # every numeric column of every table says its unit (docs/model.md)
    heads = [line for i, line in enumerate(md.splitlines()) if line.startswith("| ")
             and md.splitlines()[i + 1].startswith("|---")]
    assert len(heads) >= 10
    for line in heads:
        cols = [c.strip() for c in line.strip("|").split("|")]
        plain = {"compensator", "noise", "seeds", "diverged", "target", "where", "met",
                 "cases", "error met", "IAE met", "TV met", "no fault", "all met",
                 "family", "condition", "faults", "estimates right",
                 "edges flagged identified"}
        if "unit" in cols:  # the targets: one unit per row, in its own column
            plain |= {"unit", "measured", "bound"}
        assert all(c in plain or c.endswith(("units]", "units · s]", "true width]", "% of width]"))
                   for c in cols), line
    # a std printed is a real spread, never rounding noise of identical runs
    pairs = re.findall(r"(-?[0-9.]+(?:e[-+][0-9]+)?) ± ([0-9.]+(?:e[-+][0-9]+)?)", md)
    assert pairs  # two seeds: the noise and the NN weights differ
    assert all(float(sd) > 1e-12 * abs(float(m)) for m, sd in pairs), pairs
    mode = (out / "heldout.md").stat().st_mode & 0o777
    assert mode == 0o666 & ~_umask()  # readable as the umask allows (not mkstemp's 0600)


def _check_cases(out):
    """Issue #22's cases: every family x condition x compensator x seed, own seeds, the
    metrics recomputed here from the definitions, the checks against the better of
    lead-integral and nn-zone."""
    import csv

    from nnbc.studies.heldout import CASE_CONDITIONS, CASE_FAMILIES, CASE_SEED0

    cases = json.loads((out / "cases_runs.json").read_text())
    assert len(cases) == len(CASE_FAMILIES) * len(CASE_CONDITIONS) * 3 * 2
    assert {r["seed"] for r in cases} == {CASE_SEED0, CASE_SEED0 + 1}  # not the paper's
    assert not any(r["fault"] for r in cases)
    for r in cases:
        if r["family"] in ("steps-small", "ramp-hold"):
            assert r["hold_error"] is not None and r["hold_error"] >= 0
        else:
            assert r["hold_error"] is None  # a sine never holds
    checks = list(csv.DictReader(open(out / "case_checks.csv")))
    # only constant-bias is compared (the references are lead-integral and nn-zone)
    assert {c["compensator"] for c in checks} == {"constant-bias"}
    assert len(checks) == len(CASE_FAMILIES) * len(CASE_CONDITIONS)
    summ = {(r["family"], r["condition"], r["compensator"]): r
            for r in csv.DictReader(open(out / "cases_summary.csv"))}
    for c in checks:
        li = summ[(c["family"], c["condition"], "lead-integral")]
        zn = summ[(c["family"], c["condition"], "nn-zone")]
        m = c["metric"]
        best = min(float(li[m]), float(zn[m]))
        assert float(c["error_best"]) == best
        ok = float(c["error"]) <= 1.2 * best + 2e-5
        assert (c["error_ok"] == "True") == ok
        tv = (1.2 if c["condition"] == "noise-quant" else 2.0) * float(li["tv_command"])
        assert float(c["tv_bound"]) == pytest.approx(tv, rel=1e-12)
    md = (out / "heldout.md").read_text()
    assert "nn-null` is not registered" in md  # skipped gracefully


def test_hold_error_definition():
    """Mean over holds (>= 0.5 s) of the mean |e| over each hold's last 20 %."""
    import numpy as np

    from nnbc.studies.heldout import hold_error

    t = np.arange(3000) * 1e-3
    ref = np.where(t < 1.0, 0.0, np.where(t < 2.0, 0.5, 0.2))
    ref[2500:] = np.linspace(0.2, 0.5, 500)  # a ramp: not a hold
    y = ref.copy()
    y[800:1000] += 0.01    # last 20 % of hold 1
    y[1900:2000] -= 0.03   # last 10 % of hold 2 (half of its last 20 %)
    y[2000:2100] += 1.0    # start of hold 3: not counted
    want = np.mean([0.01, 0.015, 0.0])
    assert hold_error(t, ref, y) == pytest.approx(want, rel=1e-12)
    assert hold_error(t, np.linspace(0, 1, 3000), y) is None


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m


@pytest.mark.parametrize("args,needle", [
    (["--seeds", "0"], "--seeds"),
    (["--compensators", "magic"], "unknown compensator 'magic'"),
    (["--workers", "0"], "--workers"),
])
def test_heldout_bad_input(args, needle, tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["heldout", "--quiet", "--out", str(out), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and needle in err[0] and "Traceback" not in err[0]
    assert not out.exists()


def test_trapezoid_reference():
    """Ramps at the given rate, holds of the given length, levels in range, seeded."""
    import numpy as np

    from nnbc.scenario.references import make_reference, time_grid

    t = time_grid(30.0, 1e-3)
    opts = {"rate": 0.4, "hold": 2.0, "level_min": -0.4, "level_max": 0.4, "seed": 7}
    ref = make_reference(t, "trapezoid", opts)
    assert np.array_equal(ref, make_reference(t, "trapezoid", opts))
    assert not np.array_equal(ref, make_reference(t, "trapezoid", {**opts, "seed": 8}))
    slope = np.diff(ref) / 1e-3
    moving = np.abs(slope) > 1e-9
    # every moving sample ramps at 0.4/s (the knots' samples interpolate between slopes)
    assert np.mean(np.isclose(np.abs(slope[moving]), 0.4, rtol=1e-6)) > 0.98
    assert np.all(np.abs(slope) <= 0.4 * (1 + 1e-9))
    assert ref.min() >= -0.4 and ref.max() <= 0.4 and np.all(ref[t < 0.5] == 0.0)
    # holds (after the start) last 2 s
    still = np.concatenate([[False], ~moving, [False]])
    edges = np.flatnonzero(np.diff(still.astype(int)))
    runs = (edges[1::2] - edges[::2]) * 1e-3
    inner = runs[1:-1]  # the first is the start at 0, the last is cut by the end
    assert len(inner) >= 3 and np.allclose(inner, 2.0, atol=2.5e-3)


def test_case_estimate_check_judges_flagged_edges_only():
    """Issue #22's honest estimates: a flagged edge must be within 15 % of the true width,
    the null bias within 10 %; an unflagged estimate is not judged.  Values by hand:
    true edges -0.1, 0.1 (width 0.2)."""
    from nnbc.report.heldout import _estimate_errors

    run = {"true_a_end": -0.1, "true_b_end": 0.1, "null_bias_estimate": 0.004,
           "edge_lower_estimate": -0.092, "edge_upper_estimate": 0.5,
           "edge_lower_identified": True, "edge_upper_identified": False}
    got = _estimate_errors([run])
    # the lower edge is 0.008 off: 4 % of 0.2; the wild upper one is not flagged; no null
    # bias is judged without both flags
    assert got["edges_identified"] == 1
    assert got["edge_err_max_pct"] == pytest.approx(4.0)
    assert got["null_bias_err_max_pct"] is None
    both = dict(run, edge_upper_estimate=0.13, edge_upper_identified=True)
    got = _estimate_errors([run, both])
    assert got["edges_identified"] == 3
    assert got["edge_err_max_pct"] == pytest.approx(15.0)   # 0.03 / 0.2
    assert got["null_bias_err_max_pct"] == pytest.approx(2.0)  # 0.004 / 0.2
    assert _estimate_errors([{"true_a_end": -0.1, "true_b_end": 0.1}]) == {
        "edges_identified": 0, "edge_err_max_pct": None, "null_bias_err_max_pct": None}
