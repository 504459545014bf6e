"""NN-specific parts of the report: the paper's Fig. 5 / Fig. 6 comparisons, the learned
compensation against the true modified inverse, the sign diagnosis of law (15), the
targets table and the 60 s repeated-pulse divergence check.

:func:`nn_sections` writes the figures into the output folder and returns markdown
sections for :func:`report.write_outputs` (``extra_sections``).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from nnbc.compensators.base import Context
from nnbc.compensators.nn import NNPaper
from nnbc.kernels.nn import layout
from nnbc.kernels.zone import KIND_ZONE
from nnbc.report.fmt import err, num
from nnbc.sim.signals import make_reference, time_grid
from nnbc.sim.simulate import simulate

BEST = "nn-tracking"
#: nn-tracking with constant leakage: the long-horizon fix (docs/robustness.md)
SIGMA = "nn-tracking-sigma"


def best_nn(results, scn) -> str:
    """The variant of the paper's NN (eqs. 9-16: ``NNPaper`` and its corrections) with the
    lowest pulse steady-state error, mean over conditions and seeds (the figures and the
    targets table show it; ``BEST`` if none ran).  ``nn-zone`` is another network, not a
    variant of the paper's: it is shown beside it."""
    scores = {}
    for name, comp in scn.compensators.items():
        if not isinstance(comp, NNPaper):
            continue
        vals = [_mean(results, c, "pulse", name, "sse_mean")[0] for c in scn.conditions]
        if vals and all(v is not None for v in vals):
            scores[name] = float(np.mean(vals))
    return min(scores, key=scores.get) if scores else BEST
PAPER = "nn-paper"
BASE = "constant-bias"
ORACLE = "oracle-inverse"


def _pick(results, cond, ref, comp, seed=0):
    for r in results:
        m = r.meta
        if (m["condition"] == cond and m["reference"] == ref and m["compensator"] == comp
                and m["seed"] == seed):
            return r
    return None


def _mean(results, cond, ref, comp, key):
    vals = [r.metrics.get(key) for r in results
            if r.meta["condition"] == cond and r.meta["reference"] == ref
            and r.meta["compensator"] == comp and not r.diverged]
    vals = [v for v in vals if v is not None]
    return (float(np.mean(vals)), len(vals)) if vals else (None, 0)


def paper_figures(results, scn, out: Path, jobs: list) -> list[str]:
    """Fig. 5 (pulse) and Fig. 6 (sine): constant bias vs the NN compensators (the
    drawing is appended to ``jobs``, see :func:`parallel.run_jobs`)."""
    md = ["## Paper Fig. 5 / Fig. 6: constant bias vs NN bias compensator", "",
          "Reference and positions, error, EHSV command and compensation u - r (for the NN "
          "variants c + w_NN, c = 0.6946 the kept constant bias); representative seed 0.", ""]
    # the paper's comparison, its best corrected variant, and the zone-learning network
    order = list(dict.fromkeys([BASE, PAPER, best_nn(results, scn)]
                               + [n for n in scn.compensators
                                  if scn.compensators[n].kind == KIND_ZONE]))
    for ename, fig in (("pulse", "fig5"), ("sine", "fig6")):
        if ename not in scn.experiments:
            continue
        for cname in scn.conditions:
            reps = [r for r in (_pick(results, cname, ename, c) for c in order) if r]
            if len(reps) < 2:
                continue
            fname = f"{fig}_{ename}_{cname}.png"
            jobs.append(("nnbc.report.plots", "experiment_png", (reps, out / fname),
                         {"order": order, "units": scn.units,
                          "title": f"{fig.upper()}-style: {ename}, condition {cname}"}))
            md += [f"![{fig} {cname}]({fname})", ""]
    return md


