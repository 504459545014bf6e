"""Every JSON file a command writes is strict JSON (docs/outputs.md): no bare NaN or
Infinity, a non-finite number is ``null``."""

import json
import math
import os
import shutil

import numpy as np
import pytest

from nnbc.cli.main import main
from nnbc.fileio import to_json


def _strict(text: str):
    """``json.loads`` that refuses NaN, Infinity and -Infinity (what Python's own parser
    accepts and others do not)."""
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def _walk(obj):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _walk(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _walk(v)
    else:
        yield obj


def test_strict_parser_refuses_what_json_dumps_writes_by_default():
    for bad in (json.dumps(math.nan), json.dumps([1, {"a": -math.inf}])):
        with pytest.raises(ValueError, match="non-standard"):
            _strict(bad)


def test_to_json_nested_numpy_non_finite_as_null():
    obj = {"a": np.float64("nan"), "b": [1.5, np.float32("inf"), (np.nan, -np.inf, 2)],
           "c": {"d": np.array([1.0, np.nan]), "e": np.int64(3), "f": np.bool_(True)},
           "g": (np.float32(0.25), "text", None), "h": -math.inf}
    back = _strict(to_json(obj, indent=1))
    assert back == {"a": None, "b": [1.5, None, [None, None, 2]],
                    "c": {"d": [1.0, None], "e": 3, "f": True},
                    "g": [0.25, "text", None], "h": None}
    assert type(back["c"]["e"]) is int and type(back["c"]["f"]) is bool
    # the keyword arguments reach json.dumps; an object json cannot write still raises
    assert to_json({"p": object()}, default=lambda o: "obj") == '{"p": "obj"}'
    with pytest.raises(TypeError):
        to_json({"p": object()})


def _files(folder, pattern="*.json"):
    return {p.name: p.read_text() for p in sorted(folder.rglob(pattern))}


def test_identify_json_strict_and_edges_null(tmp_path, capsys):
    """identify.json of a structure without a dead zone: its starts' edges were bare
    NaN; now null."""
    rng = np.random.default_rng(0)
    u = np.repeat(rng.uniform(-1, 1, 40), 10)
    y = np.convolve(u, [0.0, 0.4, 0.2])[:u.size] + 0.01 * rng.standard_normal(u.size)
    np.savez(tmp_path / "d.npz", u=u, y=y)
    out = tmp_path / "o"
    assert main(["identify", str(tmp_path / "d.npz"), "--input", "u", "--output", "y",
                 "--ts", "1", "--input-nl", "none", "--orders", "2", "1", "1", "--output-nl",
                 "poly1", "--starts", "1", "--out", str(out)]) == 0, capsys.readouterr().err
    files = _files(out)
    assert set(files) == {"identify.json", "manifest.json"}
    s = _strict(files["identify.json"])
    _strict(files["manifest.json"])
    assert s["starts"] and all(st["edges"] == [None, None] for st in s["starts"])
    assert s["deadzone_edges"] is None


def test_run_metrics_json_strict(tmp_path, tiny_scenario, capsys):
    """A 0.05 s step: metrics that need a longer record (sse_mean, ...) are null."""
    with tiny_scenario.open("a") as f:
        f.write("[compensators.lead-integral]\n")
    out = tmp_path / "run"
    assert main(["run", str(tmp_path / "tiny.toml"), "--quiet", "--out", str(out)]) == 0
    files = _files(out)
    assert set(files) == {"metrics.json", "manifest.json"}
    recs = _strict(files["metrics.json"])
    _strict(files["manifest.json"])
    assert len(recs) == 2 and any(r["sse_mean"] is None for r in recs)
    assert all(v is None or not isinstance(v, float) or math.isfinite(v) for v in _walk(recs))


@pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None,
                    reason="needs a C compiler: apt-get install gcc")
def test_export_and_verification_json_strict(tmp_path, capsys):
    d = tmp_path / "exp"
    assert main(["export-c", "paper", "--compensator", "constant-bias", "--out", str(d)]) == 0
    assert main(["verify-c", str(d), "--long", "0", "--condition", "nominal",
                 "--quiet"]) == 0, capsys.readouterr().err
    files = _files(d)
    assert {"nnbc_export.json", "verification.json", "manifest.json"} <= set(files)
    for text in files.values():
        _strict(text)


def test_heldout_json_strict(tmp_path, capsys, monkeypatch):
    """``nnbc heldout --quick`` (one compensator, one seed) writes strict JSON."""
    import nnbc.studies.heldout as study
    from nnbc.studies.heldout import run_suite

    data = run_suite(seeds=1, workers=1, quick=True, quiet=True,
                     compensators=["constant-bias"])
    monkeypatch.setattr(study, "run_suite", lambda **kw: data)
    out = tmp_path / "held"
    assert main(["heldout", "--quick", "--quiet", "--workers", "1", "--seeds", "1",
                 "--out", str(out)]) == 0, capsys.readouterr().err
    files = _files(out)
    assert {"heldout_runs.json", "targets.json", "manifest.json"} <= set(files)
    for text in files.values():
        _strict(text)
