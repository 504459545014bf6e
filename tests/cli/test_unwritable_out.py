"""An --out that cannot be written: one line naming --out and the folder asked for (not a
temporary beside it), exit status 2, nothing left behind, and nothing printed before."""

from __future__ import annotations

import errno
import os
import sys
from pathlib import Path

import pytest

from nnbc import fileio as io
from nnbc.cli.main import main
from nnbc.errors import InputError, NnbcError


def _scenario(tmp_path):
    from conftest import TINY_SCENARIO

    p = tmp_path / "tiny.toml"
    p.write_text(TINY_SCENARIO)
    return p


def _oe_csv(path, n=600):
    import numpy as np
    from scipy.signal import lfilter

    rng = np.random.default_rng(0)
    u = np.repeat(rng.uniform(-1, 1, n // 20 + 1), 20)[:n]
    y = lfilter([0.0, 0.2], [1.0, -1.5, 0.7], u) + 0.01 * rng.standard_normal(n)
    rows = zip(u.tolist(), y.tolist(), strict=True)
    path.write_text("u,y\n" + "".join(f"{a!r},{b!r}\n" for a, b in rows))
    return path


def _argv(cmd, tmp_path, out):
    if cmd == "run":
        return ["run", str(_scenario(tmp_path)), "--quiet", "--out", str(out)]
    if cmd == "design-lead":
        return ["design-lead", "--out", str(out)]
    if cmd == "export-c":
        return ["export-c", str(_scenario(tmp_path)), "--compensator", "constant-bias",
                "--out", str(out)]
    if cmd == "export-fmu":
        return ["export-fmu", "plant", "--no-binary", "--out", str(out)]
    if cmd == "identify":
        return ["identify", str(_oe_csv(tmp_path / "d.csv")), "--input", "u", "--output", "y",
                "--ts", "0.01", "--input-nl", "none", "--output-nl", "none", "--orders", "2",
                "2", "1", "--starts", "1", "--quiet", "--out", str(out)]
    if cmd == "sweep":
        _scenario(tmp_path)
        spec = tmp_path / "sweep.toml"
        spec.write_text('base = "tiny.toml"\n[parameters]\n'
                        '"conditions.nominal.offset" = [0.0, 0.01]\n')
        return ["sweep", str(spec), "--quiet", "--out", str(out)]
    if cmd == "robustness":
        return ["robustness", "--quick", "--quiet", "--out", str(out)]
    raise AssertionError(cmd)


def _os_reason(path: Path, folder: bool) -> str:
    """What the OS itself says when asked to create ``path`` (independent of nnbc)."""
    try:
        if folder:
            os.mkdir(path)
        else:
            os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except OSError as exc:
        return exc.strerror
    raise AssertionError(f"{path} is writable here")


COMMANDS = ["run", "design-lead", "export-c", "export-fmu", "identify", "sweep", "robustness"]


@pytest.mark.parametrize("cmd", COMMANDS)
def test_out_under_proc_is_one_line_naming_out(cmd, tmp_path, capsys):
    if not Path("/proc/self").exists():
        pytest.skip("needs a Linux /proc (a place no one can create files in)")
    name = "nnbc-test.fmu" if cmd == "export-fmu" else "nnbc-test-out"
    out = Path("/proc") / name
    rc = main(_argv(cmd, tmp_path, out))
    captured = capsys.readouterr()
    # design-lead writes bode.png inside --out: the folder cannot be made
    target = out / "bode.png" if cmd == "design-lead" else out
    why = _os_reason(out, folder=cmd != "export-fmu")
    assert rc == 2
    assert captured.err == f"nnbc {cmd}: error: --out: cannot write {target} ({why})\n"
    assert ".nnbc-tmp" not in captured.err and "Errno" not in captured.err
    if cmd == "design-lead":  # no design printed before the failure
        assert captured.out == ""
    assert not out.exists()


def _read_only(monkeypatch, folder: Path):
    """Make ``folder`` refuse new entries, as a read-only folder does (for root too)."""
    real_mkdir, real_open = os.mkdir, os.open

    def mkdir(path, *a, **k):
        if Path(path).parent == folder:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        return real_mkdir(path, *a, **k)

    def open_(path, flags, *a, **k):
        if flags & os.O_CREAT and Path(path).parent == folder:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        return real_open(path, flags, *a, **k)

    monkeypatch.setattr(os, "mkdir", mkdir)
    monkeypatch.setattr(os, "open", open_)


@pytest.mark.parametrize("cmd", COMMANDS)
@pytest.mark.parametrize("nested", [False, True])
def test_read_only_folder(cmd, nested, tmp_path, monkeypatch, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    argv_dir = tmp_path / "inputs"
    argv_dir.mkdir()
    leaf = "res.fmu" if cmd == "export-fmu" else "res"
    out = ro / "a" / leaf if nested else ro / leaf
    argv = _argv(cmd, argv_dir, out)
    _read_only(monkeypatch, ro)
    rc = main(argv)
    captured = capsys.readouterr()
    target = out / "bode.png" if cmd == "design-lead" else out
    assert rc == 2
    assert captured.err == (f"nnbc {cmd}: error: --out: cannot write {target} "
                            f"({os.strerror(errno.EACCES)})\n")
    assert list(ro.iterdir()) == []
    if cmd == "design-lead":
        assert captured.out == ""


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root writes into a chmod 0555 folder anyway: run as a normal "
                           "user to exercise it (the monkeypatched read-only tests above "
                           "cover the same path as root)")
def test_chmod_read_only_folder(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    scn = _scenario(tmp_path)
    ro.chmod(0o555)
    try:
        rc = main(["run", str(scn), "--quiet", "--out", str(ro / "res")])
    finally:
        ro.chmod(0o755)
    assert rc == 2
    assert capsys.readouterr().err == (f"nnbc run: error: --out: cannot write {ro / 'res'} "
                                       f"({os.strerror(errno.EACCES)})\n")
    assert list(ro.iterdir()) == []


def test_failed_swap_keeps_the_previous_result_and_leaves_nothing(tmp_path, monkeypatch,
                                                                    capsys):
    out = tmp_path / "res"
    scn = _scenario(tmp_path)
    assert main(["run", str(scn), "--quiet", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real_rename = os.rename

    def rename(src, dst):  # the new folder cannot be moved in (putting the old back can)
        if Path(dst) == out and ".nnbc-tmp" in Path(src).name:
            raise OSError(errno.EXDEV, os.strerror(errno.EXDEV), str(src))
        return real_rename(src, dst)

    monkeypatch.setattr(os, "rename", rename)
    capsys.readouterr()
    rc = main(["run", str(scn), "--quiet", "--out", str(out)])
    assert rc == 2
    assert capsys.readouterr().err == (f"nnbc run: error: --out: cannot write {out} "
                                       f"({os.strerror(errno.EXDEV)})\n")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res", "tiny.toml"]


def test_failed_swap_removes_the_folders_it_made(tmp_path, monkeypatch, capsys):
    out = tmp_path / "new1" / "new2" / "res"
    real_rename = os.rename

    def rename(src, dst):
        if Path(dst) == out:
            raise PermissionError(errno.EPERM, os.strerror(errno.EPERM), str(src))
        return real_rename(src, dst)

    monkeypatch.setattr(os, "rename", rename)
    rc = main(["run", str(_scenario(tmp_path)), "--quiet", "--out", str(out)])
    assert rc == 2
    assert "--out: cannot write" in capsys.readouterr().err
    assert not (tmp_path / "new1").exists()


def test_atomic_path_names_the_target_and_the_flag(tmp_path, monkeypatch):
    target = tmp_path / "made" / "f.txt"
    real_replace = os.replace

    def replace(src, dst):
        if Path(dst) == target:
            raise PermissionError(errno.EPERM, os.strerror(errno.EPERM), str(src))
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(InputError) as exc:
        io.atomic_write_text(target, "x")  # no flag: the message names the file only
    assert str(exc.value) == f"cannot write {target} ({os.strerror(errno.EPERM)})"
    with pytest.raises(NnbcError) as exc:
        with io.atomic_path(target, flag="--plot") as tmp:
            tmp.write_text("x")
    assert (exc.value.source, exc.value.key) == ("--plot", None)
    assert not (tmp_path / "made").exists()  # neither the temporary nor its folder is left


def test_atomic_path_body_errors_about_other_files_pass_through(tmp_path):
    with pytest.raises(FileNotFoundError):
        with io.atomic_path(tmp_path / "f.txt", flag="--out"):
            open(tmp_path / "missing-input.txt").close()
    assert list(tmp_path.iterdir()) == []


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
