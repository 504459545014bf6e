"""The robustness study: picks up every registered compensator, writes its outputs
atomically, and its recovery metric behaves as documented."""

import json

import numpy as np
import pytest

from nnbc import compensators
from nnbc.cli.main import main
from nnbc.studies import robustness


def test_recovery_metric():
    t = np.arange(0, 5, 0.01)
    err = np.where(t < 2, 0.001, 0.0)
    err = err + np.where((t >= 2) & (t < 2.5), 0.05, 0.0)
    m = robustness.recovery_metrics(t, err, 2.0)
    assert m["e_pre"] == pytest.approx(0.001)
    assert m["recovery_time"] == pytest.approx(0.5)
    assert robustness.recovery_metrics(t, np.full_like(t, 0.001), 2.0)["recovery_time"] == 0.0
    never = np.where(t < 2, 0.0, 0.1)
    assert robustness.recovery_metrics(t, never, 2.0)["recovery_time"] is None


def test_flight_reference_is_valid_and_fixed():
    t, ref, holds = robustness.flight_reference(60.0, 1e-3)
    t2, ref2, _ = robustness.flight_reference(60.0, 1e-3)
    assert np.array_equal(ref, ref2) and len(t) == 60000
    assert ref.min() > -1.90 and holds


def test_study_uses_every_registered_compensator(tmp_path, monkeypatch, capsys):
    """A stochastic compensator registered later (as the NN ones will be) is run over
    the seeds; deterministic ones once."""
    from dataclasses import dataclass
    from typing import ClassVar

    @dataclass(frozen=True)
    class NoisyBias(compensators.ConstantBias):
        name: ClassVar[str] = "noisy-bias"
        stochastic: ClassVar[bool] = True

        def pack(self, ctx, rng):
            p, s = super().pack(ctx, rng)
            return p + 1e-3 * rng.standard_normal(), s

    # defining the class registered it: take it out, so that monkeypatch removes it again
    compensators.COMPENSATORS.pop("noisy-bias", None)
    monkeypatch.setitem(compensators.COMPENSATORS, "noisy-bias", NoisyBias)
    monkeypatch.setattr(robustness, "PRESSURE_STEPS", {"drop-50": 0.5})
    monkeypatch.setattr(robustness, "RECOVERY_DURATION", 4.0)
    out = tmp_path / "rob"
    from nnbc.report import robustness as report

    res = report.run(out, seeds=2, quick=True, quiet=True)
    names = {p.name for p in out.iterdir()}
    assert names == {"manifest.json", "robustness.md", "offset_sweep.png", "offset_sweep.csv",
                     "offset_sweep.json", "recovery.png", "recovery.csv", "recovery.json",
                     "flight.png", "flight.csv", "flight.json"}
    sweep = json.loads((out / "offset_sweep.json").read_text())
    runs = sweep["runs"]
    assert {r["compensator"] for r in runs} == set(compensators.COMPENSATORS)
    assert sorted({r["seed"] for r in runs if r["compensator"] == "noisy-bias"}) == [0, 1]
    assert {r["seed"] for r in runs if r["compensator"] == "constant-bias"} == {0}
    offs = sorted({r["offset"] for r in runs})
    assert offs[0] == pytest.approx(-0.1) and offs[-1] == pytest.approx(0.1)
    assert len([r for r in res["flight"] if r["compensator"] == "noisy-bias"]) == 2
    stable = {"constant-bias", "lead-integral", "noisy-bias"}
    assert not any(r["diverged"] for r in res["flight"] if r["compensator"] in stable)
    # a diverged run (nn-paper's printed laws do diverge) carries its time and cause
    assert all(r["fault_time"] is not None and r["cause"] for r in res["flight"]
               if r["diverged"])
    md = (out / "robustness.md").read_text()
    assert "noisy-bias" in md and "Recovery" in md


def test_cli_quick(tmp_path, capsys):
    out = tmp_path / "q"
    assert main(["robustness", "--quick", "--quiet", "--seeds", "1", "--out", str(out)]) == 0
    assert (out / "robustness.md").exists()
    assert "results in" in capsys.readouterr().out


