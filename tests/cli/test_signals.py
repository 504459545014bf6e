"""Signals (docs/outputs.md, "Signals and worker processes"): SIGINT, SIGTERM and SIGHUP
stop a command alike (one line, exit status 128 + n, no temporary folder, the previous
result whole); worker processes end with their parent however it ends; no traceback at
any moment a signal can arrive.

The checks are independent of nnbc's own bookkeeping: the processes are found in /proc
by their command line (each test's output path is unique), the previous result is
compared byte for byte, and the signal handlers' installation is read from the kernel's
``SigCgt`` mask of the process.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SRC = str(Path(__file__).resolve().parents[2] / "src")

pytestmark = pytest.mark.skipif(not Path("/proc/self/status").exists(),
                                reason="needs Linux /proc (process status and command lines)")

SCENARIO = """name = "sig"
[simulation]
seeds = 1
[conditions.nominal]
offset = {offset}
[experiments.s]
kind = "step"
duration = {duration}
[compensators.constant-bias]
[compensators.nn-tracking-sigma]
"""


def _scenario(tmp_path, name, offset=0.0, duration=0.05) -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(SCENARIO.format(offset=offset, duration=duration))
    return p


def _env():
    return dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _start(args, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "nnbc", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=_env(),
                            start_new_session=True, **kw)


def _processes_with(marker: str) -> list[int]:
    """PIDs of the live processes whose command line contains ``marker`` (zombies, which
    are dead and only wait to be reaped, are not counted)."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if marker in cmd and state != "Z" and int(d.name) != os.getpid():
            found.append(int(d.name))
    return found


def _no_orphans(marker: str, grace: float = 5.0) -> list[int]:
    t_end = time.monotonic() + grace
    while True:
        left = _processes_with(marker)
        if not left or time.monotonic() > t_end:
            return left
        time.sleep(0.1)


