"""Output transactions: an interrupt at any write point leaves the previous result whole,
no temporary behind and no traceback; a manifest lists the run's files; permissions follow
the umask; foreign folders are never replaced (docs/outputs.md)."""

import hashlib
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from nnbc import fileio as io
from nnbc.cli.main import main

SRC = str(Path(__file__).resolve().parents[2] / "src")

TINY = """name = "{name}"
[simulation]
seeds = 1
[conditions.nominal]
offset = {offset}
[experiments.s]
kind = "step"
duration = 0.05
[compensators.constant-bias]
[compensators.lead-integral]
"""


def _scenario(tmp_path, name="first", offset=0.0):
    p = tmp_path / f"{name}.toml"
    p.write_text(TINY.format(name=name, offset=offset))
    return p


def _snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _siblings(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.parent.iterdir() if p.name != folder.name
                  and p.name.startswith("."))


class Interrupt:
    """A WRITE_HOOK raising KeyboardInterrupt at the ``at``-th write point."""

    def __init__(self, at=None):
        self.at, self.n, self.events = at, 0, []

    def __call__(self, event, path):
        self.events.append((event, Path(path).name))
        self.n += 1
        if self.at is not None and self.n == self.at:
            raise KeyboardInterrupt


def test_interrupt_at_every_write_point_keeps_previous_result(tmp_path, monkeypatch, capsys):
    out = tmp_path / "res"
    first = _scenario(tmp_path, "first", 0.0)
    second = _scenario(tmp_path, "second", 0.02)
    assert main(["run", str(first), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    before = _snapshot(out)
    assert "manifest.json" in before
    counter = Interrupt()
    monkeypatch.setattr(io, "WRITE_HOOK", counter)
    assert main(["run", str(second), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    monkeypatch.setattr(io, "WRITE_HOOK", None)
    events = counter.events
    # figure, tables, report, manifest, the commit and the swap between the two renames
    assert ("commit", "res") in events and ("swap", "res") in events
    assert sum(e == "write" for e, _ in events) >= 5
    after = _snapshot(out)
    capsys.readouterr()
    assert main(["run", str(first), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    assert _snapshot(out) == before
    for at in range(1, len(events) + 1):
        monkeypatch.setattr(io, "WRITE_HOOK", Interrupt(at))
        code = main(["run", str(second), "--out", str(out), "--quiet", "--workers", "1"])
        monkeypatch.setattr(io, "WRITE_HOOK", None)
        err = capsys.readouterr().err
        assert code == 130, (at, events[at - 1])
        assert err.strip().splitlines() == [
            "nnbc run: interrupted (the output folder is unchanged)"], err
        assert _snapshot(out) == before, f"mixed result after interrupt at {events[at - 1]}"
        assert _siblings(out) == [], events[at - 1]
    # uninterrupted: the new result only (the first scenario's figure is gone)
    assert main(["run", str(second), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    assert set(_snapshot(out)) == set(after)
    assert "first" not in (out / "report.md").read_text()


def test_manifest_lists_every_file_with_its_hash(tmp_path):
    out = tmp_path / "res"
    assert main(["run", str(_scenario(tmp_path)), "--out", str(out), "--quiet",
                 "--workers", "1"]) == 0
    man = json.loads((out / "manifest.json").read_text())
    files = {p.name for p in out.iterdir()} - {"manifest.json"}
    assert set(man["files"]) == files
    for name, info in man["files"].items():
        data = (out / name).read_bytes()
        assert info["bytes"] == len(data)
        assert info["sha256"] == hashlib.sha256(data).hexdigest()
    assert man["command"].startswith("nnbc ")


def _broken_png(results, path, **kw):
    """A figure that cannot be written (what a full or failing disk does to savefig)."""
    raise OSError(5, "Input/output error", str(path))


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_deferred_figure_error_fails_the_command_and_keeps_the_folder(tmp_path,
                                                                        monkeypatch, capsys,
                                                                        workers):
    """The figures are drawn while the tables are written (left to finish on the pool):
    one that fails still ends the command (exit 2, one line naming the file) and nothing
    of the run is committed (the previous result byte for byte, no temporary)."""
    out = tmp_path / "res"
    assert main(["run", str(_scenario(tmp_path)), "--out", str(out), "--quiet",
                 "--workers", "1"]) == 0
    before = _snapshot(out)
    capsys.readouterr()
    from nnbc.report import plots

    monkeypatch.setattr(plots, "experiment_png", _broken_png)  # forked workers inherit it
    code = main(["run", str(_scenario(tmp_path, "second", 0.02)), "--out", str(out),
                 "--quiet", "--workers", workers])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert len(err) == 1 and "nominal_s.png" in err[0] and "Input/output error" in err[0], err
    assert _snapshot(out) == before
    assert _siblings(out) == []


def test_command_output_follows_the_umask(tmp_path):
    out = tmp_path / "res"
    old = os.umask(0o022)
    try:
        assert main(["run", str(_scenario(tmp_path)), "--out", str(out), "--quiet",
                     "--workers", "1"]) == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o755
    for p in out.iterdir():
        assert stat.S_IMODE(p.stat().st_mode) == 0o644, p.name


@pytest.mark.parametrize("mask, fmode, dmode", [(0o022, 0o644, 0o755), (0o002, 0o664, 0o775),
                                                 (0o077, 0o600, 0o700)])
def test_files_follow_the_umask(tmp_path, mask, fmode, dmode):
    old = os.umask(mask)
    try:
        with io.OutputTransaction(tmp_path / "res", "test") as tx:
            io.atomic_write_text(tx.path / "a.txt", "x")
            io.atomic_write_bytes(tx.path / "sub" / "b.bin", b"y")
        io.atomic_write_text(tmp_path / "single.txt", "x")
    finally:
        os.umask(old)
    res = tmp_path / "res"
    assert stat.S_IMODE(res.stat().st_mode) == dmode
    assert stat.S_IMODE((res / "sub").stat().st_mode) == dmode
    for p in (res / "a.txt", res / "sub" / "b.bin", res / "manifest.json",
              tmp_path / "single.txt"):
        assert stat.S_IMODE(p.stat().st_mode) == fmode, p


def test_foreign_folder_and_file_are_refused(tmp_path, capsys):
    scn = _scenario(tmp_path)
    mine = tmp_path / "notes"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    assert main(["run", str(scn), "--out", str(mine), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--out" in err and "not an nnbc output" in err
    assert [p.name for p in mine.iterdir()] == ["thesis.tex"]
    f = tmp_path / "afile"
    f.write_text("x")
    assert main(["run", str(scn), "--out", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not a folder" in err and "--out" in err
    assert f.read_text() == "x"


def test_nested_outputs_and_foreign_files_survive_a_rerun(tmp_path):
    """``nnbc run`` writes nnbc-results/<name> inside ``reproduce``'s nnbc-results: a
    rerun of the outer command keeps the inner result (and a file put there by hand)."""
    outer = tmp_path / "nnbc-results"
    scn = _scenario(tmp_path)
    assert main(["run", str(scn), "--out", str(outer), "--quiet", "--workers", "1"]) == 0
    inner = outer / "first"
    assert main(["run", str(scn), "--out", str(inner), "--quiet", "--workers", "1"]) == 0
    (outer / "notes.txt").write_text("mine")
    inner_before = _snapshot(inner)
    assert main(["run", str(_scenario(tmp_path, "second", 0.01)), "--out", str(outer),
                 "--quiet", "--workers", "1"]) == 0
    assert _snapshot(inner) == inner_before
    assert (outer / "notes.txt").read_text() == "mine"
    assert "second" in (outer / "report.md").read_text()
    assert _siblings(outer) == []
    # a folder holding only nnbc outputs is not foreign
    shutil_outer = tmp_path / "only-inner"
    (shutil_outer / "x").mkdir(parents=True)
    (shutil_outer / "x" / "manifest.json").write_text("{}")
    io.check_out_dir(shutil_outer)


def test_stray_temporaries_are_cleaned_and_a_half_swap_undone(tmp_path):
    out = tmp_path / "res"
    scn = _scenario(tmp_path)
    assert main(["run", str(scn), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    before = _snapshot(out)
    # a killed run (pid that cannot exist) left its temporary folder
    dead = tmp_path / ".res.nnbc-tmp.999999999.abc"
    dead.mkdir()
    (dead / "half.png").write_bytes(b"")
    # and a swap killed between its two renames: the old folder moved aside, no new one
    os.rename(out, tmp_path / ".res.nnbc-old.999999999")
    io.recover(out)
    assert _snapshot(out) == before
    assert _siblings(out) == []


HOOKED = """
import sys, time
import nnbc.fileio as io

def hook(event, path):
    sys.stderr.write(f"HOOK {event}\\n")
    sys.stderr.flush()
    time.sleep(0.25)

io.WRITE_HOOK = hook
from nnbc.cli.main import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
@pytest.mark.parametrize("workers", ["1", "2"])
def test_sigint_to_the_process_group_during_the_write_phase(tmp_path, workers):
    """A real Ctrl-C (SIGINT to the whole process group, workers included) at several
    write points: exit 130, one line, no traceback, the previous result whole."""
    env = dict(os.environ, PYTHONPATH=SRC)
    script = tmp_path / "hooked.py"
    script.write_text(HOOKED)
    out = tmp_path / "res"
    first, second = _scenario(tmp_path, "first"), _scenario(tmp_path, "second", 0.02)
    assert main(["run", str(first), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    before = _snapshot(out)
    for k in (1, 3, 5):
        proc = subprocess.Popen([sys.executable, str(script), "run", str(second), "--out",
                                 str(out), "--quiet", "--workers", workers],
                                stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                                env=env, start_new_session=True)
        lines = []
        for line in proc.stderr:
            lines.append(line)
            if sum(x.startswith("HOOK") for x in lines) == k:
                time.sleep(0.1)
                os.killpg(proc.pid, signal.SIGINT)
                break
        rest = proc.stderr.read()
        code = proc.wait(timeout=60)
        err = [x for x in lines + rest.splitlines(True) if not x.startswith("HOOK")]
        assert code == 130, (k, "".join(lines) + rest)
        assert "Traceback" not in "".join(err), "".join(err)
        assert [x.strip() for x in err if x.strip()] == [
            "nnbc run: interrupted (the output folder is unchanged)"]
        assert _snapshot(out) == before
        assert _siblings(out) == []


# ------------------------------------------- the other commands writing an output folder
def _every_write_point(monkeypatch, capsys, command, first, second, out, min_writes):
    """``first`` then ``second`` (argv of ``nnbc``, both writing ``out``): an interrupt at
    each write point of ``second`` in turn (1st, 2nd, ... until a run passes them all)
    leaves ``first``'s folder byte for byte, no temporary and one line; the run that is
    not interrupted replaces it."""
    assert main(first) == 0
    before = _snapshot(out)
    assert "manifest.json" in before
    capsys.readouterr()
    at = 0
    while True:
        at += 1
        hook = Interrupt(at)
        monkeypatch.setattr(io, "WRITE_HOOK", hook)
        code = main(second)
        monkeypatch.setattr(io, "WRITE_HOOK", None)
        err = capsys.readouterr().err
        if hook.n < at:  # every write point passed: the new result is in
            assert code == 0, err
            break
        assert code == 130, (at, hook.events[-1])
        assert err.strip().splitlines() == [
            f"nnbc {command}: interrupted (the output folder is unchanged)"], err
        assert _snapshot(out) == before, f"mixed result after interrupt at {hook.events[-1]}"
        assert _siblings(out) == [], hook.events[-1]
    events = hook.events
    assert ("commit", out.name) in events and ("swap", out.name) in events
    assert sum(e == "write" for e, _ in events) >= min_writes, events
    assert at == len(events) + 1
    after = _snapshot(out)
    assert after != before and set(after) >= set(before) - {"manifest.json"}
    assert _siblings(out) == []


def _oe_csv(path, n=1500, seed=0):
    import numpy as np
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    u = np.repeat(rng.uniform(-1, 1, n // 20 + 1), 20)[:n]
    y = lfilter([0.0, 0.2], [1.0, -1.5, 0.7], u) + 0.01 * rng.standard_normal(n)
    path.write_text("u,y\n" + "".join(f"{a!r},{b!r}\n" for a, b in zip(u.tolist(), y.tolist(),
                                                                       strict=True)))
    return path


def test_identify_interrupt_at_every_write_point(tmp_path, monkeypatch, capsys):
    out = tmp_path / "ident"
    data = str(_oe_csv(tmp_path / "d.csv"))
    base = ["identify", data, "--input", "u", "--output", "y", "--ts", "0.01", "--input-nl",
            "none", "--output-nl", "none", "--orders", "2", "2", "1", "--quiet", "--out",
            str(out)]
    _every_write_point(monkeypatch, capsys, "identify", base + ["--starts", "1"],
                       base + ["--starts", "2"], out, min_writes=6)
    man = json.loads((out / "manifest.json").read_text())
    assert sorted(man["files"]) == ["fit.png", "identify.json", "model.toml",
                                    "simulated.csv", "summary.md"]


@pytest.fixture(scope="module")
def heldout_data():
    """One quick run of the held-out suite (constant-bias, one seed: ~8 s)."""
    from nnbc.studies.heldout import run_suite

    return run_suite(seeds=1, workers=1, quick=True, quiet=True,
                     compensators=["constant-bias"])


def test_heldout_interrupt_at_every_write_point(tmp_path, monkeypatch, capsys, heldout_data):
    """The suite's result is computed once; every ``nnbc heldout`` here writes it (the
    tables, figures, report and manifest are what is tested)."""
    import nnbc.studies.heldout as study

    monkeypatch.setattr(study, "run_suite", lambda **kw: heldout_data)
    out = tmp_path / "held"
    base = ["heldout", "--quick", "--quiet", "--workers", "1", "--out", str(out)]
    _every_write_point(monkeypatch, capsys, "heldout", base + ["--seeds", "1"],
                       base + ["--seeds", "2"], out, min_writes=8)
    man = json.loads((out / "manifest.json").read_text())
    assert {"heldout.md", "targets.json", "errors.png"} <= set(man["files"])
    assert man["command"].startswith("nnbc ")


def test_heldout_refuses_a_foreign_folder_before_running(tmp_path, monkeypatch, capsys):
    import nnbc.studies.heldout as study

    def boom(**kw):
        raise AssertionError("the suite ran")

    monkeypatch.setattr(study, "run_suite", boom)
    mine = tmp_path / "notes"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    assert main(["heldout", "--quiet", "--out", str(mine)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--out" in err and "not an nnbc output" in err
    assert _snapshot(mine) == {"thesis.tex": b"precious"}


def test_export_c_interrupt_at_every_write_point(tmp_path, monkeypatch, capsys):
    out = tmp_path / "exp"
    base = ["export-c", "paper", "--out", str(out)]
    _every_write_point(monkeypatch, capsys, "export-c", base + ["--compensator", "constant-bias"],
                       base + ["--compensator", "lead-integral"], out, min_writes=5)
    man = json.loads((out / "manifest.json").read_text())
    assert sorted(man["files"]) == ["README.md", "nnbc_ctrl.c", "nnbc_ctrl.h",
                                    "nnbc_export.json"]


def test_export_c_bad_input_and_foreign_folder_leave_the_folder(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["export-c", "paper", "--compensator", "constant-bias", "--out", str(out)]) == 0
    before = _snapshot(out)
    for args in (["paper", "--compensator", "oracle-inverse"],
                 ["missing.toml", "--compensator", "constant-bias"],
                 ["paper", "--compensator", "constant-bias", "--real", "float", "--seed", "-1"]):
        capsys.readouterr()
        assert main(["export-c", *args, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "Traceback" not in err, err
        assert _snapshot(out) == before and _siblings(out) == []
    mine = tmp_path / "project"
    mine.mkdir()
    (mine / "main.c").write_text("int main(void) { return 0; }\n")
    assert main(["export-c", "paper", "--compensator", "constant-bias", "--out", str(mine)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--out" in err and "not an nnbc output" in err
    assert _snapshot(mine) == {"main.c": b"int main(void) { return 0; }\n"}


needs_cc = pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None,
                              reason="needs a C compiler: apt-get install gcc")
VERIFY = ["--long", "0", "--condition", "nominal", "--quiet"]


@needs_cc
def test_verify_c_report_is_one_transaction_of_the_export_folder(tmp_path, monkeypatch,
                                                                  capsys):
    """verify-c writes verification.md/.json into the export folder: an interrupt at each
    write point leaves sources and report as they were; the export's files are carried,
    listed in the new manifest with the report."""
    d = tmp_path / "exp"
    assert main(["export-c", "paper", "--compensator", "constant-bias", "--out", str(d)]) == 0
    sources = {k: v for k, v in _snapshot(d).items() if k != "manifest.json"}
    _every_write_point(monkeypatch, capsys, "verify-c", ["verify-c", str(d), *VERIFY],
                       ["verify-c", str(d), "--long", "0.5", *VERIFY[2:]], d, min_writes=3)
    after = _snapshot(d)
    assert {k: after[k] for k in sources} == sources
    man = json.loads(after["manifest.json"])
    assert sorted(man["files"]) == sorted([*sources, "verification.json", "verification.md"])
    assert "pulse-train-0.5s" in (d / "verification.md").read_text()


@needs_cc
def test_verify_c_keeps_hand_files_and_a_reexport_drops_the_stale_report(tmp_path, capsys):
    d = tmp_path / "exp"
    assert main(["export-c", "paper", "--compensator", "constant-bias", "--out", str(d)]) == 0
    (d / "main.c").write_text("/* mine */\n")
    assert main(["verify-c", str(d), *VERIFY]) == 0
    man = json.loads((d / "manifest.json").read_text())
    assert "main.c" not in man["files"] and "verification.md" in man["files"]
    # a new export replaces the folder's nnbc files: the report of the old C goes, main.c stays
    assert main(["export-c", "paper", "--compensator", "lead-integral", "--out", str(d)]) == 0
    assert sorted(p.name for p in d.iterdir()) == ["README.md", "main.c", "manifest.json",
                                                   "nnbc_ctrl.c", "nnbc_ctrl.h",
                                                   "nnbc_export.json"]
    assert (d / "main.c").read_text() == "/* mine */\n"
    # an export written without a manifest (an older nnbc) is verified and gets one
    (d / "manifest.json").unlink()
    assert main(["verify-c", str(d), *VERIFY]) == 0
    man = json.loads((d / "manifest.json").read_text())
    assert {"nnbc_ctrl.c", "main.c", "verification.md"} <= set(man["files"])
    # a report elsewhere is two plain files; the export folder is not touched
    before = _snapshot(d)
    rep = tmp_path / "reports" / "v.md"
    assert main(["verify-c", str(d), *VERIFY, "--report", str(rep)]) == 0
    assert rep.is_file() and rep.with_suffix(".json").is_file()
    assert _snapshot(d) == before
    capsys.readouterr()