def learned_figure(results, scn, out: Path, jobs: list) -> list[str]:
    if "pulse" not in scn.experiments:
        return []
    entries = []
    a0, b0 = scn.plant.edges
    best = best_nn(results, scn)
    for comp, cname in [(best, c) for c in scn.conditions] + [(PAPER, "nominal")]:
        res = _pick(results, cname, "pulse", comp)
        if res is None or cname not in scn.conditions:
            continue
        c = scn.compensators[comp].bias_value(Context(scn.plant, scn.lead, scn.plant.ts))
        keep = res.t >= res.t[-1] - 4.0
        wnn = res.diag[keep, 0] - c
        w = res.r[keep] + wnn
        off = scn.conditions[cname].offset
        entries.append({"label": f"{comp}, {cname}", "w": w, "wnn": wnn, "a": a0 + off,
                        "b": b0 + off, "c": c, "compensator": comp})
    if not entries:
        return []
    jobs.append(("nnbc.report.plots", "learned_png",
                 (entries, out / "learned_compensation.png"),
                 {"title": "Learned compensation vs the true modified inverse (pulse, seed 0)",
                  "units": scn.units}))
    return ["## Learned compensation w_NN against w", "",
            "w_NN (relative to the kept constant bias) against NN2's input w = r + w_NN over "
            "the last 4 s of the pulse run, with the true modified inverse of eq. (7) for "
            "the shifted zone. Only the neighbourhood of w = 0 matters for the steady state: "
            "there the learned value must equal b - c (w > 0) or a - c (w < 0).", "",
            "![learned compensation](learned_compensation.png)", ""]


def pulse_train(duration: float, ts: float, period: float = 8.0):
    t = time_grid(duration, ts)
    return t, make_reference(t, "pulse", {"amplitude": 1.0, "period": period})


def trace_run(scn, comp, ref, edges, seed=0, chunk=1000):
    """Run with the weight norms sampled every ``chunk`` samples."""
    lay = layout(comp.n1, comp.n2)
    tw, nW, nWi = [], [], []

    def hook(k, cs):
        tw.append(k * scn.plant.ts)
        nW.append(float(np.linalg.norm(cs[lay["W"]:lay["Wi"]])))
        nWi.append(float(np.linalg.norm(cs[lay["Wi"]:lay["tail"]])))

    res = simulate(scn.plant, scn.lead, comp, ref, edges=edges, seed=seed, chunk=chunk,
                   on_chunk=hook, decim=10)
    return res, np.array(tw), np.array(nW), np.array(nWi)


def diagnosis(scn, out: Path, duration: float = 60.0) -> list[str]:
    """Sign diagnosis of law (15): nn-paper (tau_hat = W^T sigma) vs nn-sat."""
    from nnbc.compensators.nn import NNSat
    from nnbc.report.plots import weight_trace_figure

    t, ref = pulse_train(duration, scn.plant.ts)
    a0, b0 = scn.plant.edges
    traces, rows = [], []
    for comp in (NNPaper(), NNSat()):
        res, tw, nW, nWi = trace_run(scn, comp, ref, (a0, b0))
        E = res.r - res.diag[:, 1]
        first = np.abs(E[res.t < 8.0])
        last = np.abs(E[res.t >= res.t[-1] - 8.0])
        dv = (f"diverged at {res.fault_time:.3g} s ({res.cause})" if res.diverged
              else "no")
        rows.append(f"| {comp.name} | {err(float(np.sqrt(np.mean(first**2))), 4)} | "
                    f"{err(float(np.sqrt(np.mean(last**2))), 4)} | {num(nW[0])} | "
                    f"{num(nW.max())} | {num(nWi.max())} | {dv} |")
        traces.append({"label": f"{comp.name}, nominal, seed 0", "t": res.t, "r": res.r,
                       "tau_hat": res.diag[:, 1], "tw": tw, "W": nW, "Wi": nWi})
    weight_trace_figure(traces, out / "diagnosis_weights.png",
                        title=f"Law (15) sign diagnosis, {duration:g} s repeated pulse")
    return ["## Diagnosis of the printed tuning laws", "",
            "With tau_hat = W^T sigma, law (15) dW/dt = -S sigma E - k1 S W with "
            "E = r - tau_hat is gradient *ascent* on E^2/2 (dE/dW = -sigma): along the "
            "law dE/dt = +S |sigma|^2 E + ..., so |E| grows and tau_hat runs away from r. "
            "With NN1 modelling the saturation part, tau_hat = x - W^T sigma (`nn-sat`), "
            "the same law is gradient descent and E is driven to zero. Neither E carries "
            "information about the true dead zone (tau is never measured), so neither "
            "variant can learn the inverse: see the table of results.", "",
            "| variant | RMS E, first 8 s | RMS E, last 8 s | ‖W‖ at start | max ‖W‖ | "
            "max ‖Wi‖ | diverged |", "|---|---|---|---|---|---|---|", *rows, "",
            "![diagnosis](diagnosis_weights.png)", ""]


