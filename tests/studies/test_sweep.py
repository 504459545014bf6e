"""nnbc sweep: grid expansion, bad specs, resume after an interruption, Dask."""

import csv
import json
import os
from pathlib import Path

import pytest

from nnbc import cli
from nnbc.cli.sweep import sweep_and_write
from nnbc.studies import sweep

BASE = """
name = "tiny"
[simulation]
seeds = 2
[conditions.nominal]
offset = 0.0
[conditions.shifted]
offset = 0.03
[experiments.pulse]
kind = "pulse"
duration = 0.4
pos_start = 0.05
pos_end = 0.2
neg_start = 0.25
neg_end = 0.35
[experiments.sine]
kind = "sine"
duration = 0.3
frequency = 5.0
[compensators.constant-bias]
[compensators.lead-integral]
"""

SPEC = """
base = "base.toml"
[parameters]
"conditions.nominal.offset" = [-0.02, 0.02]
"experiments.pulse.amplitude" = {start = 0.5, stop = 1.0, num = 2}
seed = [0, 1]
[select]
conditions = ["nominal"]
experiments = ["pulse"]
"""


@pytest.fixture
def spec(tmp_path):
    (tmp_path / "base.toml").write_text(BASE)
    p = tmp_path / "sweep.toml"
    p.write_text(SPEC)
    return p


