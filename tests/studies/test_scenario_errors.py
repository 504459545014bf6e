"""A bad scenario file is a ScenarioError (an nnbc.NnbcError) whose ``source`` is the file
and whose ``key`` is the dotted key of the offending entry (README "Python API")."""

from __future__ import annotations

import pytest

import nnbc
from nnbc.scenario.spec import ScenarioError

BASE = """
[simulation]
seeds = 1
[conditions.nominal]
offset = 0.0
[experiments.pulse]
kind = "pulse"
duration = 2.0
pos_start = 0.5
pos_end = 1.0
neg_start = 1.2
neg_end = 1.8
[compensators.constant-bias]
"""

#: (what is appended to / replaced in BASE, the key the error must name)
CASES = [
    ("bogus = 1\n", "bogus"),
    ("name = ''\n", "name"),
    ("[simulation]\nseeds = 0\n", "simulation.seeds"),
    ("[plant]\nts = -1.0\n", "plant.ts"),
    # the paper's G(z) is identified at 1e-4 s: at 2e-4 s it would be another plant
    ("[plant]\nts = 2e-4\n", "plant.ts"),
    ("[plant]\nnoise_std = -0.1\n", "plant.noise_std"),
    ("[plant]\na = 0.2\nb = 0.1\n", "plant.a"),
    ("[plant]\nmodel = 'missing-model.toml'\n", "plant.model"),  # the scenario names it
    ("[controller]\nfc = -5.0\n", "controller.fc"),
    ("[controller]\nK = 1.0\n", "controller.fp"),  # the first missing, sorted
    ("[conditions.hot]\ntemperature = 900.0\n", "conditions.hot.temperature"),
    ("[conditions.hot]\nspike_amplitude = 0.1\n", "conditions.hot.spike_amplitude"),
    ("[conditions.hot]\nwidth_scale = 'x'\n", "conditions.hot.width_scale"),
    ("[experiments.s]\nkind = 'sinus'\n", "experiments.s.kind"),
    ("[experiments.s]\nkind = 'sine'\nfrequency = 'fast'\n", "experiments.s.frequency"),
    ("[experiments.s]\nkind = 'sine'\nwobble = 1.0\n", "experiments.s.wobble"),
    ("[experiments.s]\nkind = 'pulse'\npos_start = 2.0\npos_end = 1.0\n",
     "experiments.s.pos_end"),
    ("[experiments.s]\nkind = 'pulse'\nneg_start = 7.0\nneg_end = 6.0\n",
     "experiments.s.neg_end"),
    ("[experiments.s]\nkind = 'pulse'\nduration = -1.0\n", "experiments.s.duration"),
    ("[compensators.nn-zon]\n", "compensators.nn-zon"),
    ("[compensators.nn-zone]\ngamma = -1.0\n", "compensators.nn-zone.gamma"),
    ("[compensators.nn-tracking]\nbogus = 1\n", "compensators.nn-tracking.bogus"),
]


@pytest.mark.parametrize("extra, key", CASES, ids=[c[1] for c in CASES])
def test_bad_scenario_names_file_and_key(tmp_path, extra, key):
    path = tmp_path / "bad.toml"
    # a top-level key must come before the tables
    text = extra + BASE if not extra.startswith("[") else BASE + extra
    if extra.startswith("[simulation]"):
        text = BASE.replace("[simulation]\nseeds = 1\n", extra)
    path.write_text(text)
    with pytest.raises(nnbc.NnbcError) as info:
        nnbc.load_scenario(path)
    err = info.value
    assert isinstance(err, ScenarioError) and isinstance(err, ValueError)
    assert err.source == str(path)
    assert err.key == key
    assert str(err).startswith(f"{path}: {key}: ")
    assert "\n" not in str(err)


def test_unreadable_and_malformed_files_name_the_file(tmp_path):
    missing = tmp_path / "missing.toml"
    with pytest.raises(nnbc.NnbcError) as info:
        nnbc.load_scenario(missing)
    assert (info.value.source, info.value.key) == (str(missing), None)
    assert str(info.value).startswith(f"{missing}: cannot read")  # no doubled file name
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant\n")
    with pytest.raises(nnbc.NnbcError) as info:
        nnbc.load_scenario(bad)
    assert (info.value.source, info.value.key) == (str(bad), None)
    assert str(info.value).count(str(bad)) == 1


def test_every_nnbc_error_has_source_and_key():
    from nnbc.errors import NnbcError

    e = NnbcError("plain")
    assert (e.source, e.key, str(e)) == (None, None, "plain")
