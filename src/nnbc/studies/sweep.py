"""Parameter sweeps: ``nnbc sweep SWEEP.toml [--out DIR] [--workers N] [--scheduler ADDR]``.

A sweep file names a base scenario and the scenario parameters to vary::

    base = "paper"                 # the built-in scenario, or a scenario file (relative
                                   # to the sweep file)
    sampling = "grid"              # every combination; or "random" (seeded, see below)
    # samples = 50                 # random: number of parameter samples
    # sampling_seed = 0            # random: seed of the sampler
    # metrics = ["iae", "rms_error", "sse_mean"]   # plotted metrics

    [parameters]                   # dotted paths into the scenario document, and "seed"
    "conditions.nominal.offset" = [-0.05, 0.0, 0.05]
    "experiments.pulse.amplitude" = {start = 0.5, stop = 1.5, num = 3}   # linspace
    "plant.noise_std" = [0.0, 0.005]
    seed = [0, 1, 2]               # the run's seed (compensator weights and noise)

    [select]                       # optional: which cases of the scenario to run
    conditions = ["nominal"]
    experiments = ["pulse"]
    compensators = ["constant-bias", "lead-integral"]

Random sampling draws ``samples`` points; a parameter is then a list (uniform choice) or
``{low = .., high = ..}`` (uniform; ``log = true`` for log-uniform; ``integer = true``
for integers in ``[low, high]``); a ``seed`` list is crossed with the samples, not
sampled, so every sample is run over every seed.

Every point of the sweep is one scenario document variant, built and validated by
:func:`scenario.build`; a *run* is one condition x experiment x compensator x seed of
it (without a swept ``seed``, the scenario's seeds: ``simulation.seeds`` for the
stochastic compensators, seed 0 for the others) and gives one row: the run id, the swept
values, and the run's metrics record (:meth:`SimResult.record`).

Output in ``--out`` (default ``nnbc-results/sweep-<file stem>``, written by
:mod:`nnbc.report.sweep`): ``runs.csv`` and, with pyarrow, ``runs.parquet`` (one row per
run, in plan order), ``plots/<parameter>.png`` (metric
against the swept parameter, one line per compensator, mean and band of +-1 standard
deviation over everything else, seeds included), ``sweep.json`` (spec, counts, timing)
and ``parts/`` (finished rows, one small JSON-lines file per batch, each written
atomically).  Run ids hash the base scenario, the swept values and the case, so an
interrupted sweep (Ctrl-C) keeps the finished batches and the same command resumes,
skipping them.

Parallelism: ``--workers N`` runs the points on N local processes (:class:`parallel.Pool`:
forked on Linux, spawned elsewhere); ``--scheduler ADDRESS`` sends them to an
existing Dask distributed scheduler instead.  The numbers are the same either way.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import itertools
import json
import math
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from nnbc import fileio as _io
from nnbc.scenario.spec import ScenarioError
from nnbc.sim.results import clean_value as _clean

SPEC_KEYS = {"base", "sampling", "samples", "sampling_seed", "parameters", "select",
             "metrics", "decimate", "description"}
SELECT_KEYS = ("conditions", "experiments", "compensators")
DEFAULT_METRICS = ("iae", "rms_error", "sse_mean")
#: Rows are flushed to a part file at least this often [s] and every this many rows.
FLUSH_SECONDS = 2.0
FLUSH_ROWS = 200


class SweepError(ScenarioError):
    """A sweep file that cannot be run; the message names the file and the key."""


# ===================================================================== the spec
def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _param_values(src, path, val, sampling):
    where = f"parameters.{path}"
    if isinstance(val, list):
        if not val:
            raise SweepError("empty list of values", source=src, key=where)
        for v in val:
            if isinstance(v, (dict, list)):
                raise SweepError("values must be numbers, strings or booleans",
                                 source=src, key=where)
            if _number(v) and not math.isfinite(v):
                raise SweepError(f"values must be finite, got {v}", source=src, key=where)
        if len(set(map(json.dumps, val))) != len(val):
            raise SweepError("repeated values", source=src, key=where)
        return {"choice": list(val)}
    if isinstance(val, dict):
        if sampling == "grid":
            if set(val) != {"start", "stop", "num"}:
                raise SweepError(f"a grid range is {{start, stop, num}}, "
                                 f"got keys {sorted(val)}", source=src, key=where)
            if not (_number(val["start"]) and _number(val["stop"])
                    and math.isfinite(val["start"]) and math.isfinite(val["stop"])):
                raise SweepError("start and stop must be finite numbers", source=src, key=where)
            if not (isinstance(val["num"], int) and not isinstance(val["num"], bool)
                    and val["num"] >= 1):
                raise SweepError("must be a positive integer", source=src, key=f"{where}.num")
            from nnbc.scenario import budget

            need = 100.0 * val["num"]  # a Python float in a list, its JSON, its point
            if need > budget.limit():
                raise SweepError(f"{val['num']:,} values need about "
                                 f"{budget.human(need)} to list, beyond --max-memory "
                                 f"{budget.human(budget.limit())}; use fewer values",
                                 source=src, key=f"{where}.num")
            xs = np.linspace(val["start"], val["stop"], val["num"])
            # 12 significant digits: -0.02, not -0.020000000000000004
            return {"choice": [float(f"{x:.12g}") for x in xs]}
        allowed = {"low", "high", "log", "integer"}
        if not {"low", "high"} <= set(val) or set(val) - allowed:
            raise SweepError(f"a random range is {{low, high[, log][, integer]}}, "
                             f"got keys {sorted(val)}", source=src, key=where)
        lo, hi = val["low"], val["high"]
        if not (_number(lo) and _number(hi) and math.isfinite(lo) and math.isfinite(hi)):
            raise SweepError("low and high must be finite numbers", source=src, key=where)
        if not lo < hi:
            raise SweepError(f"need low < high, got {lo}, {hi}", source=src, key=where)
        log, integer = val.get("log", False), val.get("integer", False)
        if not isinstance(log, bool) or not isinstance(integer, bool):
            raise SweepError("log and integer are true or false", source=src, key=where)
        if log and lo <= 0:
            raise SweepError("log sampling needs low > 0", source=src, key=where)
        if integer and not (isinstance(lo, int) and isinstance(hi, int)):
            raise SweepError("integer sampling needs integer low and high", source=src, key=where)
        return {"low": lo, "high": hi, "log": log, "integer": integer}
    raise SweepError(f"expected a list of values or a range table, got {val!r}",
                     source=src, key=where)


def _get(doc, parts):
    cur = doc
    for p in parts:
        if not isinstance(cur, dict) or p not in cur:
            return False, None
        cur = cur[p]
    return True, cur


def set_path(doc: dict, path: str, value) -> None:
    """Set the dotted ``path`` of a scenario document (the parent table must exist)."""
    parts = path.split(".")
    cur = doc
    for p in parts[:-1]:
        cur = cur[p]
    cur[parts[-1]] = value


class Sweep:
    """A validated sweep: the base scenario document and the list of points."""

    def __init__(self, spec: dict, source: str = "<sweep>", base_dir: Path | None = None):
        from nnbc.scenario import spec as _scn

        src = self.source = source
        if not isinstance(spec, dict):
            raise SweepError("expected a TOML document", source=src)
        for key in spec:
            if key not in SPEC_KEYS:
                raise SweepError(f"unknown key (allowed: "
                                 f"{', '.join(sorted(SPEC_KEYS))})", source=src, key=f"{key}")
        base = spec.get("base", "paper")
        if not isinstance(base, str) or not base:
            raise SweepError("expected 'paper' or a scenario file path", source=src, key="base")
        self.base_dir = None
        if base == "paper":
            raw, self.base_name = {}, "paper"
        else:
            path = Path(base)
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            try:
                raw = tomllib.loads(path.read_text(encoding="utf-8-sig"))
            except OSError as exc:
                raise SweepError(f"cannot read {path} ({exc.strerror})",
                                 source=src, key="base") from None
            except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
                raise SweepError(f"{path}: malformed TOML: {exc}", source=src, key="base") from None
            self.base_dir = str(path.parent.resolve())
            self.base_name = str(path)
        try:
            base_scn = _scn.build(raw, source=self.base_name,
                                  base_dir=Path(self.base_dir) if self.base_dir else None)
        except ScenarioError as exc:
            raise SweepError(f"{exc}", source=src, key="base") from None
        self.doc = base_scn.doc  # defaults filled in
        self.sampling = spec.get("sampling", "grid")
        if self.sampling not in ("grid", "random"):
            raise SweepError(f"expected 'grid' or 'random', "
                             f"got {self.sampling!r}", source=src, key="sampling")
        self.samples = spec.get("samples", 0)
        self.sampling_seed = spec.get("sampling_seed", 0)
        for key in ("samples", "sampling_seed"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise SweepError(f"expected a non-negative integer, got {v!r}",
                                 source=src, key=f"{key}")
        if self.sampling == "random" and self.samples < 1:
            raise SweepError("random sampling needs samples >= 1", source=src, key="samples")
        if self.sampling == "grid" and "samples" in spec:
            raise SweepError("only for sampling = 'random'", source=src, key="samples")
        self.decimate = spec.get("decimate")
        if self.decimate is not None and (isinstance(self.decimate, bool) or not
                                          isinstance(self.decimate, int)
                                          or self.decimate < 1):
            raise SweepError("expected a positive integer", source=src, key="decimate")
        self.metrics = spec.get("metrics", list(DEFAULT_METRICS))
        from nnbc.sim.metrics import METRIC_NAMES

        if not (isinstance(self.metrics, list) and self.metrics):
            raise SweepError(f"expected a non-empty list of metric names, got "
                             f"{self.metrics!r} (valid: {', '.join(METRIC_NAMES)})",
                             source=src, key="metrics")
        for m in self.metrics:
            if m not in METRIC_NAMES:
                import difflib

                near = difflib.get_close_matches(str(m), METRIC_NAMES, n=1)
                hint = f"; did you mean {near[0]!r}?" if near else ""
                raise SweepError(f"unknown metric {m!r}{hint} (valid: "
                                 f"{', '.join(METRIC_NAMES)})", source=src, key="metrics")

        params = spec.get("parameters")
        if not isinstance(params, dict) or not params:
            raise SweepError("expected a table of at least one "
                             "parameter to sweep", source=src, key="parameters")
        self.params = {}
        for path, val in params.items():
            if path != "seed":
                parts = path.split(".")
                found, cur = _get(self.doc, parts)
                pfound, parent = _get(self.doc, parts[:-1])
                if not pfound or not isinstance(parent, dict):
                    raise SweepError(f"no such table in the base "
                                     f"scenario ({'.'.join(parts[:-1]) or path})",
                                     source=src, key=f"parameters.{path}")
                if found and isinstance(cur, dict):
                    raise SweepError("is a table, not a value",
                                     source=src, key=f"parameters.{path}")
            self.params[path] = _param_values(src, path, val, self.sampling)
        if "seed" in self.params:
            sv = self.params["seed"].get("choice")
            if sv is None or not all(isinstance(s, int) and not isinstance(s, bool)
                                     and s >= 0 for s in sv):
                raise SweepError("expected a list of "
                                 "non-negative integers", source=src, key="parameters.seed")

        sel = spec.get("select", {})
        if not isinstance(sel, dict):
            raise SweepError("expected a table", source=src, key="select")
        self.select = {}
        for key, val in sel.items():
            if key not in SELECT_KEYS:
                raise SweepError(f"unknown key "
                                 f"(allowed: {', '.join(SELECT_KEYS)})",
                                 source=src, key=f"select.{key}")
            if not (isinstance(val, list) and val and all(isinstance(v, str) for v in val)):
                raise SweepError("expected a list of names", source=src, key=f"select.{key}")
            known = self.doc[key]
            for v in val:
                if v not in known:
                    raise SweepError(f"{v!r} is not in the base "
                                     f"scenario (known: {', '.join(known)})",
                                     source=src, key=f"select.{key}")
            self.select[key] = list(val)
        self.estimate = self._guard()
        self.points = self._expand()
        self._validate_values()
        self.fingerprint = hashlib.sha256(json.dumps(
            {"base": self.doc, "select": self.select, "decimate": self.decimate},
            sort_keys=True).encode()).hexdigest()[:16]

    # ----------------------------------------------------------------- points
    def n_points(self) -> int:
        """The number of sweep points (grid: the product of the choices; random: samples
        times seeds)."""
        if self.sampling == "grid":
            return math.prod(len(p["choice"]) for p in self.params.values())
        return self.samples * (len(self.params["seed"]["choice"]) if "seed" in self.params
                               else 1)

    def _guard(self) -> dict:
        """Estimate the plan (one scenario document per point) and the runs before any
        point exists; refuse beyond the memory limit, naming the key that makes it big."""
        from nnbc.compensators import COMPENSATORS
        from nnbc.scenario import budget

        n = self.n_points()
        doc_bytes = 8 * len(json.dumps(self.doc))  # a parsed document, measured ~6-8x
        ts = self.doc["plant"]["ts"]
        conds = self.select.get("conditions", list(self.doc["conditions"]))
        exps = self.select.get("experiments", list(self.doc["experiments"]))
        comps = self.select.get("compensators", list(self.doc["compensators"]))
        seeds_n = 1 if "seed" in self.params else self.doc["simulation"]["seeds"]
        runs = seconds = 0.0
        for p in comps:
            cls = COMPENSATORS.get(p)
            k = seeds_n if cls is not None and cls.stochastic else 1
            for e in exps:
                m = n * len(conds) * k
                samples = self.doc["experiments"][e].get("duration", 8.0) / ts
                runs += m
                seconds += m * samples * budget._ns(cls)
        est = {"bytes": budget.BASE_BYTES + n * doc_bytes, "seconds": seconds,
               "runs": int(runs), "points": n}
        if est["bytes"] > budget.limit():
            big = max(self.params, key=lambda k: len(self.params[k].get("choice", [])))
            key = "samples" if self.sampling == "random" else f"parameters.{big}"
            raise SweepError(f"{n:,} points need about "
                             f"{budget.human(est['bytes'])} to plan ({int(runs):,} runs, "
                             f"~{budget.human_time(seconds)}), beyond --max-memory "
                             f"{budget.human(budget.limit())}; use fewer values or "
                             "random sampling with fewer samples", source=self.source, key=f"{key}")
        return est

    def _expand(self) -> list[dict]:
        names = list(self.params)
        if self.sampling == "grid":
            lists = [self.params[n]["choice"] for n in names]
            return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*lists)]
        rng = np.random.default_rng(self.sampling_seed)
        sampled = [n for n in names if n != "seed"]
        points = []
        for _ in range(self.samples):
            pt = {}
            for n in sampled:
                p = self.params[n]
                if "choice" in p:
                    v = p["choice"][int(rng.integers(len(p["choice"])))]
                elif p["integer"]:
                    v = int(rng.integers(p["low"], p["high"] + 1))
                elif p["log"]:
                    v = float(np.exp(rng.uniform(np.log(p["low"]), np.log(p["high"]))))
                else:
                    v = float(rng.uniform(p["low"], p["high"]))
                pt[n] = v
            points.append(pt)
        if "seed" in self.params:
            points = [{**pt, "seed": s} for pt in points for s in self.params["seed"]["choice"]]
        return points

    def variant(self, point: dict) -> dict:
        """The scenario document of a point (``seed`` is not a document key)."""
        doc = copy.deepcopy(self.doc)
        for path, v in point.items():
            if path != "seed":
                set_path(doc, path, v)
        return doc

    def _validate_values(self):
        """Build the base with every single swept value (catches bad values before any
        output); combinations that only fail together fail as rows with an error."""
        from nnbc.scenario import spec as _scn

        seen = set()
        for path, p in self.params.items():
            if path == "seed":
                continue
            vals = p["choice"] if "choice" in p else [p["low"], p["high"]]
            for v in vals:
                key = (path, json.dumps(v))
                if key in seen:
                    continue
                seen.add(key)
                doc = copy.deepcopy(self.doc)
                set_path(doc, path, v)
                try:
                    _scn.build(doc, source=self.base_name,
                               base_dir=Path(self.base_dir) if self.base_dir else None)
                except ScenarioError as exc:
                    raise SweepError(f"parameters.{path} = {v!r}: {exc}",
                                     source=self.source) from None

    def run_id(self, point: dict, case: tuple) -> str:
        """A stable id of one run (point and case under this sweep's fingerprint): resumed
        sweeps skip ids already stored."""
        key = json.dumps({"f": self.fingerprint, "p": point, "c": list(case)}, sort_keys=True)
        return hashlib.sha256(key.encode()).hexdigest()[:20]

    def tasks(self) -> list[dict]:
        """One task per point: what a worker needs (plain data, picklable)."""
        out = []
        for i, pt in enumerate(self.points):
            doc = self.variant(pt)
            out.append({"index": i, "point": pt, "doc": doc, "base_dir": self.base_dir,
                        "source": f"{self.base_name} (sweep point {i})",
                        "decimate": self.decimate, "select": self.select})
        return out


def load_spec(path) -> Sweep:
    """Read and check the sweep file ``path``."""
    from nnbc.fileio import read_toml

    path = Path(path)
    spec = read_toml(path, "sweep file", SweepError)
    return Sweep(spec, source=str(path), base_dir=path.parent)


# ===================================================================== workers
@functools.lru_cache(maxsize=32)
def _build_cached(doc_json: str, base_dir, source):
    from nnbc.scenario import spec as _scn

    return _scn.build(json.loads(doc_json), source=source,
                      base_dir=Path(base_dir) if base_dir else None)


def run_task(task: dict) -> list[dict]:
    """Run every case of one sweep point; returns its rows (without run ids, in case
    order).  A point whose scenario does not build gives rows with ``error`` set."""
    from nnbc.studies.experiments import run_seeds

    point = task["point"]
    sel = task["select"]
    params = {f"param:{k}": v for k, v in point.items()}
    try:
        scn = _build_cached(json.dumps(task["doc"], sort_keys=True), task["base_dir"],
                            task["source"])
    except ScenarioError as exc:
        return [{"point": task["index"], "case": None, **params,
                 "error": " ".join(str(exc).split())}]
    # same case enumeration as Sweep.cases
    conds = sel.get("conditions", list(scn.conditions))
    exps = sel.get("experiments", list(scn.experiments))
    comps = sel.get("compensators", list(scn.compensators))
    rows = []
    for c in conds:
        for e in exps:
            for p in comps:
                seeds = [point["seed"]] if "seed" in point else scn.seeds_for(
                    scn.compensators[p])
                seeds = [int(s) for s in seeds]
                # a point's seeds run together (NN compensators in lanes, same numbers)
                for s, res in zip(seeds, run_seeds(scn, c, e, p, seeds,
                                                   decim=task["decimate"]), strict=True):
                    rec = {k: _clean(v) for k, v in res.record().items()}
                    rows.append({"point": task["index"], "case": [c, e, p, int(s)],
                                 **params, **rec, "error": None})
    return rows


def warm_up():
    """Load (or compile) the kernels once, so the first task does not pay for it."""
    from nnbc.compensators.classical import ConstantBias
    from nnbc.scenario.spec import default
    from nnbc.sim.simulate import simulate

    scn = default()
    simulate(scn.plant, scn.lead, ConstantBias(), np.zeros(16))


# ===================================================================== storage
#: Finished rows, one JSON-lines file per flushed batch in ``out/parts``
#: (:class:`nnbc.fileio.PartStore`: the sweep's resume state, each file atomic).
PartStore = _io.PartStore


def _finalize_rows(sw: Sweep, task: dict, rows: list[dict]) -> list[dict]:
    out = []
    for r in rows:
        case = tuple(r["case"]) if r["case"] is not None else ("", "", "", -1)
        out.append({"run_id": sw.run_id(task["point"], case), **r})
    return out


# ===================================================================== running
def _iter_local(tasks, workers):
    from nnbc.parallel import imap

    yield from imap(run_task, tasks, workers, initializer=warm_up)


def _iter_dask(tasks, address):
    from distributed import Client, as_completed

    with Client(address, timeout="20s") as client:
        futs = client.map(run_task, tasks, pure=False)
        by_key = {f.key: t for f, t in zip(futs, tasks, strict=True)}
        try:
            for fut in as_completed(futs):
                yield by_key[fut.key], fut.result()
        finally:
            client.cancel(futs)


def run_sweep(sw: Sweep, out, workers: int = 1, scheduler: str | None = None,
              progress: bool = True, max_tasks: int | None = None) -> dict:
    """Run the sweep, resuming from and saving finished rows to ``out/parts``
    (:class:`PartStore`).  Returns a summary dict; ``summary["rows"]`` holds every row
    in plan order when the sweep is complete (else None).  The tables and plots are
    written by :func:`nnbc.cli.sweep.sweep_and_write` / :func:`~nnbc.report.sweep.write_outputs`.

    ``max_tasks`` stops after that many new points (used to simulate an interruption)."""
    out = Path(out)
    store = PartStore(out)
    done = store.load()
    tasks = sw.tasks()
    todo = []
    n_skipped = 0
    for t in tasks:
        ids = _task_ids(sw, t)
        if ids is not None and all(i in done for i in ids):
            n_skipped += len(ids)
        else:
            todo.append(t)
    if max_tasks is not None:
        todo = todo[:max_tasks]
    total_runs = sum(_task_runs(sw, t) for t in todo)
    bar = _progress(total_runs, progress)
    buf, last = [], time.perf_counter()
    t0 = time.perf_counter()
    t_first, n_first = None, 0
    n_new = 0
    it = (_iter_dask(todo, scheduler) if scheduler else _iter_local(todo, workers))
    try:
        for task, rows in it:
            rows = _finalize_rows(sw, task, rows)
            buf.extend(rows)
            n_new += len(rows)
            if t_first is None:
                t_first, n_first = time.perf_counter(), n_new
            if bar is not None:
                bar.update(len(rows))
            now = time.perf_counter()
            if len(buf) >= FLUSH_ROWS or now - last > FLUSH_SECONDS:
                store.write(buf)
                buf, last = [], now
    finally:
        store.write(buf)  # keep every finished row, also on Ctrl-C
        if bar is not None:
            bar.close()
        close = getattr(it, "close", None)
        if close:
            close()
    elapsed = time.perf_counter() - t0
    summary = {"sweep": sw.source, "points": len(tasks), "new_runs": n_new,
               "skipped_runs": n_skipped, "seconds": elapsed,
               "runs_per_second": n_new / elapsed if elapsed > 0 and n_new else None,
               # after the first finished point: without worker start-up
               "steady_runs_per_second": ((n_new - n_first) / (t0 + elapsed - t_first)
                                          if t_first is not None and n_new > n_first
                                          else None),
               "workers": workers if not scheduler else None, "scheduler": scheduler}
    rows = _ordered_rows(sw, tasks, store.load())
    summary["complete"] = rows is not None
    summary["rows"] = rows
    if rows is not None:
        summary["runs"] = len(rows)
    return summary


def _task_runs(sw: Sweep, task) -> int:
    return len(_task_cases(sw, task))


def _task_cases(sw: Sweep, task) -> list[tuple]:
    """Cases of a point from the base document's tables (the swept parameters change
    values, not the set of conditions, experiments and compensators)."""
    doc = task["doc"]
    point = task["point"]
    conds = sw.select.get("conditions", list(doc["conditions"]))
    exps = sw.select.get("experiments", list(doc["experiments"]))
    comps = sw.select.get("compensators", list(doc["compensators"]))
    seeds_n = doc["simulation"]["seeds"]
    out = []
    from nnbc.compensators import COMPENSATORS

    for c in conds:
        for e in exps:
            for p in comps:
                if "seed" in point:
                    seeds = [point["seed"]]
                else:
                    cls = COMPENSATORS.get(p)
                    seeds = list(range(seeds_n)) if cls is not None and cls.stochastic else [0]
                out.extend((c, e, p, int(s)) for s in seeds)
    return out


def _task_ids(sw: Sweep, task) -> list[str]:
    return [sw.run_id(task["point"], c) for c in _task_cases(sw, task)]


def _ordered_rows(sw: Sweep, tasks, done: dict) -> list[dict] | None:
    """All rows in plan order, or None if some are missing.  A point that failed to
    build has a single error row."""
    rows = []
    for t in tasks:
        ids = _task_ids(sw, t)
        if all(i in done for i in ids):
            rows.extend(done[i] for i in ids)
            continue
        err_id = sw.run_id(t["point"], ("", "", "", -1))
        if err_id in done:
            rows.append(done[err_id])
            continue
        return None
    return rows


class _Lines:
    """tqdm's ``update``/``close`` over :class:`~nnbc.progress.Progress` (plain
    lines when stderr is not a terminal, or when tqdm is not installed)."""

    def __init__(self, total):
        from nnbc.progress import Progress

        self.p = Progress(total, "sweep", runs=total)

    def update(self, n):
        self.p.advance(n, n=n)

    def close(self):
        self.p.done()


def _progress(total, enabled):
    if not enabled or total == 0:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return _Lines(total)
    if not sys.stderr.isatty():
        return _Lines(total)
    return tqdm(total=total, unit="run", desc="sweep", file=sys.stderr, dynamic_ncols=True,
                smoothing=0.1)
