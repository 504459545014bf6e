"""Legible output: markdown tables render (markdown-it-py, an independent CommonMark
parser with the GFM table rule), no literal nan, every divergence time listed, sse_zero
reported; progress lines without ``\\r`` off a terminal and an ETA weighted by work;
design-lead's exit status, lag naming and Nyquist wording; plot helpers return Figures;
the layers (studies never import report; ``nnbc --help`` loads no heavy library)."""

import ast
import io
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nnbc.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"

markdown_it = pytest.importorskip("markdown_it", reason="pip install markdown-it-py "
                                  "(in the test extra)")


def tables(md: str) -> list[tuple[list[str], list[list[str]]]]:
    """``(header cells, body rows)`` of every table markdown-it finds in ``md``, plus a
    check that every pipe-table line of the text became part of a rendered table."""
    tokens = markdown_it.MarkdownIt("commonmark").enable("table").parse(md)
    out, cur, row, cell, in_head = [], None, None, None, False
    for t in tokens:
        if t.type == "table_open":
            cur = ([], [])
        elif t.type == "thead_open":
            in_head = True
        elif t.type == "thead_close":
            in_head = False
        elif t.type == "tr_open":
            row = []
        elif t.type in ("th_open", "td_open"):
            cell = ""
        elif t.type == "inline" and cell is not None:
            cell = t.content
        elif t.type in ("th_close", "td_close"):
            row.append(cell)
            cell = None
        elif t.type == "tr_close":
            (cur[0].extend(row) if in_head else cur[1].append(row))
        elif t.type == "table_close":
            out.append(cur)
    n_lines = sum(1 for line in md.splitlines() if line.startswith("|")
                  and not line.startswith("|---"))
    assert n_lines == sum(1 + len(b) for _, b in out), "a pipe-table line did not render"
    return out


def assert_tables_render(md: str, min_tables: int = 1):
    found = tables(md)
    assert len(found) >= min_tables
    for head, body in found:
        assert head and all(h.strip() for h in head), head
        for r in body:
            # GFM pads short rows and drops extra cells: compare with the source text
            assert len(r) == len(head)
            assert all(c.strip() for c in r), r
            assert not any(c.strip().lower() in ("nan", "inf", "-inf", "none") for c in r), r
    assert "nan" not in md.replace("nanosecond", "")
    return found


def test_md_cell_escapes_pipes_and_drops_nan():
    from nnbc.report.tables import md_table

    md = "\n".join(md_table(["|e| before", "x"], [["a|b", float("nan")], [None, 1.5]]))
    (head, body), = tables(md)
    assert head == ["|e| before", "x"]
    assert body == [["a|b", "-"], ["-", "1.5"]]


def _rob_rows():
    rec = {"compensator": "c1", "condition": "drop-50", "pressure_after": 0.5,
           "zone_shift": -0.05, "reference": "step+", "level": 0.5, "runs": 5, "diverged": 1,
           "e_pre": 0.001, "peak_after": 0.05, "e_final": 0.002, "not_recovered": 2,
           "recovery_time": 0.8, "recovery_time_std": 0.1}
    sweep = [{"compensator": "c1", "offset": o, "runs": 2, "diverged": 0, "sse": 0.01,
              "sse_std": 0.001, "iae": 1.0, "iae_std": None} for o in (-0.1, 0.0, 0.1)]
    flight = [{"compensator": "c1", "seed": 0, "diverged": False, "iae": 1.0,
               "rms_error": 0.1, "max_abs_error": 0.5, "hold_error": None,
               "hold_error_first_third": float("nan"), "hold_error_last_third": 0.01}]
    return [rec], sweep, flight


def test_robustness_tables_render():
    from nnbc.report.robustness import md_flight, md_recovery, md_sweep

    rec, sweep, flight = _rob_rows()
    md = "\n".join(md_recovery(rec) + [""] + md_sweep(sweep, ["c1"]) + [""]
                   + md_flight(flight, ["c1"]))
    found = assert_tables_render(md, 4)
    head, body = found[0]
    assert "|e| before" in head and "peak |e| after" in head
    row = dict(zip(head, body[0], strict=True))
    assert row["not recovered"] == "2 of 4 (1 diverged)"
    assert row["recovery time [s]"] == "0.8 ± 0.1"


