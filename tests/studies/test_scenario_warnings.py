"""Scenarios that run but not as probably meant: a pulse beyond the end of the run or cut
short by it is a warning (one stderr line of ``nnbc run``, the run goes on); a frequency
at or above Nyquist is an error naming the key; a bad sweep metric is named."""

from __future__ import annotations

import pytest

import nnbc
from nnbc.cli.main import main
from nnbc.scenario.spec import ScenarioError, pulse_warnings
from nnbc.studies import sweep

HEAD = """name = "w"
[simulation]
seeds = 1
[conditions.nominal]
[compensators.constant-bias]
"""


def _load(tmp_path, experiments: str):
    p = tmp_path / "w.toml"
    p.write_text(HEAD + experiments)
    return p, nnbc.load_scenario(p)


def test_pulse_entirely_beyond_duration_warns_under_its_start(tmp_path):
    p, scn = _load(tmp_path, "[experiments.late]\nkind = 'pulse'\nduration = 2.0\n"
                             "pos_start = 0.5\npos_end = 1.0\nneg_start = 3.0\nneg_end = 3.5\n")
    assert len(scn.warnings) == 1
    w = scn.warnings[0]
    assert w.startswith(f"{p}: experiments.late.neg_start: the negative pulse [3, 3.5) s")
    assert "never happens" in w


def test_duration_cutting_the_default_pulse_warns_under_duration(tmp_path):
    # default pulses: +1 on [1, 3) s, -1 on [5, 7) s
    p, scn = _load(tmp_path, "[experiments.a]\nkind = 'pulse'\nduration = 6.0\n"
                             "[experiments.b]\nkind = 'pulse'\nduration = 4.0\n")
    assert scn.warnings == (
        f"{p}: experiments.a.duration: the negative pulse [5, 7) s is cut short by the end "
        "of the run (duration 6 s): its plateau lasts 1 s instead of 2 s",
        f"{p}: experiments.b.duration: the negative pulse [5, 7) s starts at or after the "
        "end of the run (duration 4 s): it never happens, its plateau metrics are '-'")


@pytest.mark.parametrize("duration, n", [(8.0, 0), (7.0, 0), (6.99, 1), (5.0, 1), (3.0, 1),
                                         (2.5, 2), (1.0, 2)])
def test_pulse_warnings_boundaries(duration, n):
    # a pulse ending exactly at the end of the run is whole; one starting there never is
    assert len(pulse_warnings("experiments.p", duration, {})) == n


def test_periodic_and_sine_experiments_do_not_warn(tmp_path):
    _, scn = _load(tmp_path, "[experiments.rep]\nkind = 'pulse'\nduration = 1.0\n"
                             "pos_start = 0.1\npos_end = 0.2\nneg_start = 0.3\nneg_end = 0.4\n"
                             "period = 0.5\n[experiments.s]\nkind = 'sine'\nduration = 1.0\n")
    assert scn.warnings == ()


def test_nnbc_run_prints_the_warning_and_runs(tmp_path, capsys):
    p = tmp_path / "w.toml"
    p.write_text(HEAD + "[experiments.late]\nkind = 'pulse'\nduration = 0.2\n"
                        "pos_start = 0.05\npos_end = 0.1\nneg_start = 0.3\nneg_end = 0.35\n")
    out = tmp_path / "out"
    assert main(["run", str(p), "--quiet", "--no-long", "--out", str(out)]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert err == [f"nnbc run: warning: {p}: experiments.late.neg_start: the negative pulse "
                   "[0.3, 0.35) s starts at or after the end of the run (duration 0.2 s): it "
                   "never happens, its plateau metrics are '-'"]
    assert (out / "metrics.csv").is_file()


@pytest.mark.parametrize("kind, key, value", [
    ("sine", "frequency", 5000.0), ("sine", "frequency", 7000.0), ("sine", "frequency", -5000.0),
    ("triangle", "frequency", 5000.0), ("chirp", "f1", 6000.0), ("multisine", "f_max", 5e3)])
def test_frequency_at_or_above_nyquist_is_an_error(tmp_path, kind, key, value):
    p = tmp_path / "w.toml"
    p.write_text(HEAD + f"[experiments.x]\nkind = '{kind}'\nduration = 0.1\n{key} = {value}\n")
    with pytest.raises(ScenarioError) as info:
        nnbc.load_scenario(p)
    assert (info.value.source, info.value.key) == (str(p), f"experiments.x.{key}")
    nyq = 0.5 / nnbc.paper_model().ts
    assert f"Nyquist frequency {nyq:g} Hz" in str(info.value)


def test_frequency_just_below_nyquist_runs(tmp_path):
    nyq = 0.5 / nnbc.paper_model().ts
    _, scn = _load(tmp_path, f"[experiments.x]\nkind = 'sine'\nduration = 0.1\n"
                             f"frequency = {nyq * 0.999}\n")
    assert scn.warnings == ()


def test_nyquist_follows_the_sample_time():
    t = nnbc.time_grid(1.0, 0.01)  # Nyquist 50 Hz
    nnbc.make_reference(t, "sine", {"frequency": 49.0})
    with pytest.raises(nnbc.InputError) as info:
        nnbc.make_reference(t, "sine", {"frequency": 50.0})
    assert info.value.key == "reference.frequency" and "is at the Nyquist" in str(info.value)


def test_bad_sweep_metric_is_named(tmp_path):
    (tmp_path / "base.toml").write_text(HEAD + "[experiments.s]\nkind = 'step'\n"
                                               "duration = 0.05\n")
    p = tmp_path / "sweep.toml"
    p.write_text('base = "base.toml"\nmetrics = ["iae", "iaee"]\n'
                 '[parameters]\n"conditions.nominal.offset" = [0.0, 0.01]\n')
    with pytest.raises(ScenarioError) as info:
        sweep.load_spec(p)
    msg = str(info.value)
    assert (info.value.source, info.value.key) == (str(p), "metrics")
    assert "'iaee'" in msg and "did you mean 'iae'" in msg
    from nnbc.sim.metrics import METRIC_NAMES

    assert all(m in msg for m in METRIC_NAMES)
