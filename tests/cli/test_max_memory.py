"""Every command that allocates by the size of its input refuses a job beyond
``--max-memory`` before it allocates (docs/outputs.md, "Size guard"): one line naming the
flag or the key that makes the job big, exit status 2, nothing written.  (``identify``'s
guard is tested with identification.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from nnbc.cli.main import main


def _scenario(tmp_path) -> Path:
    from conftest import TINY_SCENARIO

    p = tmp_path / "tiny.toml"
    p.write_text(TINY_SCENARIO)
    return p


def _argv(cmd, tmp_path, out):
    scn = str(_scenario(tmp_path))
    if cmd == "run":
        return ["run", scn, "--out", str(out), "--quiet"]
    if cmd == "reproduce":
        return ["reproduce", "--out", str(out), "--quiet"]
    if cmd == "robustness":
        return ["robustness", "--quick", "--quiet", "--out", str(out)]
    if cmd == "heldout":
        return ["heldout", "--quick", "--quiet", "--seeds", "1", "--out", str(out)]
    if cmd == "sweep":
        spec = tmp_path / "sw.toml"
        spec.write_text('base = "tiny.toml"\n[parameters]\n'
                        '"conditions.nominal.offset" = [0.0, 0.01]\n')
        return ["sweep", str(spec), "--quiet", "--out", str(out)]
    if cmd == "export-c":
        return ["export-c", scn, "--compensator", "constant-bias", "--out", str(out)]
    if cmd == "design-lead":
        return ["design-lead", "--out", str(out)]
    if cmd == "export-fmu":
        return ["export-fmu", "plant", "--no-binary", "--out", str(out) + ".fmu"]
    raise AssertionError(cmd)


COMMANDS = ["run", "reproduce", "robustness", "heldout", "sweep", "export-c", "design-lead",
            "export-fmu"]


@pytest.mark.parametrize("cmd", COMMANDS)
def test_tiny_max_memory_is_refused(cmd, tmp_path, capsys):
    out = tmp_path / "out"
    argv = _argv(cmd, tmp_path, out) + ["--max-memory", "1M"]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(argv) == 2, argv
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = err[0]
    assert line.startswith(f"nnbc {cmd}: error: ") and "Traceback" not in line
    assert "--max-memory 1 MB" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_verify_c_max_memory_names_long(tmp_path, capsys):
    """``verify-c``: the 60 s pulse train is its largest case (the flag that makes the
    job big is named); a longer ``--long`` is refused at the default limit too."""
    exp = tmp_path / "exp"
    assert main(_argv("export-c", tmp_path, exp)) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in exp.iterdir()}
    assert main(["verify-c", str(exp), "--max-memory", "300M", "--quiet"]) == 2
    line = capsys.readouterr().err.strip().splitlines()
    assert len(line) == 1 and line[0].startswith("nnbc verify-c: error: --long: "), line
    assert main(["verify-c", str(exp), "--long", "1e9", "--quiet"]) == 2
    line = capsys.readouterr().err.strip().splitlines()
    assert len(line) == 1 and "--long" in line[0] and "beyond --max-memory" in line[0], line
    assert {p.name: p.read_bytes() for p in exp.iterdir()} == before


def test_design_lead_model_order_is_guarded(tmp_path, capsys):
    """A model file of absurd order is refused before the design (n x n matrices)."""
    from nnbc.model.plant import paper_model, save_model

    m = paper_model()
    import dataclasses

    big = dataclasses.replace(m, den=(1.0,) + (0.0,) * 3000 + (1e-9,))
    path = tmp_path / "big.toml"
    save_model(big, path)
    assert main(["design-lead", "--model", str(path), "--out", str(tmp_path / "o"),
                 "--max-memory", "500M"]) == 2
    line = capsys.readouterr().err.strip().splitlines()
    assert len(line) == 1 and f"{path}: model.den: " in line[0], line
    assert not (tmp_path / "o").exists()


def test_heldout_many_seeds_refused_at_the_default_limit(tmp_path, capsys):
    """1000 seeds of the full suite hold ~1000 lanes per task: refused at once with the
    default limit (half the available memory of this machine), naming --seeds."""
    from nnbc.cli.heldout import estimate
    from nnbc.compensators import COMPENSATORS
    from nnbc.scenario import budget

    names = list(COMPENSATORS)
    one, two, many = (estimate(k, False, names, 1)["bytes"] for k in (1, 2, 1000))
    assert one < two < many
    assert many - one == pytest.approx(999 * (two - one), rel=0.05)  # linear in seeds
    if many <= budget.default_limit():
        pytest.skip("this machine could hold 1000 seeds")
    out = tmp_path / "h"
    assert main(["heldout", "--seeds", "1000", "--quiet", "--out", str(out)]) == 2
    line = capsys.readouterr().err.strip().splitlines()
    assert len(line) == 1 and line[0].startswith("nnbc heldout: error: --seeds: "), line
    assert not out.exists()
