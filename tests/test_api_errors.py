"""Bad input to the public API raises an nnbc.NnbcError (still a ValueError) whose key
(or source, for options and files) names what is wrong, as README "Python API" says."""

from __future__ import annotations

import numpy as np
import pytest

import nnbc


@pytest.fixture(scope="module")
def loop():
    model = nnbc.paper_model()
    lead = nnbc.design_lead(model, 5.0, 60.0)
    t = nnbc.time_grid(1.0, model.ts)
    return model, lead, t, nnbc.make_reference(t, "pulse")


def _raises(fn, key=None, source=None, text=None):
    with pytest.raises(nnbc.NnbcError) as info:
        fn()
    err = info.value
    assert isinstance(err, ValueError)
    assert (err.key, err.source) == (key, source), str(err)
    if text is not None:
        assert text in str(err)
    assert "\n" not in str(err)
    return err


def test_simulate_bad_reference_and_edges(loop):
    model, lead, t, ref = loop
    comp = nnbc.make_compensator("constant-bias")
    k = 4000
    nan_ref = ref.copy()
    nan_ref[k] = np.nan
    err = _raises(lambda: nnbc.simulate(model, lead, comp, nan_ref), "reference",
                  text="non-finite value")
    assert f"t = {k * model.ts:.6g} s" in str(err)
    _raises(lambda: nnbc.simulate(model, lead, comp, ref[:1]), "reference")
    _raises(lambda: nnbc.simulate(model, lead, comp, np.zeros((2, 10))), "reference")
    a, b = model.edges
    _raises(lambda: nnbc.simulate(model, lead, comp, ref, edges=(b, a)), "edges",
            text="need finite a < b")
    _raises(lambda: nnbc.simulate(model, lead, comp, ref, edges=(np.nan, b)), "edges")
    ea = np.full(len(ref), a)
    ea[123] = 2 * b  # reversed at one sample only
    err = _raises(lambda: nnbc.simulate(model, lead, comp, ref, edges=(ea, b)), "edges")
    assert f"t = {123 * model.ts:.6g} s" in str(err)
    _raises(lambda: nnbc.simulate(model, lead, comp, ref, noise_std=-1.0), "plant.noise_std")
    _raises(lambda: nnbc.simulate(model, lead, comp, ref, u_limits=(1.0, -1.0)), "u_limits")
    _raises(lambda: nnbc.simulate(model, lead, comp, ref, seed=-1), "seed")


def test_make_compensator_bad_name_and_options():
    err = _raises(lambda: nnbc.make_compensator("nn-zon"), "compensators.nn-zon",
                  text="unknown compensator 'nn-zon'")
    assert "nn-zone" in str(err)  # the known names are listed
    _raises(lambda: nnbc.make_compensator("nn-zone", bogus=1), "compensators.nn-zone.bogus",
            text="unknown option")
    _raises(lambda: nnbc.make_compensator("nn-zone", gamma=-1.0), "compensators.nn-zone.gamma")
    _raises(lambda: nnbc.make_compensator("nn-zone", gamma="big"), "compensators.nn-zone.gamma")
    _raises(lambda: nnbc.make_compensator("nn-zone", h=0.01, delta=0.02),
            "compensators.nn-zone.delta")
    _raises(lambda: nnbc.make_compensator("nn-zone", {"gamma": -1.0}, where="my.table"),
            "my.table.gamma")


def test_make_reference_and_time_grid(loop):
    _, _, t, _ = loop
    err = _raises(lambda: nnbc.make_reference(t, "pulsee"), "reference.kind",
                  text="unknown reference 'pulsee'")
    assert "pulse" in str(err).split("known:")[1]
    _raises(lambda: nnbc.make_reference(t, "pulse", {"wobble": 1.0}), "reference.wobble")
    _raises(lambda: nnbc.make_reference(t, "pulse", {"pos_start": 2.0, "pos_end": 1.0}),
            "reference.pos_end")
    _raises(lambda: nnbc.make_reference(t, "pulse", {"period": 2.0}), "reference.period")
    _raises(lambda: nnbc.make_reference(t, "staircase", {"level_min": 1.0}),
            "reference.level_min")
    _raises(lambda: nnbc.make_reference(t, "sine", {"frequency": float("nan")}),
            "reference.frequency")
    _raises(lambda: nnbc.make_reference(t, "pulse", where="experiments.p", options={
        "neg_start": 7.0, "neg_end": 6.0}), "experiments.p.neg_end")
    _raises(lambda: nnbc.time_grid(-1.0, 0.001), "duration")
    _raises(lambda: nnbc.time_grid(1.0, 0.0), "simulation.ts")


def test_csv_reference_names_the_csv(tmp_path, loop):
    _, _, t, _ = loop
    p = tmp_path / "r.csv"
    p.write_text("t,ref\n0,0\n0.5,nan\n")
    # the CSV's file and line lead the reason; the key is the reference's
    _raises(lambda: nnbc.make_reference(t, "csv", {"path": str(p)}), "reference",
            text=f"reference: {p}:3: non-finite value (sample 1)")


def test_model_lead_and_exports(tmp_path, loop):
    model, lead, _, _ = loop
    _raises(lambda: nnbc.design_lead(model, -1.0, 60.0), "controller.fc")
    _raises(lambda: nnbc.design_lead(model, 5.0, 95.0), "controller.pm")
    _raises(lambda: nnbc.Lead(-1.0, 1.0, 2.0), "controller.K")
    _raises(lambda: nnbc.HWModel(ts=-1.0), "plant.ts")
    _raises(lambda: nnbc.simulate_open_loop(model, [np.nan, 1.0]), "u")
    missing = tmp_path / "missing.toml"
    _raises(lambda: nnbc.load_model(missing), None, str(missing), text="cannot read")
    bad = tmp_path / "m.toml"
    bad.write_text("[model]\nts = 0.001\nnum = [0.0, 1.0]\nden = [1.0, -0.5]\nwobble = 1\n")
    _raises(lambda: nnbc.load_model(bad), "model.wobble", str(bad))
    _raises(lambda: nnbc.export_fmu("plnt", model, tmp_path / "x.fmu"), "kind")
    _raises(lambda: nnbc.export_fmu("loop", model, tmp_path / "x.fmu"), "scenario")
    scn = nnbc.paper_scenario()
    _raises(lambda: nnbc.generate_c(scn, "nope"), None, "--compensator")
    _raises(lambda: nnbc.generate_c(scn, "oracle-inverse"), None, "--compensator")
    _raises(lambda: nnbc.generate_c(scn, "nn-zone", real="half"), None, "--real")
    _raises(lambda: nnbc.run_heldout(seeds=0), None, "--seeds")
    _raises(lambda: nnbc.run_heldout(compensators=["nope"]), None, "--compensators")
    assert list(tmp_path.iterdir()) == [missing.parent / "m.toml"]  # nothing written