def _rows(out):
    with open(Path(out) / "runs.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_grid_expansion(spec):
    sw = sweep.load_spec(spec)
    assert len(sw.points) == 2 * 2 * 2
    assert sw.points[0] == {"conditions.nominal.offset": -0.02,
                            "experiments.pulse.amplitude": 0.5, "seed": 0}
    assert {p["experiments.pulse.amplitude"] for p in sw.points} == {0.5, 1.0}
    tasks = sw.tasks()
    assert tasks[3]["doc"]["conditions"]["nominal"]["offset"] == -0.02
    assert tasks[3]["doc"]["experiments"]["pulse"]["amplitude"] == 1.0
    # selected cases: 1 condition x 1 experiment x 2 compensators, the point's seed
    cases = sweep._task_cases(sw, tasks[3])
    assert cases == [("nominal", "pulse", "constant-bias", 1),
                     ("nominal", "pulse", "lead-integral", 1)]
    ids = [i for t in tasks for i in sweep._task_ids(sw, t)]
    assert len(set(ids)) == len(ids) == 16


def test_random_sampling_is_seeded(tmp_path):
    (tmp_path / "base.toml").write_text(BASE)
    text = """base = "base.toml"
sampling = "random"
samples = 5
sampling_seed = 7
[parameters]
"plant.noise_std" = {low = 1e-4, high = 1e-2, log = true}
"experiments.sine.frequency" = [2.0, 4.0]
seed = [0, 1, 2]
"""
    (tmp_path / "r.toml").write_text(text)
    a, b = sweep.load_spec(tmp_path / "r.toml"), sweep.load_spec(tmp_path / "r.toml")
    assert a.points == b.points and len(a.points) == 15
    assert all(1e-4 <= p["plant.noise_std"] <= 1e-2 for p in a.points)


@pytest.mark.parametrize("text, needle", [
    ('base = "paper"\n[parameters]\n"plant.nosuch.x" = [1.0]\n', "no such table"),
    ('base = "paper"\n[parameters]\n"plant.noise_std" = [-1.0]\n', "noise_std"),
    ('base = "paper"\n[parameters]\n"plant.a" = [0.9]\n', "plant.a"),
    ('base = "paper"\n', "parameters"),
    ('base = "paper"\nsampling = "sobol"\n[parameters]\nseed = [0]\n', "sampling"),
    ('base = "missing.toml"\n[parameters]\nseed = [0]\n', "cannot read"),
    ('base = "paper"\n[parameters]\nseed = [0]\n[select]\nconditions = ["x"]\n', "select"),
    ('base = "paper"\n[parameters\n', "malformed TOML"),
])
def test_bad_spec_exit_2_no_output(tmp_path, capsys, text, needle):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(p), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not out.exists()


def test_bad_workers(spec, tmp_path, capsys):
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_interrupt_keeps_rows_and_resume_skips_them(spec, tmp_path, monkeypatch, capsys):
    full = tmp_path / "full"
    assert cli.main(["sweep", str(spec), "--out", str(full), "--quiet"]) == 0
    ref_rows = _rows(full)
    assert len(ref_rows) == 16

    out = tmp_path / "out"
    real = sweep.run_task
    calls = {"n": 0}

    def flaky(task):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(sweep, "run_task", flaky)
    assert cli.main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not (out / "runs.csv").exists()  # no half table
    kept = sweep.PartStore(out).load()
    assert len(kept) == 6  # three finished points, two runs each

    done = []
    monkeypatch.setattr(sweep, "run_task", lambda t: done.append(t["index"]) or real(t))
    s = sweep_and_write(sweep.load_spec(spec), out, progress=False)
    assert s["skipped_runs"] == 6 and s["new_runs"] == 10 and s["complete"]
    assert sorted(done) == [3, 4, 5, 6, 7]
    assert _rows(out) == ref_rows
    assert (out / "runs.parquet").is_file()
    assert list((out / "plots").glob("*.png"))
    # a third run does nothing new
    s = sweep_and_write(sweep.load_spec(spec), out, progress=False)
    assert s["new_runs"] == 0 and s["skipped_runs"] == 16
    assert _rows(out) == ref_rows


def test_local_processes_and_dask_give_the_same_rows(spec, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    sw = sweep.load_spec(spec)
    one = sweep_and_write(sw, tmp_path / "one", workers=1, progress=False)
    two = sweep_and_write(sw, tmp_path / "two", workers=2, progress=False)
    assert one["complete"] and two["complete"]
    rows1 = _rows(tmp_path / "one")
    assert _rows(tmp_path / "two") == rows1

    src = str(Path(sweep.__file__).resolve().parents[2])  # src/, for the Dask workers
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [src] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        d = sweep_and_write(sw, tmp_path / "dask", scheduler=cluster.scheduler_address,
                            progress=False)
    assert d["complete"] and d["new_runs"] == 16
    assert _rows(tmp_path / "dask") == rows1
    info = json.loads((tmp_path / "dask" / "sweep.json").read_text())
    assert info["scheduler"].startswith("tcp://127.0.0.1:")


def test_sweep_md_means_and_renders(spec, tmp_path):
    """sweep.md: one table per swept parameter and metric; each cell is the mean over
    everything else of runs.csv's values at that parameter value (recomputed here from
    the CSV with csv and statistics, not from the code that wrote it); the tables render
    (markdown-it) and the figures it names exist."""
    import re
    import statistics

    markdown_it = pytest.importorskip("markdown_it", reason="pip install markdown-it-py")
    sw = sweep.load_spec(spec)
    out = tmp_path / "s"
    sweep_and_write(sw, out, workers=1, progress=False)
    md = (out / "sweep.md").read_text()
    rows = list(csv.DictReader((out / "runs.csv").open()))
    p = "conditions.nominal.offset"
    vals = sorted({float(r[p]) for r in rows})
    html = markdown_it.MarkdownIt("commonmark").enable("table").render(md)
    assert html.count("<table>") >= len(sw.metrics)
    line = next(x for x in md.splitlines() if x.startswith("| constant-bias |"))
    cells = [c.strip() for c in line.strip("|").split("|")][1:]
    first_metric = sw.metrics[0]
    expect = [statistics.fmean(float(r[first_metric]) for r in rows
                               if r["compensator"] == "constant-bias" and float(r[p]) == v
                               and r["diverged"] == "False") for v in vals]
    assert [float(c) for c in cells] == pytest.approx(expect, rel=5e-3)
    for name in re.findall(r"\]\((plots/[^)]+)\)", md):
        assert (out / name).is_file(), name
