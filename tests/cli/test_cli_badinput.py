"""Bad input through the CLI: exit status 2, one line on stderr naming the file, key or
sample, no traceback, and nothing written to the output folder."""

import sys
from pathlib import Path

import pytest

from nnbc.cli.main import main

ROOT = Path(__file__).resolve().parents[2]

GOOD_EXP = '[experiments.s]\nkind = "step"\nduration = 0.05\n'

CASES = {
    "empty": ("", "empty scenario file"),
    "blank": ("   \n\n", "empty scenario file"),
    "malformed": ("[plant\nts = 1e-4\n", "malformed TOML"),
    "binary": (b"\xff\xfe\x00", "not UTF-8"),
    "unknown-section": ("[plnt]\nts = 1e-4\n", "plnt: unknown section"),
    "unknown-key": ("[plant]\ntss = 1e-4\n", "plant.tss: unknown key"),
    "wrong-type": ('[plant]\nts = "fast"\n', "plant.ts: expected a number"),
    "bool-as-number": ("[simulation]\nseeds = true\n", "simulation.seeds: expected an integer"),
    "a-ge-b": ("[plant]\na = 0.8\nb = 0.7\n", "need a < b"),
    "a-eq-b": ("[plant]\na = 0.7\nb = 0.7\n", "need a < b"),
    "ts-zero": ("[plant]\nts = 0.0\n", "plant.ts: must be positive"),
    "ts-negative": ("[plant]\nts = -1e-4\n", "plant.ts: must be positive"),
    "nan-key": ("[plant]\nnoise_std = nan\n", "plant.noise_std: must be finite"),
    "inf-key": ("[conditions.c]\noffset = inf\n", "conditions.c.offset: must be finite"),
    "cond-unknown": ("[conditions.c]\ntemp = 20.0\n", "conditions.c.temp: unknown key"),
    "cond-type": ('[conditions.c]\nhysteresis = "on"\n',
                  "conditions.c.hysteresis: expected a number"),
    "cond-range": ("[conditions.c]\npressure = 3.0\n", "conditions.c.pressure"),
    "cond-missing": ("[conditions.c]\ndropout_ms = 5.0\n",
                     "conditions.c.dropout_ms: needs dropout_start"),
    "ref-out-of-range": ('[experiments.s]\nkind = "step"\namplitude = -2.5\nduration = 2.0\n',
                         "beyond the plant's valid range"),
    "ref-unknown-option": ('[experiments.s]\nkind = "sine"\nfreq = 1.0\n',
                           "experiments.s.freq: unknown option"),
    "unknown-compensator": ("[compensators.magic]\n", "compensators.magic: unknown compensator"),
}


def _run(args, capsys):
    code = main(args)
    err = capsys.readouterr().err
    return code, err


def _check_one_line(err, *needles):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_scenario(case, tmp_path, capsys):
    text, msg = CASES[case]
    path = tmp_path / f"{case}.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    out = tmp_path / "out"
    code, err = _run(["run", str(path), "--out", str(out), "--quiet"], capsys)
    assert code == 2
    _check_one_line(err, str(path), msg)
    assert not out.exists() or not any(out.iterdir())


CSV_CASES = {
    "nan": ("t,ref\n0,0\n0.01,nan\n0.02,0.1\n", ":3: non-finite value (sample 1)"),
    "inf": ("t,ref\n0,0\n0.01,0.1\n0.02,-inf\n", ":4: non-finite value (sample 2)"),
    "text": ("t,ref\n0,0\n0.01,abc\n", ":3: not a number"),
    "empty": ("", "empty file"),
    "header-only": ("t,ref\n", "need at least two data rows"),
    "no-column": ("time,value\n0,0\n1,1\n", "no column 't'"),
    "not-increasing": ("t,ref\n0,0\n0,1\n1,1\n", "time column must increase"),
    "out-of-range": ("t,ref\n0,0\n0.01,-2.0\n0.05,-2.0\n", "turns over at y = -1.90"),
}


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_bad_csv_reference(case, tmp_path, capsys):
    text, msg = CSV_CASES[case]
    csv = tmp_path / "ref.csv"
    csv.write_text(text)
    scn = tmp_path / "s.toml"
    scn.write_text('[experiments.flight]\nkind = "csv"\npath = "ref.csv"\nduration = 0.05\n')
    out = tmp_path / "out"
    code, err = _run(["run", str(scn), "--out", str(out), "--quiet"], capsys)
    assert code == 2
    _check_one_line(err, msg)
    assert "ref.csv" in err or "experiments.flight" in err
    assert not out.exists() or not any(out.iterdir())


def test_missing_scenario_file(tmp_path, capsys):
    code, err = _run(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    _check_one_line(err, "nope.toml", "cannot read scenario")


def test_robustness_bad_seeds(tmp_path, capsys):
    out = tmp_path / "o"
    code, err = _run(["robustness", "--seeds", "0", "--out", str(out), "--quiet"], capsys)
    assert code == 2
    _check_one_line(err, "--seeds")
    assert not out.exists()


def test_good_scenario_writes_outputs(tmp_path, capsys):
    scn = tmp_path / "s.toml"
    scn.write_text("[conditions.c]\nhysteresis = 0.03\nspike_time = 0.02\n"
                   "spike_amplitude = 0.1\n" + GOOD_EXP)
    out = tmp_path / "out"
    assert main(["run", str(scn), "--out", str(out), "--quiet"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"report.md", "metrics.csv", "metrics.json"} <= names
    assert not [n for n in names if n.startswith(".")]  # no temporary files left


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.toml")),
                         ids=lambda p: p.name)
def test_shipped_scenarios_load(path):
    from nnbc.scenario.spec import load

    scn = load(path)
    assert scn.conditions and scn.experiments


def test_atomic_write_leaves_no_partial_file(tmp_path, monkeypatch):
    from nnbc.fileio import atomic_write_text

    target = tmp_path / "x.md"
    atomic_write_text(target, "old")

    class Boom(Exception):
        pass

    def bad_write(self, *a, **k):
        raise Boom

    monkeypatch.setattr(Path, "write_text", bad_write)
    with pytest.raises(Boom):
        atomic_write_text(target, "new")
    monkeypatch.undo()
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.md"]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__]))