def test_streamed_flight_run_equals_simulate():
    from nnbc.model.environment import condition_inputs
    from nnbc.scenario.spec import default
    from nnbc.sim.simulate import simulate

    scn = default()
    t, ref, _ = robustness.flight_reference(0.8, scn.plant.ts, seed=3)
    vals = dict(robustness.FLIGHT_CONDITION, temperature_ramp_end=0.6, hysteresis=0.02,
                quantization=0.001, u_min=0.0, u_max=1.4, creep_rate=0.01)
    for comp in ("constant-bias", "lead-integral"):
        c = compensators.make_compensator(comp)
        kw = condition_inputs(vals, scn.plant, t).kwargs()
        a = simulate(scn.plant, scn.lead, c, ref, seed=5, decim=10, **kw)
        b = robustness.simulate_streamed(scn.plant, scn.lead, c, ref, vals, seed=5, decim=10,
                                         chunk=1234)
        for k in ("y", "r", "u", "diag"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), (comp, k)
        assert a.metrics == b.metrics


def test_streamed_flight_seeds_in_lanes_equal_single_streamed_runs():
    """The flight study's NN seeds run in lanes: each equals its own streamed run (and
    the classical compensators fall back to one run per seed)."""
    from nnbc.scenario.spec import default

    scn = default()
    t, ref, _ = robustness.flight_reference(0.8, scn.plant.ts, seed=3)
    vals = dict(robustness.FLIGHT_CONDITION, temperature_ramp_end=0.6, hysteresis=0.02,
                quantization=0.001, u_min=-1.0, u_max=2.4, creep_rate=0.01)
    for comp in ("nn-tracking-sigma", "nn-selmic-lewis", "constant-bias"):
        c = compensators.make_compensator(comp)
        got = robustness.simulate_streamed_seeds(scn.plant, scn.lead, c, ref, vals, [0, 2, 7],
                                                 decim=10, chunk=1234, min_lanes=1)
        for s, g in zip([0, 2, 7], got, strict=True):
            w = robustness.simulate_streamed(scn.plant, scn.lead, c, ref, vals, seed=s,
                                             decim=10, chunk=1234)
            for k in ("y", "r", "u", "diag"):
                assert np.array_equal(getattr(g, k), getattr(w, k)), (comp, s, k)
            assert (g.metrics, g.fault) == (w.metrics, w.fault)


def _flight_row(name, seed, diverged=False, value=0.01, first=None):
    return {"compensator": name, "seed": seed, "diverged": diverged,
            "cause": "weight norm beyond bound" if diverged else "",
            "fault_time": 30.0 + seed if diverged else None, "iae": 2.0 + seed,
            "rms_error": value, "max_abs_error": 1.0, "tv_command": 1.0,
            "hold_error": value, "hold_error_first_third": first,
            "hold_error_last_third": value}


def test_flight_table_units_dropped_column_and_all_diverged_compensator():
    from nnbc.report.robustness import md_flight

    rows = ([_flight_row("a", 0, value=0.01), _flight_row("a", 1, value=0.03)]
            + [_flight_row("b", s, diverged=True) for s in range(3)])
    md = md_flight(rows, ["a", "b"], 60.0)
    head = md[0]
    for col in ("RMS error [LVDT units]", "max \\|e\\| [LVDT units]",
                "hold error [LVDT units]", "hold error, last third [LVDT units]"):
        assert col in head, col
    # no run that did not diverge has a first-third value: the column is gone, and said so
    assert "first third" not in head
    notes = [ln for ln in md if ln.startswith("- ")]
    assert any("first third" in n and "0-20 s" in n for n in notes)
    b_note = next(n for n in notes if "**b**" in n)
    assert "3 of 3" in b_note and "30 s" in b_note and "32 s" in b_note
    assert "weight norm beyond bound" in b_note
    a_row = next(ln for ln in md if ln.startswith("| a |"))
    cells = [c.strip() for c in a_row.strip("|").split("|")]
    assert len(cells) == len(head.strip("|").split("|")) - 2  # the two escaped |e| pipes
    assert cells[4] == "0.02 ± 0.01"  # RMS error: mean and (population) std of 0.01, 0.03
    # a first-third value in one run keeps the column, and no note about it
    rows[0]["hold_error_first_third"] = 0.02
    md2 = md_flight(rows, ["a", "b"], 60.0)
    assert "hold error, first third [LVDT units]" in md2[0]
    assert not any("first third" in ln for ln in md2 if ln.startswith("- "))


def test_recovery_figure_names_its_seed_and_zone_units():
    from nnbc.report.robustness import recovery_figure

    t = np.linspace(0, robustness.RECOVERY_DURATION, 601)
    traces = {("x", c, e): (t, 0.001 * np.sin(t)) for c in robustness.PRESSURE_STEPS
              for e in ("step+", "step-")}
    fig = recovery_figure(traces, ["x"])
    assert f"seed {robustness.TRACE_SEED}" in fig.get_suptitle()
    titles = [a.get_title() for a in fig.axes]
    assert titles and all("command units" in tt for tt in titles)