def targets_table(results, scn) -> list[str]:
    """The targets for the best NN variant, against the baselines."""
    if "pulse" not in scn.experiments:
        return []
    best = best_nn(results, scn)
    lines = ["## Targets (best variant of the paper's NN: `%s`, lowest mean pulse sse; "
             "nn-zone, the zone-learning network, is a separate design: its rows are "
             "among the others)" % best, "",
             "Mean over seeds of the pulse steady-state error (sse_mean) and IAE; target: "
             "sse at most 1/5 of constant-bias, IAE within 1.5x of oracle-inverse.", "",
             "| condition | compensator | seeds | sse_mean | sse / constant-bias | IAE | "
             "IAE / oracle |", "|---|---|---|---|---|---|---|"]
    for cname in scn.conditions:
        base, _ = _mean(results, cname, "pulse", BASE, "sse_mean")
        orc, _ = _mean(results, cname, "pulse", ORACLE, "iae")
        for comp in scn.compensators:
            sse, n = _mean(results, cname, "pulse", comp, "sse_mean")
            iae, _ = _mean(results, cname, "pulse", comp, "iae")
            if sse is None:
                lines.append(f"| {cname} | {comp} | 0 | - | - | - | - |")
                continue
            rs = num(sse / base) if base else "-"
            ri = num(iae / orc) if orc else "-"
            mark = " **(best paper-NN variant)**" if comp == best else ""
            lines.append(f"| {cname} | {comp}{mark} | {n} | {err(sse)} | {rs} | {err(iae, 4)} | "
                         f"{ri} |")
    return lines + [""]


def _long_task(task):
    """The runs of one compensator of the divergence check, for its conditions and every
    seed, in lanes (:mod:`nnbc.lanes`; the conditions differ only in the zone edges), in a
    worker initialised by :func:`experiments.init_worker` (the pulse train is built once
    per worker).  Returns the runs' summaries, condition by condition."""
    from nnbc.parallel import get_state, set_state
    from nnbc.sim.simulate import simulate_sets

    comp_name, cnames, seeds, duration = task
    scn = get_state("scenario")
    key = f"pulse_train_{duration!r}"
    if get_state(key) is None:
        set_state(**{key: pulse_train(duration, scn.plant.ts)})
    t, ref = get_state(key)
    # every input of each condition (noise, quantisation, hysteresis, saturation, dropout,
    # spikes), not only its zone edges; conditions that differ only in the edges share
    # one call (the check used to apply the edges alone)
    from nnbc.studies.experiments import _same_inputs

    kws = [scn.conditions[c].inputs(scn.plant, t, scn.noise_std, scn.u_limits)[0]
           for c in cnames]
    out = [None] * len(cnames)
    todo = list(range(len(cnames)))
    while todo:
        batch = [i for i in todo if _same_inputs(kws[todo[0]], kws[i])]
        todo = [i for i in todo if i not in batch]
        kw = dict(kws[batch[0]])
        kw.pop("edges")
        sets = [{"ref": ref, "edges": kws[i]["edges"], "seeds": seeds,
                 "metas": [{"seed": s} for s in seeds]} for i in batch]
        for i, rs in zip(batch, simulate_sets(scn.plant, scn.lead, scn.compensators[comp_name],
                                              sets, decim=50, **kw), strict=True):
            out[i] = rs
    return [r.summary() for rs in out for r in rs]


def long_plan(scn, seeds: int | None = None, duration: float = 60.0, plan=None):
    """``(plan, seeds, jobs)`` of the divergence check on a ``duration`` s repeated pulse
    train (period 8 s): one deferred call per compensator (consecutive entries of the
    plan; all their conditions and seeds), for :func:`parallel.run_jobs` on a pool
    initialised with :func:`experiments.init_worker`."""
    seeds = scn.seeds if seeds is None else seeds
    plan = plan or ([(BEST, c) for c in scn.conditions] + [(SIGMA, c) for c in scn.conditions]
                    + [(PAPER, "nominal")])
    plan = [(c, n) for c, n in plan if c in scn.compensators and n in scn.conditions]
    jobs = []
    for comp, cname in plan:
        if jobs and jobs[-1][2][0][0] == comp:
            jobs[-1][2][0][1].append(cname)
        else:
            jobs.append(("nnbc.report.nn", "_long_task",
                         ((comp, [cname], list(range(seeds)), duration),), {}))
    return plan, seeds, jobs


