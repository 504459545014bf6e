"""Numbers of the README and docs/*.md that a command produces, rendered into marked
blocks (render only: the commands are run by ``tools/docnumbers.py``).

A block in a markdown file is::

    <!-- nnbc:begin NAME -->...<!-- nnbc:end NAME -->

(on one line or over several); :func:`replace_blocks` rewrites what is between the
markers and nothing else.  The renderers below take what the commands wrote
(``metrics.json`` of ``nnbc reproduce``, ``robustness.md`` of ``nnbc robustness``) and
the timing records of ``benchmarks/commands.json`` (wall time, load average before and
after, machine), and return the text of a block.  Deterministic blocks (same seed, same
bits) are checked against a fresh run by ``tests/test_docnumbers.py``; timing blocks are
re-measured on an idle machine with ``python tools/docnumbers.py --time``.
"""

from __future__ import annotations

import re
from collections import defaultdict

import numpy as np

from nnbc.report.fmt import num
from nnbc.report.tables import md_table

_BLOCK = re.compile(r"(<!-- nnbc:begin (?P<name>[\w.-]+) -->)(?P<body>.*?)"
                    r"(<!-- nnbc:end (?P=name) -->)", re.S)


def blocks(text: str) -> dict[str, str]:
    """Name -> body of every marked block of ``text``."""
    return {m["name"]: m["body"] for m in _BLOCK.finditer(text)}


def replace_blocks(text: str, new: dict[str, str]) -> str:
    """``text`` with the bodies of the blocks named in ``new`` replaced (a multi-line body
    keeps its markers on lines of their own).  Blocks not in ``new`` stay as they are.

    Raises
    ------
    ValueError
        A name in ``new`` that has no block in ``text``, or a marker without its pair.
    """
    begins = re.findall(r"<!-- nnbc:begin ([\w.-]+) -->", text)
    ends = re.findall(r"<!-- nnbc:end ([\w.-]+) -->", text)
    if sorted(begins) != sorted(ends) or len(set(begins)) != len(begins):
        raise ValueError(f"unpaired or repeated nnbc markers: begin {begins}, end {ends}")
    missing = sorted(set(new) - set(begins))
    if missing:
        raise ValueError(f"no block named {', '.join(missing)}")

    def sub(m):
        name = m["name"]
        if name not in new:
            return m.group(0)
        body = new[name]
        if "\n" in body.strip("\n"):
            body = "\n" + body.strip("\n") + "\n"
        return m.group(1) + body + m.group(4)

    return _BLOCK.sub(sub, text)


# ------------------------------------------------------------- nnbc reproduce numbers
#: The README's pulse table: (column header, compensator).
PULSE_COLUMNS = (
    ("constant bias", "constant-bias"),
    ("NN laws as printed (`nn-paper`)", "nn-paper"),
    ("corrected NN (`nn-tracking-sigma`)", "nn-tracking-sigma"),
    ("adaptive inverse", "adaptive-inverse"),
    ("lead + integral", "lead-integral"),
    ("`nn-zone`", "nn-zone"),
    ("oracle inverse (reads the true zone)", "oracle-inverse"),
)
#: Condition -> its row label.
CONDITION_LABELS = {"nominal": "nominal", "bias-offset-plus": "zone +0.05",
                    "bias-offset-minus": "zone -0.05"}


def _means(records, reference: str = "pulse") -> dict:
    """(condition, compensator) -> (mean sse_mean, mean iae) over the seeds that did not
    diverge."""
    acc = defaultdict(list)
    for r in records:
        if r["reference"] == reference and not r["diverged"]:
            acc[(r["condition"], r["compensator"])].append((r["sse_mean"], r["iae"]))
    return {k: tuple(float(np.mean([v[i] for v in vals])) for i in (0, 1))
            for k, vals in acc.items()}


def short(v, sig: int) -> str:
    """:func:`nnbc.report.fmt.num` with a short exponent (``2.8e-5``, not ``2.8e-05``)."""
    s = num(v, sig)
    if "e" in s:
        m, e = s.split("e")
        s = f"{m}e{int(e)}"
    return s


def pulse_table(records) -> str:
    """The README's table: mean steady-state error (2 significant figures) / IAE (3) of
    the pulse experiment per condition, from ``metrics.json`` of ``nnbc reproduce``."""
    m = _means(records)
    rows = []
    for cond, label in CONDITION_LABELS.items():
        rows.append([label] + [f"{short(m[(cond, comp)][0], 2)} / {short(m[(cond, comp)][1], 3)}"
                               if (cond, comp) in m else "-" for _, comp in PULSE_COLUMNS])
    return "\n".join(md_table(["condition"] + [h for h, _ in PULSE_COLUMNS], rows))


def error_ratio(records, comp: str, base: str = "constant-bias") -> str:
    """``1/x to 1/y``: the range over the conditions of ``comp``'s pulse steady-state
    error as a fraction of ``base``'s (two significant figures, smallest fraction last)."""
    m = _means(records)
    ratios = sorted(m[(c, base)][0] / m[(c, comp)][0] for c in CONDITION_LABELS
                    if (c, comp) in m and (c, base) in m)
    if not ratios:
        return "-"
    return f"1/{short(ratios[0], 2)} to 1/{short(ratios[-1], 2)}"


