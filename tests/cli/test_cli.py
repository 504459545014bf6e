"""The command line: reproduce writes its outputs; bad input exits 2 with one line."""

import json

import pytest

from nnbc.cli.main import main


def test_reproduce_writes_report(tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["reproduce", "--out", str(out), "--quiet", "--seeds", "2", "--no-long"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"report.md", "metrics.csv", "metrics.json", "nominal_pulse.png",
            "nominal_sine.png"} <= names
    assert not [n for n in names if n.startswith(".")], "temporary files left behind"
    recs = json.loads((out / "metrics.json").read_text())
    keys = {"scenario", "condition", "reference", "compensator", "seed", "diverged", "iae",
            "ise", "rms_error", "max_abs_error", "sse_mean", "rise_time", "overshoot_pct",
            "settling_time", "rms_command", "tv_command"}
    assert recs and all(keys <= set(r) for r in recs)
    assert {r["compensator"] for r in recs} >= {"constant-bias", "nn-paper", "oracle-inverse"}
    assert sorted({r["seed"] for r in recs if r["compensator"] == "nn-paper"}) == [0, 1]
    report = (out / "report.md").read_text()
    assert "![nominal pulse](nominal_pulse.png)" in report
    assert "constant-bias" in capsys.readouterr().out


def test_run_bad_scenario_exit_2_nothing_written(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("[plant]\nts = -1.0\n")
    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "plant.ts" in err and str(f) in err
    assert not out.exists()


def test_design_lead(tmp_path, capsys):
    assert main(["design-lead", "--fc", "5", "--pm", "60", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "phase margin     60 deg" in text
    assert (tmp_path / "bode.png").stat().st_size > 1000
    assert main(["design-lead", "--fc", "-1", "--out", str(tmp_path)]) == 2


def test_help_on_each_command(capsys):
    for cmd in (["--help"], ["reproduce", "--help"], ["run", "--help"],
                ["design-lead", "--help"]):
        with pytest.raises(SystemExit) as exc:
            main(cmd)
        assert exc.value.code == 0
