"""Numbers in README.md and docs/*.md that a command produces: the marked blocks are
what ``tools/docnumbers.py`` renders (deterministic ones equal a fresh run's; timings are
rendered from benchmarks/commands.json), and the block machinery replaces exactly the
marked text."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

from nnbc.report import docnumbers as dn

ROOT = Path(__file__).resolve().parents[1]


def tool():
    spec = importlib.util.spec_from_file_location("docnumbers_tool", ROOT / "tools/docnumbers.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_replace_blocks_inline_multiline_and_errors():
    text = ("a <!-- nnbc:begin x -->old<!-- nnbc:end x --> b\n"
            "<!-- nnbc:begin t -->\n| 1 |\n<!-- nnbc:end t -->\nrest\n")
    out = dn.replace_blocks(text, {"x": "new", "t": "| 2 |\n|---|"})
    assert out == ("a <!-- nnbc:begin x -->new<!-- nnbc:end x --> b\n"
                   "<!-- nnbc:begin t -->\n| 2 |\n|---|\n<!-- nnbc:end t -->\nrest\n")
    assert dn.blocks(out) == {"x": "new", "t": "\n| 2 |\n|---|\n"}
    assert dn.replace_blocks(out, {}) == out
    with pytest.raises(ValueError, match="no block named y"):
        dn.replace_blocks(text, {"y": "1"})
    with pytest.raises(ValueError, match="unpaired"):
        dn.replace_blocks("<!-- nnbc:begin x -->", {})


def test_every_marker_is_rendered_by_the_tool_and_every_block_exists():
    files = tool().FILES
    for md in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        rel = md.relative_to(ROOT).as_posix()
        found = re.findall(r"<!-- nnbc:begin ([\w.-]+) -->", md.read_text(encoding="utf-8"))
        listed = [n for names in files.get(rel, {}).values() for n in names]
        assert sorted(found) == sorted(listed), rel


def test_pulse_table_and_ratio_from_records():
    recs = []
    for cond, k in (("nominal", 1.0), ("bias-offset-plus", 2.0), ("bias-offset-minus", 4.0)):
        recs += [{"reference": "pulse", "condition": cond, "compensator": "constant-bias",
                  "diverged": False, "sse_mean": 0.012 * k, "iae": 0.25}]
        recs += [{"reference": "pulse", "condition": cond, "compensator": "nn-tracking",
                  "diverged": d, "sse_mean": v, "iae": 0.2}
                 for d, v in ((False, 0.001), (False, 0.003), (True, 9.0))]
    # means over the seeds that did not diverge: 0.002; ratios 6, 12, 24
    assert dn.error_ratio(recs, "nn-tracking") == "1/6.0 to 1/24"
    table = dn.pulse_table(recs)
    assert "| nominal | 0.012 / 0.250 |" in table
    assert "0.0020 / 0.200" not in table  # nn-tracking is not a column of the table


def test_timing_blocks_equal_the_committed_timings():
    """The timing blocks are those of benchmarks/commands.json (or its absence)."""
    proc = subprocess.run([sys.executable, str(ROOT / "tools/docnumbers.py"), "--check",
                           "--only", "times"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.slow
@pytest.mark.parametrize("source", ["reproduce", "robustness"])
def test_committed_numbers_equal_a_fresh_run(source):
    """Same seed, same bits: a fresh ``nnbc reproduce`` / ``nnbc robustness`` renders the
    committed blocks exactly (if this fails after a deliberate change, run
    ``python tools/docnumbers.py --only SOURCE`` and commit the docs)."""
    proc = subprocess.run([sys.executable, str(ROOT / "tools/docnumbers.py"), "--check",
                           "--only", source], capture_output=True, text=True, timeout=3600)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-3000:]
