"""One writer per output, --out checked before any work, single files never over a user's
file, free space, and every message naming its file or flag (docs/outputs.md)."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from nnbc import fileio as io
from nnbc.cli.main import main

SRC = str(Path(__file__).resolve().parents[2] / "src")


def _scenario(tmp_path, name="tiny", duration=0.05) -> Path:
    from conftest import TINY_SCENARIO

    p = tmp_path / f"{name}.toml"
    p.write_text(TINY_SCENARIO.replace("duration = 0.05", f"duration = {duration}"))
    return p


def _run(tmp_path, out, *extra):
    return main(["run", str(_scenario(tmp_path)), "--out", str(out), "--quiet",
                 "--workers", "1", *extra])


def _err_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


def _snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


# ------------------------------------------------------------------ locks
def test_second_writer_is_refused_naming_the_holder(tmp_path):
    """Two ``nnbc run`` into one --out at once: the second exits 2 with one line naming
    the first (its PID and command); the first finishes and its result stands."""
    out = tmp_path / "res"
    env = dict(os.environ, PYTHONPATH=SRC)
    # long enough to be running still when the second one has started
    long = _scenario(tmp_path, "long", duration=300.0)
    first = subprocess.Popen([sys.executable, "-m", "nnbc", "run", str(long), "--out", str(out),
                              "--quiet", "--workers", "1"], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    lock = io.lock_path(out)
    t_end = time.monotonic() + 120

    def held():  # the file exists before its flock is taken; the holder's PID after
        try:
            return bool(lock.read_text().strip())
        except OSError:
            return False

    while not held() and time.monotonic() < t_end:
        assert first.poll() is None, first.stderr.read()
        time.sleep(0.05)
    second = subprocess.run([sys.executable, "-m", "nnbc", "run", str(_scenario(tmp_path)),
                             "--out", str(out), "--quiet"], env=env, capture_output=True,
                            text=True, timeout=300)
    assert second.returncode == 2
    err = second.stderr.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in second.stderr, second.stderr
    assert "--out" in err[0] and f"PID {first.pid}" in err[0] and "long.toml" in err[0]
    out1, err1 = first.communicate(timeout=600)
    assert first.returncode == 0, err1
    assert "long" in json.loads((out / "manifest.json").read_text())["command"]
    assert not lock.exists()


def test_a_stale_lock_is_taken_over(tmp_path, capsys):
    """A lock file left by a process that is gone (its flock released by the kernel) is
    taken over, whatever PID it names."""
    out = tmp_path / "res"
    io.lock_path(out).write_text('{"pid": 999999999, "command": "nnbc run dead.toml"}\n')
    assert _run(tmp_path, out) == 0
    assert (out / "manifest.json").is_file()
    assert not io.lock_path(out).exists()


def test_lock_held_in_this_process_and_released(tmp_path):
    out = tmp_path / "res"
    io.claim(out, command="nnbc test")
    try:
        info = json.loads(io.lock_path(out).read_text())
        assert info["pid"] == os.getpid() and info["command"] == "nnbc test"
        # another process cannot take it
        code = ("import sys; from nnbc import fileio as io\n"
                f"io.claim({str(out)!r})\n")
        r = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=SRC),
                           capture_output=True, text=True, timeout=120)
        assert r.returncode != 0 and f"PID {os.getpid()}: nnbc test" in r.stderr
    finally:
        io.release_locks()
    assert not io.lock_path(out).exists()
    assert not out.exists()


# ------------------------------------------------------------------ --out checks
def test_empty_out_is_an_error(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for argv in (["run", str(_scenario(tmp_path)), "--out", ""],
                 ["reproduce", "--out", ""], ["design-lead", "--out", ""],
                 ["export-fmu", "plant", "--out", ""], ["heldout", "--out", ""]):
        assert main(argv) == 2, argv
        line = _err_line(capsys)
        assert "--out: empty path" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.toml"]


def test_symlinked_out_writes_into_its_target(tmp_path, capsys):
    target = tmp_path / "real"
    link = tmp_path / "link"
    link.symlink_to(target, target_is_directory=True)
    assert _run(tmp_path, link) == 0
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert (target / "manifest.json").is_file()
    (target / "metrics.csv").write_text("stale")
    assert _run(tmp_path, link) == 0  # again: replaced through the link, the link stays
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert (target / "metrics.csv").read_text() != "stale"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real", "tiny.toml"]


def test_symlink_to_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "f.txt"
    f.write_text("mine")
    link = tmp_path / "link"
    link.symlink_to(f)
    assert _run(tmp_path, link) == 2
    line = _err_line(capsys)
    assert "--out" in line and "not a folder" in line
    assert f.read_text() == "mine" and link.is_symlink()


def test_mount_point_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    """A mount point cannot be renamed aside: refused at once (the run would otherwise
    fail at the swap, after all its work).  ``os.path.ismount`` is the only thing
    replaced here: mounting needs privileges."""
    out = tmp_path / "mnt"
    out.mkdir()
    real = os.path.ismount
    monkeypatch.setattr(os.path, "ismount", lambda p: os.fspath(p) == str(out) or real(p))
    t0 = time.perf_counter()
    assert _run(tmp_path, out) == 2
    line = _err_line(capsys)
    assert "--out" in line and "mount point" in line and str(out / "results") in line
    assert time.perf_counter() - t0 < 30
    assert list(out.iterdir()) == []


def test_real_mount_point_if_any(capsys):
    """/proc, /sys or /dev/shm is a real mount point here: refused (as a mount point or
    as unwritable), never replaced."""
    for p in ("/dev/shm", "/proc", "/sys"):
        if os.path.ismount(p):
            break
    else:
        pytest.skip("no mount point to try")
    from nnbc.errors import InputError

    with pytest.raises(InputError, match="mount point|cannot write"):
        io.check_out_dir(p, lock=False)


def test_free_space_is_checked_before_any_work(tmp_path, capsys, monkeypatch):
    out = tmp_path / "res"
    monkeypatch.setattr(io, "disk_free", lambda path: 1e5)
    assert _run(tmp_path, out) == 2
    line = _err_line(capsys)
    assert "--out" in line and "MB needed" in line and "free" in line, line
    assert not out.exists() and not io.lock_path(out).exists()


def test_full_disk_names_the_path(tmp_path, capsys, monkeypatch):
    """ENOSPC while writing: one line naming --out and the folder, not ``[Errno 28]``;
    the previous result whole and no temporary left."""
    out = tmp_path / "res"
    assert _run(tmp_path, out) == 0
    before = _snapshot(out)
    capsys.readouterr()

    def full(event, path):
        if event == "write":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(io, "WRITE_HOOK", full)
    assert _run(tmp_path, out) == 2
    line = _err_line(capsys)
    assert line.startswith("nnbc run: error: --out: cannot write ") and "No space left" in line
    assert "Errno" not in line
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res", "tiny.toml"]


def test_full_disk_inside_a_figure_write(tmp_path):
    """An ENOSPC raised by the writer itself (no file name in the error)."""
    from nnbc.errors import InputError

    target = tmp_path / "x.bin"
    with pytest.raises(InputError, match=r"--out: cannot write .*x\.bin \(No space left"):
        with io.atomic_path(target, flag="--out"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ single files
def test_design_lead_never_overwrites_a_users_png(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    mine = out / "bode.png"
    mine.write_bytes(b"\x89PNG\r\n\x1a\n not nnbc's")
    assert main(["design-lead", "--out", str(out)]) == 2
    line = _err_line(capsys)
    assert "--out" in line and "not written by nnbc" in line and "--force" in line
    assert mine.read_bytes() == b"\x89PNG\r\n\x1a\n not nnbc's"
    assert main(["design-lead", "--out", str(out), "--force"]) == 0
    capsys.readouterr()
    assert io.written_by_nnbc(mine)
    # nnbc's own file is replaced without --force
    assert main(["design-lead", "--out", str(out), "--fc", "4"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["bode.png"]


def test_png_mark_read_independently(tmp_path, capsys):
    """The mark is a PNG tEXt chunk: read here with Pillow/matplotlib, not nnbc."""
    from matplotlib import image

    assert main(["design-lead", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    from PIL import Image

    with Image.open(tmp_path / "bode.png") as im:
        assert im.text.get("Software", "").startswith("nnbc ")
    assert image.imread(tmp_path / "bode.png").ndim == 3


def test_export_fmu_never_overwrites_a_users_file(tmp_path, capsys):
    mine = tmp_path / "plant.fmu"
    with zipfile.ZipFile(mine, "w") as zf:
        zf.writestr("modelDescription.xml", '<fmiModelDescription generationTool="OtherTool"/>')
    data = mine.read_bytes()
    argv = ["export-fmu", "plant", "--no-binary", "--out", str(mine)]
    assert main(argv) == 2
    line = _err_line(capsys)
    assert "--out" in line and "not written by nnbc" in line
    assert mine.read_bytes() == data
    assert main(argv + ["--force"]) == 0
    capsys.readouterr()
    assert io.written_by_nnbc(mine)
    assert main(argv) == 0  # nnbc's own FMU: replaced
    capsys.readouterr()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plant.fmu"]


def test_symlinked_single_file_is_written_through(tmp_path, capsys):
    real = tmp_path / "real.fmu"
    link = tmp_path / "link.fmu"
    link.symlink_to(real)
    assert main(["export-fmu", "plant", "--no-binary", "--out", str(link)]) == 0
    capsys.readouterr()
    assert link.is_symlink() and zipfile.is_zipfile(real)


# ------------------------------------------------------------------ messages
def test_missing_model_file_names_the_scenario_and_key(tmp_path, capsys):
    scn = tmp_path / "m.toml"
    scn.write_text('name = "m"\n[plant]\nmodel = "nope.toml"\n')
    assert main(["run", str(scn), "--out", str(tmp_path / "o")]) == 2
    line = _err_line(capsys)
    assert f"{scn}: plant.model: " in line and "nope.toml" in line
    assert not (tmp_path / "o").exists()


def test_toml_with_a_byte_order_mark_is_read(tmp_path, capsys):
    from conftest import TINY_SCENARIO

    scn = tmp_path / "bom.toml"
    scn.write_bytes(b"\xef\xbb\xbf" + TINY_SCENARIO.encode())
    assert main(["run", str(scn), "--out", str(tmp_path / "o"), "--quiet",
                 "--workers", "1"]) == 0
    from nnbc.model.plant import load_model, paper_model, save_model

    m = tmp_path / "model.toml"
    save_model(paper_model(), m)
    m.write_bytes(b"\xef\xbb\xbf" + m.read_bytes())
    assert load_model(m) == paper_model()


def test_port_in_use_names_the_flag(capsys):
    pytest.importorskip("bokeh")
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["explore", "--port", str(port), "--no-browser"]) == 2
    line = _err_line(capsys)
    assert f"--port: port {port}" in line and "in use" in line


def test_scheduler_timeout_names_the_flag(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    import nnbc.studies.sweep as sweep

    def no_scheduler(tasks, address):
        raise OSError(f"Timed out trying to connect to {address} after 20 s")
        yield  # pragma: no cover
    monkeypatch.setattr(sweep, "_iter_dask", no_scheduler)
    _scenario(tmp_path)
    spec = tmp_path / "sw.toml"
    spec.write_text('base = "tiny.toml"\n[parameters]\n"conditions.nominal.offset" = [0.0]\n')
    out = tmp_path / "o"
    assert main(["sweep", str(spec), "--scheduler", "tcp://127.0.0.1:1", "--quiet",
                 "--out", str(out)]) == 2
    line = _err_line(capsys)
    assert "--scheduler: cannot reach the Dask scheduler tcp://127.0.0.1:1" in line


def test_verify_c_report_never_overwrites_a_users_file(tmp_path, capsys):
    """``verify-c --report PATH`` outside the export folder: a file of the user's at PATH
    (or at its ``.json``) is refused before anything is compiled."""
    exp = tmp_path / "exp"
    assert main(["export-c", str(_scenario(tmp_path)), "--compensator", "constant-bias",
                 "--out", str(exp)]) == 0
    capsys.readouterr()
    notes = tmp_path / "notes.md"
    notes.write_text("# my notes\n")
    assert main(["verify-c", str(exp), "--report", str(notes), "--quiet"]) == 2
    line = _err_line(capsys)
    assert line.startswith("nnbc verify-c: error: --report: ") and "not written by nnbc" in line
    assert notes.read_text() == "# my notes\n"
    (tmp_path / "r.json").write_text('{"mine": 1}')
    assert main(["verify-c", str(exp), "--report", str(tmp_path / "r.md"), "--quiet"]) == 2
    assert "r.json exists and was not written by nnbc" in _err_line(capsys)
