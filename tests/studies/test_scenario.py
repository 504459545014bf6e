"""Scenario files: the shipped paper.toml equals the built-in defaults; bad input names the
file and the key."""

import dataclasses
from pathlib import Path

import pytest

from nnbc.scenario import spec as S

ROOT = Path(__file__).resolve().parents[2]


def test_paper_toml_equals_defaults():
    shipped = S.load(ROOT / "scenarios" / "paper.toml")
    builtin = S.default()
    assert shipped.source != builtin.source
    assert dataclasses.replace(shipped, source=builtin.source) == builtin
    assert shipped.doc == builtin.doc


def test_every_shipped_scenario_loads():
    files = sorted((ROOT / "scenarios").glob("*.toml"))
    assert files
    for f in files:
        S.load(f)


BAD = [
    ("[plant]\na = 0.8\nb = 0.7\n", "plant.a: need a < b"),
    ("[plant]\nts = 0.0\n", "plant.ts"),
    ("[plant]\nts = -1e-4\n", "plant.ts"),
    ("[plant]\nbogus = 1\n", "plant.bogus: unknown key"),
    ("[plant]\nnoise_std = \"x\"\n", "plant.noise_std: expected a number"),
    ("[plant]\nnoise_std = nan\n", "plant.noise_std: must be finite"),
    ("[simulation]\nseeds = 1.5\n", "simulation.seeds: expected an integer"),
    ("[controller]\nfc = 5000.0\n", "controller.fc"),
    ("[controller]\nK = 3.0\n", "controller.f"),
    ("[controller]\nK = 200.0\nfz = 4.0\nfp = 6.0\n", "controller: the linearised closed loop"),
    ("[conditions.x]\nofset = 0.1\n", "conditions.x.ofset: unknown key"),
    ("[experiments.p]\nkind = \"pulse\"\namplitude = 2.5\n", "beyond the plant's valid range"),
    ("[experiments.p]\nkind = \"square\"\n", "experiments.p.kind"),
    ("[experiments.p]\nkind = \"sine\"\nfrequncy = 1.0\n", "experiments.p.frequncy"),
    ("[compensators.magic]\n", "compensators.magic: unknown compensator 'magic'"),
    ("[compensators.constant-bias]\nbias = \"x\"\n", "compensators.constant-bias.bias"),
    ("[compensators.constant-bias]\ngain = 1.0\n", "compensators.constant-bias.gain"),
    ("bogus = 1\n", "bogus: unknown section"),
    ("[plant\n", "malformed TOML"),
    ("", "empty scenario file"),
]


@pytest.mark.parametrize("text,match", BAD)
def test_bad_scenarios(tmp_path, text, match):
    f = tmp_path / "s.toml"
    f.write_text(text)
    with pytest.raises(S.ScenarioError) as exc:
        S.load(f)
    msg = str(exc.value)
    assert str(f) in msg and match in msg and "\n" not in msg


def test_missing_file(tmp_path):
    with pytest.raises(S.ScenarioError, match="cannot read"):
        S.load(tmp_path / "nope.toml")


def test_model_file_as_plant(tmp_path):
    from nnbc.model.plant import paper_model, save_model

    save_model(paper_model().with_edges(0.6, 0.7), tmp_path / "m.toml")
    f = tmp_path / "s.toml"
    f.write_text('[plant]\nmodel = "m.toml"\n')
    scn = S.load(f)
    assert scn.plant.edges == (0.6, 0.7)
    f.write_text('[plant]\nmodel = "m.toml"\na = 0.5\n')
    with pytest.raises(S.ScenarioError, match="plant.a: not allowed with a model file"):
        S.load(f)