def long_summary(plan, seeds, duration, results, elapsed) -> tuple[list[str], list[dict]]:
    """Markdown table and records of the divergence check from its runs (plan order)."""
    done = iter([r for group in results for r in group])
    recs = []
    comps = list(dict.fromkeys(c for c, _ in plan))
    lines = [f"## Divergence check: {duration:g} s repeated pulse train, {seeds} seeds", "",
             f"The 8 s experiments above end before a slow drift of the weights shows: "
             f"this check runs {', '.join(f'`{c}`' for c in comps)} (the conditions "
             f"below) for {duration:g} s. A law that keeps its 8 s runs (0 diverged in the "
             "table above) can still diverge here; compensators not listed are not "
             "checked here (docs/robustness.md has 10-minute flights of the others).", "",
             "| compensator | condition | runs | diverged | cause: divergence times [s] | "
             "mean sse_mean | max sse_mean | mean IAE |", "|---|---|---|---|---|---|---|---|"]

    for comp_name, cname in plan:
        res_list = [next(done) for _ in range(seeds)]
        div = [r for r in res_list if r.diverged]
        ok = [r for r in res_list if not r.diverged]
        sse = [r.metrics["sse_mean"] for r in ok if r.metrics.get("sse_mean") is not None]
        iae = [r.metrics["iae"] for r in ok]
        by_cause: dict = {}
        for r in div:
            by_cause.setdefault(r.cause, []).append(r.fault_time)
        causes = "; ".join(f"{c}: " + ", ".join(num(x) for x in sorted(ts))
                           for c, ts in sorted(by_cause.items()))
        lines.append(f"| {comp_name} | {cname} | {len(res_list)} | {len(div)} | "
                     f"{causes or '-'} | {err(float(np.mean(sse)) if sse else None)} | "
                     f"{err(float(np.max(sse)) if sse else None)} | "
                     f"{err(float(np.mean(iae)) if iae else None, 4)} |")
        for r in res_list:
            recs.append({"compensator": comp_name, "condition": cname, "seed": r.meta["seed"],
                         "diverged": r.diverged, "fault_time": r.fault_time,
                         "cause": r.cause, **r.metrics})
    lines += ["", f"({len(recs)} runs of {duration:g} s, {elapsed:.1f} s wall time with the "
                  "figures drawn alongside.)", ""]
    return lines, recs


def long_check(scn, seeds: int | None = None, duration: float = 60.0, plan=None, pool=None):
    """The divergence check on its own: ``(markdown lines, records)``."""
    from nnbc.parallel import Pool, run_jobs
    from nnbc.studies.experiments import init_worker

    plan, seeds, jobs = long_plan(scn, seeds, duration, plan)
    t0 = time.perf_counter()
    res = run_jobs(jobs, pool or Pool(1, init_worker, (scn,)))
    return long_summary(plan, seeds, duration, res, time.perf_counter() - t0)


def nn_sections(results, scn, out_dir, long: bool = True, pool=None) -> list[str]:
    """Figures and markdown of the NN comparison (only if the scenario has NN variants)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not any(isinstance(c, NNPaper) for c in scn.compensators.values()):
        return []
    from nnbc.parallel import run_jobs

    jobs = []
    md = targets_table(results, scn)
    if PAPER in scn.compensators and BASE in scn.compensators:
        md += paper_figures(results, scn, out, jobs)
    if PAPER in scn.compensators:
        md += learned_figure(results, scn, out, jobs)
    i_diag = len(jobs)
    jobs.append(("nnbc.report.nn", "diagnosis", (scn, out), {}))
    plan, seeds, long_jobs = long_plan(scn) if long else ([], 0, [])
    t0 = time.perf_counter()
    # everything at once: the pool draws figures while it runs the long check
    done = run_jobs(long_jobs + jobs, pool)
    md += done[len(long_jobs) + i_diag]
    if long:
        lines, recs = long_summary(plan, seeds, 60.0, done[:len(long_jobs)],
                                   time.perf_counter() - t0)
        md += lines
        from nnbc.fileio import atomic_write_text, to_json
        from nnbc.sim.results import clean_value as _clean

        atomic_write_text(out / "long_check.json", to_json(
            [{k: _clean(v) for k, v in r.items()} for r in recs], indent=1) + "\n")
    return ["\n".join(md)]