# ------------------------------------------------------------ nnbc robustness numbers
def md_sections(md: str) -> dict[str, str]:
    """Heading -> text (up to the next heading of any level) of a markdown document."""
    out, cur, buf = {}, None, []
    for line in md.splitlines():
        if line.startswith("#"):
            if cur is not None:
                out[cur] = "\n".join(buf).strip("\n")
            cur, buf = line.lstrip("#").strip(), []
        else:
            buf.append(line)
    if cur is not None:
        out[cur] = "\n".join(buf).strip("\n")
    return out


def _tables(text: str) -> str:
    """The pipe tables of ``text`` and the bold caption line before each (figures and
    prose dropped)."""
    keep, lines = [], text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("|") or (line.startswith("**") and i + 2 < len(lines)
                                    and lines[i + 2].startswith("|")):
            if keep and not line.startswith("|") and keep[-1] != "":
                keep.append("")
            keep.append(line)
            if line.startswith("**"):
                keep.append("")
        elif keep and keep[-1] != "" and keep[-1].startswith("|"):
            keep.append("")
    return "\n".join(keep).strip("\n")


def robustness_blocks(md: str) -> dict[str, str]:
    """The docs' blocks from ``robustness.md`` of ``nnbc robustness``: ``robustness-
    sweep`` (steady-state error and IAE against the offset), ``robustness-flight`` (the
    flight table and its notes), ``robustness-count`` (runs and compensators)."""
    sec = md_sections(md)
    sweep = next(v for k, v in sec.items() if k.startswith("1."))
    flight = next(v for k, v in sec.items() if k.startswith("3."))
    head = next(iter(sec.values()))
    runs = re.search(r"; (\d+) runs in", head)
    comps = re.search(r"Compensators: ([^(]*?) \(", head)
    names = [c.strip() for c in comps[1].split(",")] if comps else []
    flight_tab = [ln for ln in flight.splitlines() if ln.startswith("|")]
    notes = [ln for ln in flight.splitlines()
             if ln and not ln.startswith("|") and not ln.startswith("![")
             and not ln.startswith("Fluid")]
    return {
        "robustness-sweep": _tables(sweep),
        "robustness-flight": "\n".join(flight_tab + ([""] + notes if notes else [])),
        "robustness-count": (f"{runs[1] if runs else '?'} runs, all {len(names)} "
                             f"registered compensators ({', '.join(names)})"),
    }


# ---------------------------------------------------------------------------- times
def load_text(rec: dict) -> str:
    """``load average 0.9-1.1`` of a timing record (1-minute load, before and after)."""
    lo, hi = sorted((rec["load_before"][0], rec["load_after"][0]))
    return f"load average {lo:.1f}" if abs(hi - lo) < 0.05 else f"load average {lo:.1f}-{hi:.1f}"


def seconds(rec: dict) -> str:
    """A wall time: ``12.3 s``, or ``4.2 min`` from 300 s on."""
    s = rec["wall_s"]
    return f"{s / 60:.1f} min" if s >= 300 else f"{num(s, 3)} s"


def timing(times: dict, key: str, missing: str = "not measured yet") -> str:
    """``12.3 s (load average 0.9, DATE)`` of a record of ``benchmarks/commands.json``,
    or ``missing``."""
    rec = times.get("commands", {}).get(key)
    if not rec:
        return missing
    return f"{seconds(rec)} ({load_text(rec)}, {rec['date'][:10]})"


def reproduce_time(times: dict) -> str:
    """The README's sentence on the time of ``nnbc reproduce``."""
    warm = times.get("commands", {}).get("reproduce-warm")
    cold = times.get("commands", {}).get("reproduce-cold")
    if not warm or not cold:
        return "(not measured yet: `python tools/docnumbers.py --time`)"
    return (f"{seconds(warm)} on 2 cores with the compiled kernels cached, {seconds(cold)} "
            f"the first time, when the kernels are compiled (measured "
            f"{warm['date'][:10]} by `python tools/docnumbers.py --time`, "
            f"{load_text(warm)} / {load_text(cold)})")


def scenario_times(times: dict) -> str:
    """``3.1-8.0 s`` (the range over the shipped scenarios) and their load."""
    recs = [v for k, v in times.get("commands", {}).items() if k.startswith("run-")]
    if not recs:
        return "time not measured yet"
    lo = min(r["wall_s"] for r in recs)
    hi = max(r["wall_s"] for r in recs)
    loads = [x for r in recs for x in (r["load_before"][0], r["load_after"][0])]
    return (f"{num(lo, 2)}-{num(hi, 2)} s each with a warm cache, load average "
            f"{min(loads):.1f}-{max(loads):.1f}")


def test_time(times: dict) -> str:
    """The README's sentence on the test suite's time."""
    c = times.get("commands", {})
    fast, full = c.get("pytest"), c.get("pytest-all")
    if not fast and not full:
        return ("The suite's time is not measured yet (the coordinator measures it on an "
                "idle machine with `python tools/docnumbers.py --time --tests`).")
    parts = []
    if fast:
        parts.append(f"`pytest` (the default, slow tests deselected) took {seconds(fast)}")
    if full:
        parts.append(f"`pytest -m \"slow or not slow\"` (every test, as `.ci/run`) took "
                     f"{seconds(full)}")
    rec = fast or full
    return ("; ".join(parts) + f" on {rec.get('machine', '2 cores')} ({load_text(rec)}, "
            f"{rec['date'][:10]}; `python tools/docnumbers.py --time --tests`).")
