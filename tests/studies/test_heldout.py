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
              "traces.png"):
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
        plain = {"compensator", "noise", "seeds", "diverged", "target", "where", "met"}
        if "unit" in cols:  # the targets: one unit per row, in its own column
            plain |= {"unit", "measured", "bound"}
        assert all(c in plain or c.endswith(("units]", "units · s]", "true width]"))
                   for c in cols), line
    # a std printed is a real spread, never rounding noise of identical runs
    pairs = re.findall(r"(-?[0-9.]+(?:e[-+][0-9]+)?) ± ([0-9.]+(?:e[-+][0-9]+)?)", md)
    assert pairs  # two seeds: the noise and the NN weights differ
    assert all(float(sd) > 1e-12 * abs(float(m)) for m, sd in pairs), pairs
    mode = (out / "heldout.md").stat().st_mode & 0o777
    assert mode == 0o666 & ~_umask()  # readable as the umask allows (not mkstemp's 0600)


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