def test_report_md_of_a_run_renders_and_has_sse_zero(tmp_path):
    scn = tmp_path / "s.toml"
    scn.write_text('name = "md"\n[simulation]\nseeds = 1\n[conditions.c]\noffset = 0.0\n'
                   '[experiments.p]\nkind = "pulse"\nduration = 0.4\npos_start = 0.05\n'
                   'pos_end = 0.15\nneg_start = 0.2\nneg_end = 0.3\n'
                   '[compensators.constant-bias]\n[compensators.lead-integral]\n')
    out = tmp_path / "o"
    assert main(["run", str(scn), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    md = (out / "report.md").read_text()
    (head, body), = assert_tables_render(md)
    assert "sse_zero" in head
    import json

    recs = json.loads((out / "metrics.json").read_text())
    for r in body:
        row = dict(zip(head, r, strict=True))
        want = [x["sse_zero"] for x in recs if x["compensator"] == row["compensator"]][0]
        assert float(row["sse_zero"]) == pytest.approx(want, rel=1e-3)


def test_divergence_table_lists_every_time():
    from types import SimpleNamespace

    from nnbc.report.nn import long_summary

    times = [21.2, 53.3, 30.0, 25.5, 40.1]
    runs = [SimpleNamespace(diverged=True, cause="weight norm beyond bound", fault_time=x,
                            metrics={"iae": 1.0}, meta={"seed": i})
            for i, x in enumerate(times)]
    lines, recs = long_summary([("nn-paper", "nominal")], len(times), 60.0, [runs], 1.0)
    md = "\n".join(lines)
    (head, body), = assert_tables_render(md)
    cell = dict(zip(head, body[0], strict=True))["cause: divergence times [s]"]
    assert [float(x) for x in cell.split(":")[1].split(",")] == sorted(times)


# --------------------------------------------------------------------- progress
def test_progress_no_carriage_return_off_a_tty_and_weighted_eta(monkeypatch):
    from nnbc import progress as pg

    clock = {"t": 0.0}
    monkeypatch.setattr(pg.time, "perf_counter", lambda: clock["t"])
    buf = io.StringIO()
    p = pg.Progress(1000.0, "run", stream=buf, runs=11)
    monkeypatch.setattr(pg, "FILE_EVERY", 0.0)
    for _ in range(10):  # ten small runs of 10 units, one second each
        clock["t"] += 1.0
        p.advance(10.0)
    text = buf.getvalue()
    assert "\r" not in text and len(text.splitlines()) == 10
    # 100 of 1000 units in 10 s: the big run left takes 90 s (a count-based ETA says 1 s)
    assert text.splitlines()[-1].endswith("ETA 1.5 min")

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    q = pg.Progress(10.0, "run", stream=tty)
    clock["t"] += 1.0
    q.advance(5.0)
    q.done()
    assert tty.getvalue().startswith("\r") and tty.getvalue().endswith("\n")

    # start-up (compiling) before the first finished unit does not enter the rate: 20 s
    # to the first of 100 equal units, then one unit per 0.1 s
    buf = io.StringIO()
    r = pg.Progress(100.0, "run", stream=buf)
    clock["t"] += 20.0
    r.advance(1.0)
    assert "ETA" not in buf.getvalue()  # no rate measured yet
    for _ in range(10):
        clock["t"] += 0.1
        r.advance(1.0)
    assert buf.getvalue().splitlines()[-1].endswith("ETA 8.9 s")  # 89 left at 10 per s


def test_swept_grid_values_print_cleanly(tmp_path):
    from nnbc.studies import sweep

    (tmp_path / "s.toml").write_text('base = "paper"\n[parameters]\n'
                                     '"conditions.nominal.offset" = {start = -0.1, stop = 0.1, '
                                     'num = 11}\n[select]\ncompensators = ["constant-bias"]\n')
    sw = sweep.load_spec(tmp_path / "s.toml")
    vals = [p["conditions.nominal.offset"] for p in sw.points]
    assert [repr(v) for v in vals][:3] == ["-0.1", "-0.08", "-0.06"]
    assert max(abs(a - b) for a, b in zip(vals, np.linspace(-0.1, 0.1, 11), strict=True)) < 1e-15


# ------------------------------------------------------------------ design-lead
def test_design_lead_exit_status_lag_and_nyquist(tmp_path, capsys):
    import control

    from nnbc.model.plant import paper_model

    out = tmp_path / "bode"
    assert main(["design-lead", "--fc", "5", "--pm", "60", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("lead ") and f"written to {out / 'bode.png'}" in text
    # unstable / missed designs exit 1 with one line saying why
    for argv in (["--fc", "1e-6"], ["--pm", "1e-9"]):
        assert main(["design-lead", *argv, "--out", str(out)]) == 1
        cap = capsys.readouterr()
        assert "UNSTABLE" in cap.out
        assert len(cap.err.strip().splitlines()) == 1 and "misses" in cap.err
    # a lag is called a lag: check with python-control that the zero is above the pole
    assert main(["design-lead", "--fc", "2", "--pm", "45", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("lag ")
    wz = float(text.split("wz = ")[1].split()[0])
    wp = float(text.split("wp = ")[1].split()[0])
    c = control.tf([1 / wz, 1], [1 / wp, 1])
    assert abs(control.zeros(c)[0]) > abs(control.poles(c)[0])
    ph = np.angle(c(2j * np.pi * 2.0), deg=True)
    assert ph < 0  # a lag adds negative phase at the crossover
    nyq = 0.5 / paper_model().ts
    assert main(["design-lead", "--fc", f"{nyq:g}", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "at the Nyquist frequency" in err and "--fc" in err


# ---------------------------------------------------------------- figures, layers
def test_plot_helpers_return_figures_without_a_path():
    from matplotlib.figure import Figure

    from nnbc.model.lead import design_lead
    from nnbc.model.plant import paper_model
    from nnbc.report import plots

    m = paper_model()
    fig = plots.bode_figure(m, design_lead(m, 5.0, 60.0))
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    ent = {"label": "x", "w": np.linspace(-0.1, 0.1, 50), "wnn": np.zeros(50), "a": 0.6,
           "b": 0.7, "c": 0.65}
    assert isinstance(plots.learned_compensation_figure([ent]), Figure)
    for ax in fig.axes:
        assert ax.get_xlabel() == "" or "[" in ax.get_xlabel()
        assert "[" in ax.get_ylabel()


def test_bode_figure_title_and_margin_markers_are_those_of_margins():
    """The title names the plant, the lead and the spec; the PM marker spans -180 deg to
    -180 + PM at the crossover and the GM marker the loop's magnitude to 0 dB at the phase
    crossover, with margins()' numbers; the loop computed here (independently of the
    figure) has |L| = 1 at that crossover and |L| = 1/GM where its phase is -180 deg."""
    from nnbc.model.lead import design_lead, margins
    from nnbc.model.plant import paper_model
    from nnbc.report import plots

    m = paper_model()
    lead = design_lead(m, 5.0, 60.0)
    mg = margins(m, lead)
    fig = plots.bode_figure(m, lead, spec=(5.0, 60.0))
    title = fig.get_suptitle()
    assert m.name in title and f"K = {lead.K:.4g}" in title
    assert f"fz = {lead.fz:.4g} Hz" in title and f"fp = {lead.fp:.4g} Hz" in title
    assert "crossover 5 Hz" in title and "phase margin 60 deg" in title
    mag, ph = fig.axes
    (pm_line,) = [ln for ln in ph.get_lines() if ln.get_gid() == "pm"]
    (gm_line,) = [ln for ln in mag.get_lines() if ln.get_gid() == "gm"]
    fc, pm = mg["crossover_hz"], mg["phase_margin_deg"]
    fpc, gm_db = mg["phase_crossover_hz"], mg["gain_margin_db"]
    np.testing.assert_allclose(pm_line.get_xdata(), [fc, fc])
    lo, hi = pm_line.get_ydata()
    assert (lo + 180.0) % 360.0 == pytest.approx(0.0, abs=1e-9)
    assert hi - lo == pytest.approx(pm)
    np.testing.assert_allclose(gm_line.get_xdata(), [fpc, fpc])
    np.testing.assert_allclose(gm_line.get_ydata(), [-gm_db, 0.0])
    texts = " ".join(t.get_text() for a in fig.axes for t in a.texts)
    assert f"PM = {pm:.4g} deg" in texts and f"GM = {mg['gain_margin']:.4g}" in texts
    # the loop from the lead's Tustin coefficients and the plant's linearisation
    bd, ad = lead.discrete(m.ts)
    P = m.linearize()

    def loop(f):
        z = np.exp(2j * np.pi * f * m.ts)
        c = (bd[0] + bd[1] / z) / (ad[0] + ad[1] / z)
        return c * complex(np.ravel(P(z))[0])

    assert abs(loop(fc)) == pytest.approx(1.0, rel=1e-4)
    assert 180 + np.degrees(np.angle(loop(fc))) == pytest.approx(pm, abs=1e-3)
    assert 20 * np.log10(abs(loop(fpc))) == pytest.approx(-gm_db, abs=1e-3)
    assert abs(np.degrees(np.angle(loop(fpc)))) == pytest.approx(180.0, abs=1e-3)


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            yield node.module
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names)


def test_studies_do_not_import_report_and_parsers_live_in_cli():
    for path in (SRC / "nnbc" / "studies").glob("*.py"):
        bad = [m for m in _imports(path) if m.startswith("nnbc.report") or m == "matplotlib"
               or m.startswith("matplotlib.")]
        assert not bad, (path.name, bad)
        text = path.read_text()
        assert "add_parser" not in text and "def cmd_" not in text, path.name
    for path in (SRC / "nnbc").rglob("*.py"):
        assert "matplotlib.use(" not in path.read_text() or path.parent.name == "identify", path


def test_help_imports_no_heavy_library():
    code = ("import sys\nfrom nnbc.cli.main import build_parser\nbuild_parser()\n"
            "bad = [m for m in ('scipy.signal', 'scipy.optimize', 'matplotlib', 'numba', "
            "'control') if m in sys.modules]\nprint(bad)")
    env = dict(os.environ, PYTHONPATH=str(SRC))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
    r = subprocess.run([sys.executable, "-X", "importtime", "-m", "nnbc", "--help"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0
    mods = {line.split("|")[-1].strip() for line in r.stderr.splitlines() if "|" in line}
    assert not mods & {"scipy.signal", "scipy.optimize", "matplotlib"}, mods


def test_guard_estimate_bounds_the_measured_memory(tmp_path):
    """The size guard's estimate is an upper bound of the measured peak (VmHWM of a
    subprocess) and not wildly above it, for a long single run."""
    from nnbc.scenario import budget
    from nnbc.scenario.spec import load

    scn_path = tmp_path / "m.toml"
    scn_path.write_text('name = "m"\n[simulation]\nseeds = 1\n[conditions.c]\noffset = 0.0\n'
                        '[experiments.p]\nkind = "pulse"\nduration = 150.0\n'
                        '[compensators.constant-bias]\n')
    code = (f"import sys\nfrom nnbc.cli.main import main\nrc = main(['run', {str(scn_path)!r}, "
            f"'--out', {str(tmp_path / 'o')!r}, '--quiet', '--workers', '1'])\n"
            "print([l for l in open('/proc/self/status') if l.startswith('VmHWM')][0])")
    env = dict(os.environ, PYTHONPATH=str(SRC))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    peak = int(r.stdout.strip().splitlines()[-1].split()[1]) * 1024
    est = budget.scenario_estimate(load(scn_path), workers=1)["bytes"]
    assert peak <= est <= 3 * peak, (peak / 1e6, est / 1e6)
    assert math.isfinite(est)


def test_sweep_figure_colours_units_and_legend_fit():
    """The sweep figure (report.sweep.parameter_figure) with every registered compensator:
    one distinct colour each (the registry's, as in the other figures), the swept key's
    unit on the x axis, and the legend drawn inside the figure (matplotlib's own window
    extents after a draw)."""
    from types import SimpleNamespace

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from nnbc.compensators import COMPENSATORS
    from nnbc.report.sweep import parameter_figure

    p = "conditions.nominal.offset"
    sw = SimpleNamespace(metrics=["iae"], source="s.toml", params=[p, "seed"])
    flat = [{"reference": "pulse", "compensator": c, p: x, "iae": 0.1 + 0.01 * i + x,
             "diverged": False, "error": None}
            for i, c in enumerate(COMPENSATORS) for x in (-0.05, 0.0, 0.05)]
    fig = parameter_figure(sw, flat, p)
    FigureCanvasAgg(fig).draw()
    ax = fig.axes[0]
    colours = [tuple(line.get_color()) if not isinstance(line.get_color(), str)
               else line.get_color() for line in ax.get_lines()]
    assert len(colours) == len(COMPENSATORS) == len(set(colours))
    assert ax.get_xlabel() == f"{p} [command units]"
    r = fig.canvas.get_renderer()
    box = fig.legends[0].get_window_extent(r)
    W, H = fig.bbox.width, fig.bbox.height
    assert box.x0 >= 0 and box.y0 >= 0 and box.x1 <= W and box.y1 <= H, (box, W, H)


def test_sweep_figure_splits_a_second_parameter_and_logs_wide_metrics():
    """With one other swept parameter of two values, each compensator gets a line per
    value (solid, dashed) averaged over seeds only, the legend names the values, and a
    metric spanning more than two decades is drawn on a log axis (matplotlib's own
    state after the draw)."""
    from types import SimpleNamespace

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from nnbc.report.sweep import parameter_figure

    p, q = "conditions.nominal.offset", "experiments.pulse.amplitude"
    sw = SimpleNamespace(metrics=["sse_mean"], source="s.toml", params=[p, q, "seed"])
    flat = [{"reference": "pulse", "compensator": c, p: x, q: a, "seed": sd,
             "sse_mean": (1e-2 if c == "constant-bias" else 1e-5) * (1 + x) * a * (1 + sd),
             "diverged": False, "error": None}
            for c in ("constant-bias", "nn-zone") for x in (-0.05, 0.0, 0.05)
            for a in (0.5, 1.0) for sd in (0, 1)]
    fig = parameter_figure(sw, flat, p)
    FigureCanvasAgg(fig).draw()
    ax = fig.axes[0]
    lines = ax.get_lines()
    assert len(lines) == 4
    assert sorted(str(line.get_linestyle()) for line in lines) == ["-", "-", "--", "--"]
    # the solid constant-bias line: amplitude 0.5, mean over the two seeds
    cb = [line for line in lines if line.get_linestyle() == "-" and
          line.get_color() == lines[0].get_color()][0]
    assert np.allclose(cb.get_ydata(), [1e-2 * (1 + x) * 0.5 * 1.5 for x in (-0.05, 0.0, 0.05)])
    assert ax.get_yscale() == "log"
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert f"{q} = 0.5" in texts and f"{q} = 1.0" in texts


# ------------------------------------------------------------ number formatting
def test_formatter_keeps_significant_figures_and_floors_noise():
    from nnbc.report.fmt import err, num, pm

    # trailing zeros kept, no trailing "."; rounding carries into the next digit
    assert [num(0.12), num(1.0), num(100.0), num(1234.5), num(-0.02)] == [
        "0.120", "1.00", "100", "1.23e+03", "-0.0200"]
    assert num(0.99951) == "1.00" and num(9.9996, 4) == "10.00"
    assert num(0.0) == "0" and num(3) == "3" and num(None) == "-"
    assert num(float("nan")) == "-" and num(np.float64("inf")) == "-"
    # solver noise in an error prints as such; an estimate keeps its value
    assert err(1.49e-13) == "<1e-9" and err(-2e-10) == "<1e-9" and err(2e-9) == "2.00e-09"
    assert num(1.49e-13) == "1.49e-13"
    # the std: two significant figures, none for identical runs (rounding noise)
    assert pm(1.0, 0.0036) == "1.00 ± 0.0036"
    assert pm(0.0269, 0.002) == "0.0269 ± 0.0020"
    assert pm(0.0269, 3.5e-18) == "0.0269" and pm(0.0269, 0.0) == "0.0269"
    assert pm(0.0269, None) == "0.0269" and pm(None, 0.1) == "-"
    # a spread below the noise floor of an error is noise too; without a floor it shows
    assert pm(5e-6, 1e-10, floor=1e-9) == "5.00e-06"
    assert pm(5e-6, 1e-10) == "5.00e-06 ± 1.0e-10"
    for v in np.geomspace(1e-8, 1e8, 97):  # every value keeps 3 significant figures
        s = num(float(v))
        assert float(s) == pytest.approx(float(f"{v:.3g}"), rel=1e-12)
        assert len(s.split("e")[0].replace("-", "").replace(".", "").lstrip("0")) == 3, s


def _heldout_rows():
    """Summary rows of two compensators on every zone: one deterministic (a std of
    rounding noise), one with a real spread."""
    from nnbc.studies.heldout import ZONES

    rows = []
    for c, std in (("constant-bias", 3.5e-18), ("nn-zone", 0.0011)):
        for z in ZONES:
            row = {"family": "staircase", "zone": z, "noise": "noise0", "compensator": c,
                   "runs": 5, "diverged": 0, "null_bias_err_max": 0.02,
                   "edge_lower_err_max": 0.031, "edge_upper_err_max": None}
            for m in ("sse_mean", "iae", "tv_command", "max_abs_error"):
                row[m], row[m + "_std"] = 0.0269, std
            rows.append(row)
    return rows


def test_heldout_tables_have_units_and_no_noise_std():
    from nnbc.report import heldout as h
    from nnbc.scenario.spec import default

    rows = _heldout_rows()
    names = ["constant-bias", "nn-zone"]
    flights = [{"compensator": c, "diverged": False, "iae": 2.84, "rms_error": 0.0841,
                "max_abs_error": 1.03, "tv_command": 3250.0} for c in names for _ in range(3)]
    scn_conds = list(default().conditions)
    paper = [{"family": fam, "zone": z, "compensator": c, "diverged": False,
              "sse_mean": 1.49e-13, "iae": 0.12}
             for fam in ("paper-pulse", "paper-sine") for z in sorted(scn_conds)
             for c in names]
    md = "\n".join(h._md_family(rows, names, "staircase", "noise0", "sse_mean")
                   + h._md_family(rows, names, "staircase", "noise0", "iae")
                   + h._md_family(rows, names, "staircase", "noise0", "tv_command")
                   + h._md_estimates(rows, names) + h._md_flight(flights, names)
                   + h._md_paper(paper, names))
    found = assert_tables_render(md, 6)
    want = ["[LVDT units]", "[LVDT units · s]", "[command units]", "[% of the true width]"]
    for (head, _), unit in zip(found, want + [None, None], strict=True):
        if unit:  # every zone column of the per-zone tables
            assert all(unit in x for x in head[-5:]), head
    fl_head = found[4][0]
    assert [u for x in fl_head for u in ("[LVDT units · s]", "[LVDT units]", "[command units]")
            if x.endswith(u)] == ["[LVDT units · s]", "[LVDT units]", "[LVDT units]",
                                  "[command units]"]
    for _, body in found[:3]:
        cells = dict((r[0].strip("*"), r[1:]) for r in body)
        assert all(c == "0.0269" for c in cells["constant-bias"])  # no "± 3.5e-18"
        assert all(c == "0.0269 ± 0.0011" for c in cells["nn-zone"])
    assert "e-18" not in md and "e-13" not in md
    # the estimates in % of the true width, 3 significant figures, "-" where none
    assert found[3][1][0][2] == "2.00 / 3.10 / -"
    # the paper table: the scenario's condition order (nominal first), noise floored
    head, body = found[5]
    conds = [x.split(", ")[1].split(" [")[0] for x in head if x.startswith("pulse sse")]
    assert conds[0] == "nominal" and conds == scn_conds
    assert body[0][1:1 + len(conds)] == ["<1e-9"] * len(conds)
    assert body[0][1 + len(conds)] == "0.120"
