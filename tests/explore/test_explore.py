"""``nnbc explore``, server side: the page's callbacks (a Bokeh Document without a
browser, computations run in the callback) against ``nnbc run`` on the exported TOML, the
plotted data against the full traces, the Bode data against scipy.signal, bad values.

Needs ``pip install '.[explore]'`` (bokeh, tomli-w).
"""

from __future__ import annotations

import html
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("bokeh", reason="pip install '.[explore]' (bokeh) to build the page")
pytest.importorskip("tomli_w", reason="pip install '.[explore]' (tomli-w) to export TOML")

from bokeh.document import Document  # noqa: E402

from nnbc.explore import session as S  # noqa: E402
from nnbc.explore.app import Page  # noqa: E402

SRC = Path(__file__).resolve().parents[2] / "src"
ROOT = SRC.parent


def _env():
    return {**os.environ, "PYTHONPATH": str(SRC)}


@pytest.fixture()
def page(tmp_path):
    return Page(Document(), out_dir=tmp_path / "export", threaded=False)


def _nnbc_run(scenario, out) -> list:
    """``nnbc run`` on the exported file, in a subprocess: its metrics.json records."""
    p = subprocess.run([sys.executable, "-m", "nnbc", "run", str(scenario), "--out",
                        str(out), "--workers", "1", "--quiet"], env=_env(),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return json.loads((Path(out) / "metrics.json").read_text())


def _input(box, key):
    return next(c for c in box.children if (c.name or "").endswith("." + key))


def test_callbacks_give_the_metrics_of_nnbc_run(page, tmp_path):
    w = page.w
    w["offset"].value = 0.03
    w["width_scale"].value = 1.5  # the true zone 1.5 times as wide as the identified one
    w["noise_std"].value = 0.0005
    w["seed"].value = 2
    w["compensators"].value = ["constant-bias", "nn-tracking-sigma", "lead-integral-gated"]
    w["edit"].value = "nn-tracking-sigma"
    _input(page.comp_box, "gamma").value = "0.5"
    w["drift"].value = "creep"
    w["fc"].value = 6.0
    assert page.message.text == ""
    out = page.outcome
    assert set(out.runs) == {"constant-bias", "nn-tracking-sigma", "lead-integral-gated"}
    assert out.runs["nn-tracking-sigma"].seed == 2
    assert out.runs["constant-bias"].seed == 0  # deterministic: seed 0, as nnbc run
    page._export()
    folder = tmp_path / "export"
    assert "wrote" in page.export_div.text
    for name in ("scenario.toml", "response.png", "bode.png", "inverse.png"):
        f = folder / name
        assert f.stat().st_size > 0
        umask = os.umask(0)
        os.umask(umask)
        assert f.stat().st_mode & 0o777 == 0o666 & ~umask, name
    doc = tomllib.loads((folder / "scenario.toml").read_text())
    assert doc["conditions"]["explore"] == {"offset": 0.03, "width_scale": 1.5,
                                            "noise_std": 0.0005, "creep_rate": 0.005,
                                            "creep_start": 1.0}
    assert doc["compensators"]["nn-tracking-sigma"] == {"gamma": 0.5}
    assert doc["controller"]["fc"] == 6.0

    recs = _nnbc_run(folder / "scenario.toml", tmp_path / "run")
    for name, run in out.runs.items():
        rec = [r for r in recs if r["compensator"] == name and r["seed"] == run.seed]
        assert len(rec) == 1, name
        for key, val in run.result.metrics.items():
            if val is None:
                assert rec[0][key] is None, (name, key)
            else:
                assert rec[0][key] == val, (name, key)  # same bits (JSON keeps a float's)
        # the table shows those numbers
        row = S.metric_rows(out)[name]
        assert row[0] == f"{rec[0]['iae']:.4g}"


def test_metrics_and_plots_against_the_traces(page):
    out = page.outcome
    ts = out.scenario.plant.ts
    for run in out.runs.values():
        res = run.result
        assert len(res.t) == 80_000  # 8 s at Ts = 1e-4, not decimated
        # IAE from the logged error, independently of the compiled running sum
        assert res.metrics["iae"] == pytest.approx(np.sum(np.abs(res.ref - res.y)) * ts,
                                                   rel=1e-9)
        for key, full in (("y", res.y), ("e", res.error), ("u", res.u)):
            x, y = run.traces[key]
            assert len(y) <= 2 * S.PLOT_BUCKETS + 80  # decimated for the browser
            assert np.all(np.diff(x) >= 0)  # in time order
            assert y.max() == full.max() and y.min() == full.min()  # extremes kept
        # the estimates: the median of u - r where 0 < r < h in the second half
        h = 0.5 * (out.scenario.plant.edges[1] - out.scenario.plant.edges[0])
        sl = slice(len(res.t) // 2, None)
        r, d = res.r[sl], res.u[sl] - res.r[sl]
        sel = (r > 0) & (r < h)
        if sel.any():
            assert run.estimates["b_hat"] == pytest.approx(np.median(d[sel]))
    cb = out.runs["constant-bias"].estimates
    assert cb["a_hat"] == pytest.approx(out.bias0) and cb["b_hat"] == pytest.approx(out.bias0)
    # the plotted data went to the page's sources
    assert np.array_equal(page.src["constant-bias"]["y"].data["y"],
                          out.runs["constant-bias"].traces["y"][1])
    assert not page.rend["nn-paper"][0].visible


def test_bode_and_margins_against_scipy(page):
    import scipy.signal as sig

    page.w["fc"].value = 8.0
    page.w["pm"].value = 50.0
    out = page.outcome
    assert out.margins["crossover_hz"] == pytest.approx(8.0, rel=1e-3)
    assert out.margins["phase_margin_deg"] == pytest.approx(50.0, abs=0.05)
    assert "crossover 8 Hz" in page.margins_div.text
    ts = out.scenario.plant.ts
    P = out.scenario.plant.linearize()
    bz, az = out.scenario.lead.discrete(ts)
    f = out.bode["f"]
    _, hp = sig.dfreqresp((np.ravel(P.num[0][0]), np.ravel(P.den[0][0]), ts),
                          w=2 * np.pi * f * ts)
    _, hc = sig.dfreqresp((bz, az, ts), w=2 * np.pi * f * ts)
    np.testing.assert_allclose(page.src_bode.data["plant_db"], 20 * np.log10(np.abs(hp)),
                               atol=1e-6)
    np.testing.assert_allclose(out.bode["loop_db"], 20 * np.log10(np.abs(hp * hc)), atol=1e-6)
    # loop gain 0 dB at the crossover
    k = np.argmin(np.abs(out.bode["loop_db"]))
    assert f[k] == pytest.approx(8.0, rel=0.03)


BAD = [
    ("duration", "abc", "duration: expected a number"),
    ("duration", "nan", "duration: must be finite"),
    ("duration", "-1", "duration: must be positive"),
    ("comp.gamma", "-1", "gamma: must be positive"),
    ("comp.n1", "x", "n1: expected int"),
    ("ref.amplitude", "5", "beyond the plant's valid range"),
    ("ref.pos_end", "0.5", "each pulse must start before it ends"),
    ("drift.creep_rate", "3", "creep_rate: |creep_rate| must be at most"),
    ("pm", 20.0, "phase margin"),
    ("zoom", "-2", "half height"),
]


def test_bad_values_show_a_message_and_keep_the_page(page):
    page.w["drift"].value = "creep"
    page.w["edit"].value = "nn-tracking-sigma"

    def control(key):
        for prefix, box in (("comp.", page.comp_box), ("ref.", page.ref_box),
                            ("drift.", page.drift_box)):
            if key.startswith(prefix):
                return _input(box, key[len(prefix):])
        return page.w[key]

    for key, value, words in BAD:
        n = page.runs_done
        shown = page.src["constant-bias"]["y"].data["y"]
        widget = control(key)
        good = widget.value
        widget.value = value
        assert words in html.unescape(page.message.text), key
        assert page.runs_done == n  # no new run drawn: the last good one stays
        assert page.src["constant-bias"]["y"].data["y"] is shown
        if key == "duration":
            page._export()  # export still writes the last good run
            assert "wrote" in page.export_div.text
        widget.value = good
        assert page.message.text == "", key


def test_a_good_value_clears_the_message(page):
    page.w["duration"].value = "abc"
    assert page.message.text
    page.w["duration"].value = "4"
    assert page.message.text == ""
    assert len(page.outcome.runs["constant-bias"].result.t) == 40_000


def test_reference_kinds_come_from_the_registry(page):
    from nnbc.scenario.references import REFERENCES, reference_options

    assert page.w["kind"].options == list(REFERENCES)
    page.w["kind"].value = "sine"
    assert [c.name for c in page.ref_box.children] == [f"ref.{k}" for k in
                                                      reference_options("sine")]
    assert page.message.text == "" and page.outcome.settings.kind == "sine"


def test_start_from_a_scenario_file():
    s = S.settings_from_scenario(ROOT / "scenarios" / "thermal-ramp.toml")
    doc = S.scenario_doc(s)
    from nnbc.scenario.spec import build, load

    scn = build(doc)
    ref = load(ROOT / "scenarios" / "thermal-ramp.toml")
    c0 = next(iter(ref.conditions.values()))
    assert scn.conditions["explore"].values == c0.values
    assert list(scn.compensators) == list(ref.compensators)


def test_cli_bad_input_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    # a valid scenario the page cannot show (an explicit lead): refused before serving
    bad.write_text('[controller]\nK = 3.0\nfz = 4.0\nfp = 6.0\n')
    for args, words in (([str(bad), "--no-browser"], "bad.toml: controller.K"),
                        (["--port", "0", "--no-browser"], "--port")):
        p = subprocess.run([sys.executable, "-m", "nnbc", "explore", *args], env=_env(),
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and words in lines[0] and "Traceback" not in p.stderr


def test_compared_shifts_are_the_conditions_nnbc_run_runs(page, tmp_path):
    """'compare: also at true-zone shifts': each compensator also runs with the true zone
    shifted by each value (same settings otherwise); the exported TOML holds one
    condition per shift, nnbc run on it gives the same metrics bit for bit, the table's
    worst-of row is the max over the conditions, and the dashed error lines show the
    shifted runs' errors."""
    w = page.w
    w["compensators"].value = ["constant-bias", "nn-zone"]
    w["shifts"].value = "-0.05, 0.05"
    assert page.message.text == ""
    out = page.outcome
    for run in out.runs.values():
        assert list(run.shifted) == [-0.05, 0.05]
    # the shifted runs are other runs: the zone moved under the same controller, whose
    # settings (built from the identified zone) stay
    cb = out.runs["constant-bias"]
    iae = [cb.result.metrics["iae"]] + [r.metrics["iae"] for r, _ in cb.shifted.values()]
    assert len(set(iae)) == 3
    assert all(r.meta["condition"] == S.shift_condition(v) for v, (r, _) in
               cb.shifted.items())
    rows = S.metric_rows(out)
    i = next(k for k, lab in enumerate(rows["metric"]) if lab.startswith("IAE")
             and "worst" in lab)
    for name, run in out.runs.items():
        worst = max([run.result.metrics["iae"]] + [r.metrics["iae"] for r, _ in
                                                  run.shifted.values()])
        assert rows[name][i] == f"{worst:.4g}"
        srcs, rs = page.src[name], page.rend[name]
        assert rs[4].visible and rs[5].visible and not rs[6].visible
        x, y = run.shifted[0.05][1]
        assert np.array_equal(srcs["e1"].data["y"], np.asarray(y))
    page._export()
    folder = tmp_path / "export"
    doc = tomllib.loads((folder / "scenario.toml").read_text())
    assert set(doc["conditions"]) == {"explore", "explore-shift-0.05", "explore-shift+0.05"}
    assert doc["conditions"]["explore-shift+0.05"] == {"offset": 0.05}
    recs = _nnbc_run(folder / "scenario.toml", tmp_path / "run")
    for name, run in out.runs.items():
        for v, (res, _) in run.shifted.items():
            rec = [r for r in recs if r["compensator"] == name and r["seed"] == run.seed
                   and r["condition"] == S.shift_condition(v)]
            assert len(rec) == 1 and rec[0]["iae"] == res.metrics["iae"], (name, v)
    # the page starts again from its own export, shifts included
    assert S.settings_from_scenario(folder / "scenario.toml").shifts == (-0.05, 0.05)
    w["shifts"].value = "0.1, x"
    assert "compare shifts" in page.message.text
    w["shifts"].value = "0.01, 0.02, 0.03, 0.04, 0.05"
    assert "at most 4" in page.message.text
