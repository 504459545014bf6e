"""The examples run as scripts (examples/tour.py is also the notebook tour, in jupytext's
percent format) and say what they claim: the tour's identified zone is the true one, and
its C export is bit-identical to the kernel where a C compiler is present."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_tour_runs_and_its_numbers_hold(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "tour.py")], cwd=tmp_path,
                       env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout
    m = re.search(r"identified dead zone \[(\S+), (\S+)\] \(true \[(\S+), (\S+)\]\)", out)
    assert m, out
    a, b, ta, tb = map(float, m.groups())
    assert abs(a - ta) < 2e-3 and abs(b - tb) < 2e-3
    res = re.findall(r"^(\S+)\s+steady-state error (\S+) LVDT units", out, re.M)
    sse = {k: float(v) for k, v in res}
    assert sse["nn-zone"] < sse["lead-integral"] < sse["constant-bias"]
    for f in ("pulse.png", "identified.toml"):
        assert (tmp_path / "tour-output" / f).stat().st_size > 0
    if shutil.which("cc") or shutil.which("gcc"):
        lines = [x for x in out.splitlines() if x.startswith("C vs Python kernel")]
        assert len(lines) == 2 and all("bit-identical u True" in x for x in lines), out
