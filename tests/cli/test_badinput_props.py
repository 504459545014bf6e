"""Property-based bad-input suite (hypothesis): every malformed scenario, sweep file or
command-line flag gives exit status 2, exactly one line on stderr naming the file (or
flag) and the key, no traceback, and leaves the output folder exactly as it was.

Each family below draws a valid document, breaks one key in a way the issue reports
(wrong type, non-finite, out of range, too big for memory, a name that is a path), and
runs the real command line in this process.  Add a case by adding a strategy.
"""

import json
import math

import pytest

hypothesis = pytest.importorskip("hypothesis", reason="pip install hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from nnbc.cli.main import main  # noqa: E402

SETTINGS = settings(max_examples=20, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])

TINY = {"name": "tiny", "simulation": {"seeds": 1},
        "conditions": {"c": {"offset": 0.0}},
        "experiments": {"s": {"kind": "step", "duration": 0.05}},
        "compensators": {"constant-bias": {}, "nn-tracking": {}}}


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string (JSON escapes are TOML escapes)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def toml_doc(doc: dict) -> str:
    """A TOML text of a two-level document (tables of values or of tables)."""
    lines = [f"{k} = {toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for sec, tab in doc.items():
        if not isinstance(tab, dict):
            continue
        plain = {k: v for k, v in tab.items() if not isinstance(v, dict)}
        subs = {k: v for k, v in tab.items() if isinstance(v, dict)}
        if plain or not subs:
            lines.append(f"[{sec}]")
            lines += [f"{json.dumps(k)} = {toml_value(v)}" for k, v in plain.items()]
        for name, sub in subs.items():
            lines.append(f"[{sec}.{json.dumps(name)}]")
            lines += [f"{json.dumps(k)} = {toml_value(v)}" for k, v in sub.items()]
    return "\n".join(lines) + "\n"


def set_key(doc, path, value):
    doc = json.loads(json.dumps(doc))
    parts = path.split(".")
    cur = doc
    for p in parts[:-1]:
        cur = cur.setdefault(p, {})
    cur[parts[-1]] = value
    return doc


@pytest.fixture
def previous(tmp_path):
    """An earlier nnbc output folder (a manifest and a result file)."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "manifest.json").write_text('{"files": {"report.md": {}}}\n')
    (out / "report.md").write_text("# the previous result\n")
    return out


def snapshot(out):
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file()}


def check(argv, capsys, out, *needles):
    before = snapshot(out)
    siblings = sorted(p.name for p in out.parent.iterdir())
    code = main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, (argv, err)
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert snapshot(out) == before
    assert sorted(p.name for p in out.parent.iterdir()) == siblings


# --------------------------------------------------------------- scenario files
not_a_number = st.one_of(st.text(max_size=5), st.booleans(), st.lists(st.integers(), max_size=2))
non_finite = st.sampled_from([math.nan, math.inf, -math.inf])

SCENARIO_CASES = st.one_of(
    st.tuples(st.just("plant.ts"), st.floats(max_value=0.0, allow_nan=False)),
    st.tuples(st.just("plant.ts"), st.floats(min_value=1e-30, max_value=1e-9)),  # too big
    st.tuples(st.just("plant.ts"), non_finite | not_a_number),
    st.tuples(st.just("plant.noise_std"), st.floats(max_value=-1e-12, allow_nan=False)
              | non_finite),
    st.tuples(st.just("plant.a"), st.floats(min_value=0.75, max_value=10.0)),  # a >= b
    st.tuples(st.just("simulation.seeds"), st.integers(max_value=0)
              | st.integers(min_value=10**9, max_value=10**15)
              | st.floats(allow_nan=False) | st.booleans()),
    st.tuples(st.just("simulation.decimate"), st.integers(max_value=0) | st.text(max_size=3)),
    st.tuples(st.just("experiments.s.duration"), st.floats(max_value=0.0, allow_nan=False)
              | st.floats(min_value=1e5, max_value=1e300) | non_finite),
    st.tuples(st.just("conditions.c.offset"), non_finite | not_a_number),
    st.tuples(st.just("conditions.c.pressure"), st.floats(min_value=2.5, max_value=1e6)),
    st.tuples(st.just("controller.fc"), st.floats(min_value=5000.0, max_value=1e9)
              | st.floats(max_value=0.0, allow_nan=False)),
    st.tuples(st.just("controller.pm"), st.floats(min_value=90.0, max_value=1e6)
              | st.floats(max_value=0.0, allow_nan=False)),
    st.tuples(st.just("name"), st.text(min_size=1, max_size=20).map(lambda s: "../" + s)
              | st.text(min_size=101, max_size=300, alphabet="abc")
              | st.text(min_size=1, max_size=8, alphabet="xy").map(lambda s: "." + s)
              | st.text(max_size=4, alphabet=" \t")),
    st.tuples(st.sampled_from(["plant.tss", "plant.A", "simulation.seed", "bogus",
                               "conditions.c.temp"]), st.floats(0, 1)),
)


@given(case=SCENARIO_CASES)
@SETTINGS
def test_bad_scenario_key(case, tmp_path, capsys, previous):
    key, value = case
    doc = set_key(TINY, key, value)
    path = tmp_path / "bad.toml"
    path.write_text(toml_doc(doc), encoding="utf-8")
    name = key.split(".")[-1]
    # a fixed limit, whatever the machine: ts <= 1e-9 s over 0.05 s is beyond 1 GB
    check(["run", str(path), "--out", str(previous), "--quiet", "--workers", "1",
           "--max-memory=1G"], capsys, previous, str(path), name)


# --------------------------------------------------------------------- flags
FLAG_CASES = st.one_of(
    st.tuples(st.just("--seeds"), st.integers(max_value=0).map(str)),
    st.tuples(st.just("--seeds"), st.integers(min_value=10**9, max_value=10**12).map(str)),
    st.tuples(st.just("--workers"), st.integers(max_value=0).map(str)),
    st.tuples(st.just("--max-memory"), st.sampled_from(["lots", "-1G", "0", "nan", "1X", ""])),
    st.tuples(st.just("--max-memory"), st.sampled_from(["1k", "10M", "100"])),  # refused job
)


@given(case=FLAG_CASES, command=st.sampled_from(["run", "reproduce"]))
@SETTINGS
def test_bad_flag(case, command, tmp_path, capsys, previous):
    flag, value = case
    path = tmp_path / "good.toml"
    path.write_text(toml_doc(TINY))
    argv = (["run", str(path)] if command == "run" else ["reproduce"]) + [
        "--out", str(previous), "--quiet", f"{flag}={value}"]
    if flag != "--max-memory":
        argv.append("--max-memory=4G")
    needle = "--max-memory" if flag == "--max-memory" else flag
    if flag == "--seeds" and int(value) > 0:
        needle = "--seeds"  # the size guard names the flag that made the job big
    check(argv, capsys, previous, needle)


@given(flag=st.sampled_from(["--seeds", "--max-memory"]),
       value=st.sampled_from(["0", "-3", "1k"]))
@SETTINGS
def test_bad_robustness_flag(flag, value, tmp_path, capsys, previous):
    if flag == "--seeds" and value == "1k":
        value = "100000000"
    check(["robustness", "--quick", "--quiet", "--out", str(previous), f"{flag}={value}"],
          capsys, previous, flag)


@given(fc=st.floats(min_value=5000.0, max_value=1e12) | st.floats(max_value=0.0,
                                                                     allow_nan=False),
       pm=st.just(60.0))
@SETTINGS
def test_bad_design_lead(fc, pm, tmp_path, capsys, previous):
    check(["design-lead", f"--fc={fc!r}", f"--pm={pm!r}", "--out", str(previous)], capsys,
          previous, "--fc")


# ---------------------------------------------------------------------- sweeps
SWEEP_CASES = st.one_of(
    st.tuples(st.just("parameters.plant.noise_std"),
              st.lists(st.floats(max_value=-1e-9, allow_nan=False), min_size=1, max_size=3,
                       unique=True)),
    st.tuples(st.just("parameters.plant.noise_std"), st.just([]).map(list)),
    st.tuples(st.just("parameters.plant.noise_std"),
              st.fixed_dictionaries({"start": st.just(0.0), "stop": st.just(0.1),
                                     "num": st.integers(max_value=0)})),
    st.tuples(st.just("parameters.conditions.c.offset"),
              st.fixed_dictionaries({"start": st.just(-0.05), "stop": st.just(0.05),
                                     "num": st.integers(min_value=10**8, max_value=10**12)})),
    st.tuples(st.just("parameters.plant.nosuch"), st.just([1.0])),
    st.tuples(st.just("sampling"), st.text(min_size=1, max_size=5, alphabet="xyz")),
)


@given(case=SWEEP_CASES)
@SETTINGS
def test_bad_sweep(case, tmp_path, capsys, previous):
    key, value = case
    (tmp_path / "base.toml").write_text(toml_doc(TINY))
    spec = {"base": "base.toml", "parameters": {"seed": [0]}}
    if key.startswith("parameters."):
        spec["parameters"][key[len("parameters."):]] = value
    else:
        spec[key] = value
    lines = [f"base = {toml_value(spec['base'])}"]
    lines += [f"{k} = {toml_value(v)}" for k, v in spec.items() if k not in ("base",
                                                                           "parameters")]
    lines.append("[parameters]")
    lines += [f"{json.dumps(k)} = {toml_value(v)}" for k, v in spec["parameters"].items()]
    path = tmp_path / "sweep.toml"
    path.write_text("\n".join(lines) + "\n")
    needle = key.split(".", 1)[-1] if key.startswith("parameters.") else key
    check(["sweep", str(path), "--out", str(previous), "--quiet", "--max-memory=1G"], capsys,
          previous, str(path), needle)