def _catches(pid: int, sig: int) -> bool:
    """Whether the kernel says process ``pid`` has a handler for ``sig`` (SigCgt)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (sig - 1) & 1)
    except OSError:
        pass
    return False


def _wait_handlers(proc, timeout=60.0) -> bool:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and proc.poll() is None:
        if _catches(proc.pid, signal.SIGTERM) and _catches(proc.pid, signal.SIGHUP):
            return True
        time.sleep(0.005)
    return False


def _snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _manifest_ok(folder: Path) -> bool:
    man = json.loads((folder / "manifest.json").read_text())
    files = {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}
    if set(man["files"]) != files - {"manifest.json"}:
        return False
    return all(hashlib.sha256((folder / k).read_bytes()).hexdigest() == v["sha256"]
               for k, v in man["files"].items())


def _leftovers(out: Path) -> list[str]:
    return sorted(p.name for p in out.parent.iterdir()
                  if p.name.startswith(f".{out.name}."))


@pytest.mark.parametrize("sig", [signal.SIGTERM,
                                 pytest.param(signal.SIGHUP, marks=pytest.mark.slow),
                                 pytest.param(signal.SIGINT, marks=pytest.mark.slow)])
def test_signal_to_the_main_process_only(tmp_path, sig):
    """What ``timeout``, ``kill PID`` or a closed terminal do: the signal reaches the
    main process only.  One line naming the signal, status 128 + n, the temporary
    folder gone, the previous result whole, and no worker left running."""
    out = tmp_path / "res"
    first = _scenario(tmp_path, "first")
    assert subprocess.run([sys.executable, "-m", "nnbc", "run", str(first), "--out", str(out),
                           "--quiet", "--workers", "1"], env=_env(), capture_output=True,
                          timeout=300).returncode == 0
    before = _snapshot(out)
    long = _scenario(tmp_path, "long", 0.02, duration=120.0)
    proc = _start(["run", str(long), "--out", str(out), "--quiet", "--workers", "2"])
    # wait until the run is under way: its temporary folder exists and workers run
    t_end = time.monotonic() + 120
    while time.monotonic() < t_end and proc.poll() is None:
        if (len(_processes_with(str(out))) >= 3
                and any(n.startswith(".res.nnbc-tmp") for n in _leftovers(out))):
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read()
    time.sleep(0.5)
    os.kill(proc.pid, sig)
    err = proc.stderr.read()
    code = proc.wait(timeout=60)
    name = signal.Signals(sig).name
    assert code == 128 + sig, err
    assert "Traceback" not in err, err
    how = "" if sig == signal.SIGINT else f" by {name}"
    assert err.strip().splitlines() == [
        f"nnbc run: interrupted{how} (the output folder is unchanged)"], err
    assert _snapshot(out) == before
    assert _leftovers(out) == []
    assert _no_orphans(str(out)) == []


def test_workers_die_with_a_killed_parent(tmp_path):
    """SIGKILL cannot be handled: the workers notice (the parent-death signal, the
    watchdog) and end; the next command into the folder removes the dead run's
    temporary and takes over its lock."""
    out = tmp_path / "res"
    long = _scenario(tmp_path, "long", duration=120.0)
    proc = _start(["run", str(long), "--out", str(out), "--quiet", "--workers", "2"])
    t_end = time.monotonic() + 120
    while time.monotonic() < t_end and len(_processes_with(str(out))) < 3:
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)
    workers = [p for p in _processes_with(str(out)) if p != proc.pid]
    assert len(workers) == 2
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert _no_orphans(str(out)) == [], "workers outlived their killed parent"
    assert any(n.endswith(".nnbc-lock") for n in _leftovers(out))  # stale, left by SIGKILL
    tiny = _scenario(tmp_path, "tiny")
    r = subprocess.run([sys.executable, "-m", "nnbc", "run", str(tiny), "--out", str(out),
                        "--quiet", "--workers", "1"], env=_env(), capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert _leftovers(out) == []
    assert _manifest_ok(out)


@pytest.mark.slow
def test_a_worker_killed_alone_is_one_line(tmp_path):
    """A worker that dies on its own (the OOM killer's SIGKILL): one line, status 1, no
    traceback, no temporary, no process left."""
    out = tmp_path / "res"
    long = _scenario(tmp_path, "long", duration=120.0)
    proc = _start(["run", str(long), "--out", str(out), "--quiet", "--workers", "2"])
    t_end = time.monotonic() + 120
    while time.monotonic() < t_end and len(_processes_with(str(out))) < 3:
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.05)
    time.sleep(1.0)
    worker = [p for p in _processes_with(str(out)) if p != proc.pid][0]
    os.kill(worker, signal.SIGKILL)
    err = proc.stderr.read()
    code = proc.wait(timeout=60)
    assert code == 1, err
    assert "Traceback" not in err
    assert err.strip().splitlines() == [err.strip()] and "worker process ended" in err, err
    assert _leftovers(out) == [] and not out.exists()
    assert _no_orphans(str(out)) == []


def test_worker_watchdog_without_the_parent_death_signal():
    """The fallback where ``prctl`` is missing: a worker whose parent is gone ends
    within a few watchdog periods (measured here with the prctl call disabled)."""
    code = r"""
import os, sys, time
import nnbc.parallel as par
par._PR_SET_PDEATHSIG = 0   # an invalid prctl option: the call fails, the watchdog stays
pid = os.fork()
if pid == 0:                # the pool's parent, dying first
    pool = par.Pool(2)
    print(" ".join(str(p.pid) for p in pool._ex._processes.values()), flush=True)
    os._exit(0)
os.waitpid(pid, 0)
"""
    r = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    pids = [int(p) for p in r.stdout.split()]
    assert len(pids) == 2
    t_end = time.monotonic() + 10
    while time.monotonic() < t_end and any(Path(f"/proc/{p}").exists()
                                           and "Z" not in _state(p) for p in pids):
        time.sleep(0.1)
    assert not any(Path(f"/proc/{p}").exists() and "Z" not in _state(p) for p in pids)


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "Z"


@pytest.mark.slow
def test_no_traceback_at_random_interrupt_points(tmp_path):
    """``nnbc run`` with two workers (a small job: two compensators, one 2 s step; and
    the figures) interrupted at random moments, from the instant nnbc's handlers are
    installed (read from the kernel's SigCgt mask) to past the end of the run: SIGINT
    to the whole process group (a terminal's Ctrl-C) or SIGTERM to the main process
    (``timeout``).  Every try: no traceback, status 0 (finished first) or 128 + n with
    the one line, no temporary or lock left, the folder either the previous result or
    a whole new one, and no process left.  Bounded: 24 tries or 240 s."""
    rnd = random.Random(20261219)
    out = tmp_path / "res"
    first = _scenario(tmp_path, "first", duration=2.0)
    second = _scenario(tmp_path, "second", 0.02, duration=2.0)
    args = ["run", str(second), "--out", str(out), "--quiet", "--workers", "2"]
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "nnbc", "run", str(first), "--out", str(out),
                        "--quiet", "--workers", "2"], env=_env(), capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    span = time.monotonic() - t0  # the whole command, handlers to exit, at this load
    before = _snapshot(out)
    tries, interrupted, t_start = 0, 0, time.monotonic()
    while tries < 24 and time.monotonic() - t_start < 240:
        tries += 1
        sig = rnd.choice([signal.SIGINT, signal.SIGTERM])
        proc = _start(args)
        assert _wait_handlers(proc) or proc.poll() is not None
        time.sleep(rnd.uniform(0.0, 1.1 * span))
        if proc.poll() is None:
            if sig == signal.SIGINT:
                os.killpg(proc.pid, sig)
            else:
                os.kill(proc.pid, sig)
        err = proc.stderr.read()
        code = proc.wait(timeout=120)
        where = f"try {tries}: {signal.Signals(sig).name}, status {code}: {err!r}"
        assert "Traceback" not in err, where
        assert code in (0, 128 + sig), where
        if code:
            interrupted += 1
            assert err.strip().splitlines()[-1].startswith("nnbc run: interrupted"), where
        assert [n for n in _leftovers(out)] == [], where
        assert _no_orphans(str(out)) == [], where
        now = _snapshot(out)
        assert now == before or _manifest_ok(out), where
        if now != before:
            before = now
    assert interrupted >= tries // 3, (tries, interrupted)
