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
    from nnbc.sim.simulate import simulate
    from nnbc.studies.scenario import default

    scn = default()
    t, ref, _ = robustness.flight_reference(0.8, scn.plant.ts, seed=3)
    vals = dict(robustness.FLIGHT_CONDITION, temperature_ramp_end=0.6, hysteresis=0.02,
                quantization=0.001, u_min=0.0, u_max=1.4, creep_rate=0.01)
    for comp in ("constant-bias", "lead-integral"):
        c = compensators.make_compensator(comp)
        kw, _ = condition_inputs(vals, scn.plant, t)
        a = simulate(scn.plant, scn.lead, c, ref, seed=5, decim=10, **kw)
        b = robustness.simulate_streamed(scn.plant, scn.lead, c, ref, vals, seed=5, decim=10,
                                         chunk=1234)
        for k in ("y", "r", "u", "diag"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), (comp, k)
        assert a.metrics == b.metrics


def test_streamed_flight_seeds_in_lanes_equal_single_streamed_runs():
    """The flight study's NN seeds run in lanes: each equals its own streamed run (and
    the classical compensators fall back to one run per seed)."""
    from nnbc.studies.scenario import default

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
