"""Display units (``[units]``, nnbc.scenario.units) in figures and tables, and the three
figures issue 23 names: the experiment figure's small multiples (at most a few lines per
panel), learned_compensation's axis labels once per row (no overlap), and the flight
figure's |error| range (no band clipped)."""

from __future__ import annotations

import numpy as np
import pytest

import nnbc
from nnbc.report import plots
from nnbc.report.robustness import flight_figure
from nnbc.report.tables import summary_table
from nnbc.scenario.spec import ScenarioError, build
from nnbc.scenario.units import Units
from nnbc.sim.results import SimResult

MM = Units("mm", 12.5, "mA", 8.0, "ms", 1000.0)


def fake_result(name, k, n=2000):
    """A run-shaped SimResult: a pulse reference and an error of 1e-3 (k + 1)."""
    t = np.arange(n) * 1e-3
    ref = np.where((t > 0.5) & (t < 1.5), 1.0, 0.0)
    y = ref - 1e-3 * (k + 1)
    u = 0.7 + 0.1 * np.sin(t + k)
    diag = np.column_stack([u - 0.1, np.zeros(n)])
    return SimResult(t=t, ref=ref, y=y, r=u - 0.7, u=u, diag=diag,
                     metrics={"sse_mean": 1e-3 * (k + 1)}, meta={"compensator": name, "seed": 0})


def test_units_table_parses_and_rejects_bad_values():
    assert build({}).units == Units()
    u = build({"units": {"position": "mm", "position_scale": 12.5, "command": "mA"}}).units
    assert (u.position, u.position_scale, u.command, u.command_scale) == ("mm", 12.5, "mA", 1.0)
    for bad, key in (({"position_scale": 0.0}, "units.position_scale"),
                     ({"time_scale": -2.0}, "units.time_scale"),
                     ({"command": " "}, "units.command"),
                     ({"speed": "m/s"}, "units.speed"),
                     ({"position": 3}, "units.position")):
        with pytest.raises(ScenarioError) as exc:
            build({"units": bad}, source="u.toml")
        assert exc.value.key == key and exc.value.source == "u.toml"


def test_summary_table_scales_values_by_dimension():
    rows = [{"condition": "c", "reference": "r", "compensator": "x", "runs": 1,
             "diverged": 0, "iae": 0.2, "sse_mean": 0.001, "tv_command": 3.0}]
    md = summary_table(rows, metrics=("iae", "sse_mean", "tv_command"), units=MM)
    cells = md.splitlines()[-1].split("|")[6:9]
    # IAE: position x time, sse: position, TV of the command: command
    assert [float(c) for c in cells] == pytest.approx([0.2 * 12.5 * 1000, 0.001 * 12.5, 24.0])


def test_experiment_figure_small_multiples_and_units():
    names = list(nnbc.COMPENSATORS)
    res = [fake_result(n, k) for k, n in enumerate(names)]
    fig = plots.experiment_figure(res, order=names, units=MM)
    axes = fig.axes
    # every panel: the reference (top row) + at most MAX_LINES compensators + the baseline
    assert len(axes) > 5
    for ax in axes:
        assert len(ax.get_lines()) <= plots.MAX_LINES + 2
    # every compensator is drawn in exactly one column (the baseline in all of them)
    labels = [line.get_label() for ax in fig.axes for line in ax.get_lines()]
    for n in names[1:]:
        assert labels.count(n) == 1, n
    ylabels = " ".join(a.get_ylabel() for a in axes) + " ".join(a.get_xlabel() for a in axes)
    assert "[mm]" in ylabels and "[mA]" in ylabels and "[ms]" in ylabels
    assert "LVDT" not in ylabels
    # values drawn in display units: the reference's 1.0 is 12.5 mm, 2 s is 2000 ms
    ref_line = next(ln for ln in fig.axes[0].get_lines() if ln.get_label() == "reference")
    assert np.max(ref_line.get_ydata()) == pytest.approx(12.5)
    assert np.max(ref_line.get_xdata()) == pytest.approx(1999.0)
    # few compensators: one column, solid lines, as before
    fig1 = plots.experiment_figure(res[:3], order=names)
    assert len(fig1.axes) == 5
    assert {ln.get_linestyle() for ln in fig1.axes[0].get_lines()[1:]} == {"-"}


def test_learned_compensation_labels_once_per_row_and_do_not_overlap():
    ent = {"label": "x", "w": np.linspace(-0.3, 0.3, 200), "wnn": np.zeros(200), "a": 0.6,
           "b": 0.7, "c": 0.65, "compensator": "nn-tracking-sigma"}
    fig = plots.learned_compensation_figure([ent] * 4, units=MM)
    assert all(a.get_xlabel() == "" for a in fig.axes)
    assert "[mA]" in fig._supxlabel.get_text() and "[mA]" in fig._supylabel.get_text()
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    rend = canvas.get_renderer()
    boxes = [lab.get_window_extent(rend) for a in fig.axes for lab in a.get_xticklabels()
             if lab.get_text()]
    boxes.append(fig._supxlabel.get_window_extent(rend))
    boxes += [leg.get_window_extent(rend) for leg in fig.legends]
    for i, b in enumerate(boxes):
        for c in boxes[i + 1:]:
            assert not b.overlaps(c), (b, c)


def test_flight_figure_error_range_clips_no_band():
    n = 6000
    t = np.arange(n) * 0.1
    ref = np.sign(np.sin(t / 7))
    rng = np.random.default_rng(0)
    traces = {}
    for k, name in enumerate(("constant-bias", "lead-integral", "nn-zone")):
        e = 1e-3 * (k + 1) * rng.standard_normal(n)
        e[::500] = 0.9 * (k + 1)          # transients far beyond the hold error
        traces[name] = (t, ref - e, e, np.zeros(n))
    fig = flight_figure((t, ref, np.zeros(n)), traces, list(traces))
    err_axes = [a for a in fig.axes if a.get_yscale() == "log"]
    assert len(err_axes) == 3
    peak = max(np.max(np.abs(tr[2])) for tr in traces.values())
    for a in err_axes:
        lo, hi = a.get_ylim()
        assert hi >= peak and lo <= 1e-3   # the transients and the hold error both show


def test_heldout_estimates_figure_leaves_out_unidentified_edges(tmp_path):
    """An edge that was not identified has no estimate (None in the records): the figure
    draws the identified ones and leaves those out (it used to stop the whole report)."""
    from matplotlib.image import imread

    from nnbc.report.heldout import _estimates_figure
    from nnbc.studies.heldout import NOISES, ZONES

    recs = []
    for zone in ZONES:
        for noise in NOISES:
            for seed, (lo, up) in enumerate([(-0.21, 0.19), (None, 0.2), (None, None)]):
                recs.append({"family": "staircase", "zone": zone, "noise": noise,
                             "compensator": "nn-null", "seed": seed, "diverged": False,
                             "true_a": -0.2, "true_b": 0.2, "duration": 40.0,
                             "edge_lower_estimate": lo, "edge_upper_estimate": up})
    path = tmp_path / "estimates.png"
    _estimates_figure(recs, ["nn-null"], path)
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.std() > 0


def test_condition_with_a_text_value_in_the_figure_title(tmp_path):
    """A condition whose value is a word (``null_shape = "smooth"``) is named in its
    experiment figure's title like the numbers are (``nnbc run`` of
    scenarios/valve-null.toml stopped on it)."""
    from conftest import TINY_SCENARIO

    from nnbc.cli.main import main

    p = tmp_path / "valve.toml"
    p.write_text(TINY_SCENARIO.replace("[conditions.nominal]\noffset = 0.0\n",
                                       "[conditions.nominal]\noffset = 0.0\n"
                                       "[conditions.smooth]\nnull_shape = \"smooth\"\n"))
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    assert (out / "smooth_s.png").is_file()
