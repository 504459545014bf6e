"""The computation behind ``nnbc explore``, without any web code.

A :class:`Settings` is what the page's controls say; :func:`scenario_doc` turns it into a
scenario document (the dict of a scenario TOML file), :func:`compute` builds that scenario
with :func:`nnbc.scenario.spec.build` (every value checked, a bad one gives one
:class:`~nnbc.scenario.spec.ScenarioError` naming the key) and runs each chosen
compensator through :func:`nnbc.studies.experiments.run_seeds`, the function that
``nnbc run`` uses, so the page shows the metrics that ``nnbc run`` computes for the exported
file.  :func:`export` writes that file (and PNG figures).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Drift and fault profiles of the page: profile -> the condition keys it sets, with their
#: defaults (keys of :data:`nnbc.model.environment.KEYS`; times in s, temperatures in degC,
#: commands in command units, positions in LVDT units).
DRIFTS: dict[str, dict] = {
    "none": {},
    "creep": {"creep_rate": 0.005, "creep_start": 1.0},
    "thermal ramp": {"temperature": 40.0, "temperature_end": 130.0,
                     "temperature_ramp_start": 0.0, "temperature_ramp_end": 8.0},
    "pressure step": {"pressure": 1.0, "pressure_step": 0.8, "pressure_step_time": 4.0},
    "hysteresis": {"hysteresis": 0.03},
    "sensor dropout": {"dropout_start": 2.0, "dropout_ms": 20.0, "dropout_period": 0.0},
    "measurement spike": {"spike_time": 2.5, "spike_amplitude": 0.5, "spike_samples": 1},
    "command saturation": {"u_min": 0.2, "u_max": 1.2},
    "LVDT quantisation": {"quantization": 0.001},
}

#: Metrics shown in the table, in this order: (key, label).
TABLE_METRICS = (
    ("iae", "IAE [LVDT units · s]"),
    ("sse_mean", "steady-state error, mean of plateaus [LVDT units]"),
    ("sse_pos", "steady-state error, positive plateaus [LVDT units]"),
    ("sse_neg", "steady-state error, negative plateaus [LVDT units]"),
    ("sse_zero", "steady-state error, zero plateaus [LVDT units]"),
    ("overshoot_pct", "overshoot [%] (worst jump)"),
    ("tv_command", "command total variation [command units]"),
    ("rms_command", "RMS command [command units]"),
    ("a_hat", "effective lower edge a_hat, median u - r at small r < 0 [command units]"),
    ("b_hat", "effective upper edge b_hat, median u - r at small r > 0 [command units]"),
    ("null_bias_hat", "effective null bias (a_hat + b_hat)/2, from the command [command units]"),
)

#: Metrics also shown as their worst over the compared shifts.
SHIFT_METRICS = (("iae", "IAE [LVDT units · s]"),
                 ("sse_mean", "steady-state error, mean of plateaus [LVDT units]"))

CONDITION = "explore"
EXPERIMENT = "explore"
#: At most this many extra true-zone shifts compared with the main condition.
MAX_SHIFTS = 4
#: Longest run the page simulates [s]; and most samples logged per run (longer runs are
#: logged every ``simulation.decimate``-th sample, written into the exported file too, so
#: that ``nnbc run`` computes the same step metrics; integral metrics are exact anyway).
MAX_DURATION = 120.0
MAX_LOGGED = 200_000
#: Samples per plotted line: at most twice this many (min/max envelope of equal buckets).
PLOT_BUCKETS = 1000


@dataclass
class Settings:
    """The page's controls.  Values are plain Python values as a scenario file holds them
    (the ``*_options`` dicts may hold strings the user typed; :func:`parse_value` turns
    text into numbers)."""

    kind: str = "pulse"
    duration: float = 8.0
    ref_options: dict = field(default_factory=dict)
    width: float | None = None  # dead-zone width of plant and model; None: the paper's
    centre: float | None = None  # dead-zone centre of plant and model; None: the paper's
    offset: float = 0.0
    width_scale: float = 1.0  # true zone width / identified width (condition width_scale)
    noise_std: float = 0.0
    drift: str = "none"
    drift_options: dict = field(default_factory=dict)
    fc: float = 5.0
    pm: float = 60.0
    compensators: dict = field(default_factory=lambda: {"constant-bias": {},
                                                        "nn-tracking-sigma": {}})
    seed: int = 0
    #: further true-zone shifts (offsets [command units]) run with the same settings and
    #: overlaid: does a tuning hold when the zone drifts?
    shifts: tuple = ()

    def copy(self) -> "Settings":
        """A deep copy (the option dicts are copied too)."""
        return dataclasses.replace(self, ref_options=dict(self.ref_options),
                                   shifts=tuple(self.shifts),
                                   drift_options=dict(self.drift_options),
                                   compensators={k: dict(v) for k, v in
                                                 self.compensators.items()})


def parse_value(text):
    """A control's text as a scenario value: ``""`` -> ``None`` (not set), integers and
    decimal numbers as ``int``/``float``, ``true``/``false`` as ``bool``, anything else as
    the string itself (the scenario check then names the key if that is the wrong type).
    Non-string values are returned unchanged."""
    if not isinstance(text, str):
        return text
    s = text.strip()
    if s == "":
        return None
    low = s.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return s


def _clean(opts: dict) -> dict:
    out = {}
    for k, v in opts.items():
        v = parse_value(v)
        if v is not None:
            out[k] = v
    return out


def scenario_doc(s: Settings) -> dict:
    """The scenario document (TOML-ready dict) of the settings ``s``: one condition, one
    experiment, the chosen compensators, ``seeds = seed + 1`` (``nnbc run`` then runs
    seeds 0..seed; the page shows seed ``seed``)."""
    from nnbc.model import plant as _plant

    if isinstance(s.seed, bool) or not isinstance(s.seed, int) or s.seed < 0:
        raise _error(f"seed: must be an integer >= 0, got {s.seed!r}")
    doc: dict = {"name": "explore",
                 "description": "exported by nnbc explore",
                 "simulation": {"seeds": s.seed + 1}}
    plant: dict = {"model": "paper"}
    if s.width is not None or s.centre is not None:
        c = 0.5 * (_plant.DZ_A + _plant.DZ_B) if s.centre is None else _num(s.centre,
                                                                            "plant.centre")
        w = _plant.DZ_B - _plant.DZ_A if s.width is None else _num(s.width, "plant.width")
        plant["a"], plant["b"] = c - 0.5 * w, c + 0.5 * w
    doc["plant"] = plant
    doc["controller"] = {"fc": s.fc, "pm": s.pm}
    cond: dict = {"offset": s.offset}
    if s.width_scale != 1.0:
        cond["width_scale"] = s.width_scale
    if s.noise_std:
        cond["noise_std"] = s.noise_std
    if s.drift not in DRIFTS:
        raise _error(f"drift: unknown profile {s.drift!r} (known: {', '.join(DRIFTS)})")
    cond.update(_clean({k: v for k, v in s.drift_options.items() if k in DRIFTS[s.drift]}))
    doc["conditions"] = {CONDITION: cond}
    for v in shift_values(s.shifts):
        doc["conditions"][shift_condition(v)] = {**cond, "offset": v}
    if isinstance(s.duration, (int, float)) and not isinstance(s.duration, bool) and \
            math.isfinite(s.duration) and s.duration > MAX_DURATION:
        raise _error(f"experiments.{EXPERIMENT}.duration: at most {MAX_DURATION:g} s in the "
                     f"page (longer runs: export and use nnbc run), got {s.duration}")
    n = int(round(s.duration / _plant.TS)) if isinstance(s.duration, (int, float)) and \
        math.isfinite(s.duration) else 0
    if n > MAX_LOGGED:
        doc["simulation"]["decimate"] = -(-n // MAX_LOGGED)
    exp = {"kind": s.kind, "duration": s.duration}
    exp.update(_clean(s.ref_options))
    doc["experiments"] = {EXPERIMENT: exp}
    if not s.compensators:
        raise _error("compensators: choose at least one")
    doc["compensators"] = {name: _clean(opts) for name, opts in s.compensators.items()}
    return doc


def shift_condition(offset: float) -> str:
    """The condition name of a compared shift (``explore-shift+0.05``)."""
    return f"{CONDITION}-shift{offset:+g}"


def shift_values(shifts) -> list[float]:
    """The compared shifts, checked: finite numbers, at most :data:`MAX_SHIFTS`, each
    once, in the order given."""
    vals = [parse_value(v) for v in shifts]
    vals = [v for v in vals if v is not None]
    if len(vals) > MAX_SHIFTS:
        raise _error(f"compare shifts: at most {MAX_SHIFTS}, got {len(vals)}")
    out = []
    for v in vals:
        v = _num(v, "compare shifts")
        if v not in out:
            out.append(v)
    return out


def settings_from_scenario(path) -> Settings:
    """Start the page from a scenario file: its first condition and experiment and all
    its compensators (seed 0).  What the page cannot show (a model file, an explicit
    K/fz/fp lead, condition keys outside the drift profiles) is a ``ScenarioError``
    naming the file and the key."""
    from nnbc.scenario.spec import DEFAULTS, ScenarioError, load

    scn = load(path)
    src = scn.source
    doc = scn.doc
    pl = doc.get("plant", {})
    if pl.get("model", "paper") != "paper":
        raise ScenarioError("the page runs the paper's model only", source=src, key="plant.model")
    for k in ("deadzone_form", "ts", "u_min", "u_max"):
        if k in pl and pl[k] != DEFAULTS["plant"].get(k):
            raise ScenarioError("not adjustable in the page", source=src, key=f"plant.{k}")
    ctrl = doc.get("controller", {})
    for k in ("K", "fz", "fp"):
        if k in ctrl:
            raise ScenarioError("the page designs the lead from fc "
                                "and pm", source=src, key=f"controller.{k}")
    cname, cond = next(iter(doc["conditions"].items()))
    # conditions written by the page's own export: the compared shifts
    shifts = tuple(c["offset"] for n, c in doc["conditions"].items()
                   if n.startswith(f"{CONDITION}-shift") and "offset" in c)
    cond = dict(cond)
    offset = float(cond.pop("offset", 0.0))
    width_scale = float(cond.pop("width_scale", 1.0))
    noise = float(cond.pop("noise_std", scn.noise_std))  # the condition's replaces the plant's
    drift = "none"
    if cond:
        fits = [p for p, keys in DRIFTS.items() if set(cond) <= set(keys) and keys]
        if not fits:
            bad = sorted(set(cond) - set().union(*[set(k) for k in DRIFTS.values()]))
            key = bad[0] if bad else sorted(cond)[0]
            raise ScenarioError(f"not adjustable in the "
                                f"page (drift profiles: {', '.join(DRIFTS)})",
                                source=src, key=f"conditions.{cname}.{key}")
        drift = fits[0]
    exp = next(iter(scn.experiments.values()))  # options checked, csv paths resolved
    kind, duration = exp.kind, exp.duration
    a, b = scn.plant.edges
    return Settings(kind=kind, duration=duration, ref_options=dict(exp.options), width=b - a,
                    centre=0.5 * (a + b), offset=offset, width_scale=width_scale,
                    noise_std=noise, drift=drift,
                    drift_options=cond, fc=float(ctrl.get("fc", 5.0)),
                    pm=float(ctrl.get("pm", 60.0)),
                    compensators={k: dict(v) for k, v in doc["compensators"].items()},
                    seed=0, shifts=shifts)


def _error(msg):
    from nnbc.scenario.spec import ScenarioError

    return ScenarioError(msg, source="<page>")


def _num(v, key):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _error(f"{key}: expected a finite number, got {v!r}")
    return float(v)


def build_scenario(s: Settings):
    """Validate the settings and build the :class:`~nnbc.scenario.spec.Scenario`."""
    from nnbc.scenario.spec import build

    return build(scenario_doc(s), source="<page>")


@dataclass
class Run:
    """What one compensator gave: the full result and its plotted, decimated traces."""

    name: str
    seed: int
    result: object  # SimResult
    estimates: dict
    traces: dict  # name -> (x, y) arrays, decimated
    #: the compared shifts: offset -> (SimResult, decimated error trace (x, y))
    shifted: dict = field(default_factory=dict)


@dataclass
class Outcome:
    """The page's state after a computation."""

    settings: Settings
    scenario: object
    runs: dict  # compensator name -> Run
    margins: dict
    bode: dict  # f [Hz], and per system magnitude [dB] and phase [deg]
    true_edges: tuple  # (a, b) of the true zone at the end of the run
    bias0: float  # identified zone centre
    ss_band: float  # constant-bias worst steady-state error (b - a)/2/K
    elapsed: float  # seconds: build + simulate + decimate


def edge_estimates(res, band: float) -> dict:
    """Edge and null-bias estimates of a compensator from its run: the compensator's
    offset ``u - r`` averaged (median) over the second half of the run where the lead
    output ``r`` is small and positive (``0 < r < band``: ``b_hat``) or small and negative
    (``a_hat``).  The exact inverse of the zone ``[a, b]`` has ``u - r = b`` for ``r > 0``
    and ``a`` for ``r < 0``; a constant bias ``c`` gives ``a_hat = b_hat = c``.  ``None``
    where the run has no such samples."""
    n = len(res.t)
    if n == 0:
        return {"a_hat": None, "b_hat": None, "null_bias_hat": None}
    half = slice(n // 2, n)
    r = res.r[half]
    d = res.u[half] - r
    out = {}
    for key, sel in (("b_hat", (r > 0) & (r < band)), ("a_hat", (r < 0) & (r > -band))):
        out[key] = float(np.median(d[sel])) if np.any(sel) else None
    out["null_bias_hat"] = (0.5 * (out["a_hat"] + out["b_hat"])
                            if out["a_hat"] is not None and out["b_hat"] is not None else None)
    return out


def _bode(plant, lead, n: int = 400) -> dict:
    P = plant.linearize()
    C = lead.tf(plant.ts)
    f = np.logspace(-1, np.log10(0.45 / plant.ts), n)
    z = np.exp(2j * np.pi * f * plant.ts)
    out = {"f": f}
    for key, sys in (("plant", P), ("lead", C), ("loop", C * P)):
        h = np.asarray(sys(z)).ravel()
        out[key + "_db"] = 20 * np.log10(np.abs(h))
        out[key + "_deg"] = np.degrees(np.unwrap(np.angle(h)))
    return out


def compute(s: Settings, cache: dict | None = None) -> Outcome:
    """Build the scenario of ``s`` and run every chosen compensator (seed ``s.seed`` for
    the stochastic ones, 0 for the others, as ``nnbc run`` does).  Raises
    :class:`~nnbc.scenario.spec.ScenarioError` (a ``ValueError``) for bad settings.

    ``cache``: a dict kept between calls; the margins and Bode data are reused while the
    plant and the lead do not change."""
    from nnbc.model.lead import margins
    from nnbc.report.plots import envelope
    from nnbc.studies.experiments import run_seeds

    t0 = time.perf_counter()
    s = s.copy()
    scn = build_scenario(s)
    key = (scn.plant.input_params, scn.lead.K, scn.lead.wz, scn.lead.wp)
    cache = {} if cache is None else cache
    if cache.get("key") != key:
        cache.clear()
        cache.update(key=key, margins=margins(scn.plant, scn.lead),
                     bode=_bode(scn.plant, scn.lead))
    a0, b0 = scn.plant.edges
    t_grid, _ = scn.experiments[EXPERIMENT].reference(scn.plant.ts)
    ta, tb = scn.conditions[CONDITION].edges(scn.plant, t_grid)
    ta_end = float(np.atleast_1d(ta)[-1])
    tb_end = float(np.atleast_1d(tb)[-1])
    runs = {}
    shifts = shift_values(s.shifts)  # checked by build_scenario above
    for name, comp in scn.compensators.items():
        seed = scn.seeds_for(comp)[-1]
        res = run_seeds(scn, CONDITION, EXPERIMENT, name, [seed])[0]
        est = edge_estimates(res, band=0.5 * (b0 - a0))
        c0 = scn.plant.null_bias
        tr = {key: envelope(res.t, v, PLOT_BUCKETS) for key, v in
              (("y", res.y), ("e", res.error), ("u", res.u))}
        tr["ref"] = envelope(res.t, res.ref, PLOT_BUCKETS)
        half = slice(len(res.t) // 2, len(res.t))
        x = res.u[half] - c0
        y = res.u[half] - res.r[half] - c0
        step = max(1, len(x) // 3000)
        tr["inverse"] = (x[::step], y[::step])
        shifted = {}
        for v in shifts:
            rv = run_seeds(scn, shift_condition(v), EXPERIMENT, name, [seed])[0]
            shifted[v] = (rv, envelope(rv.t, rv.error, PLOT_BUCKETS))
        runs[name] = Run(name, seed, res, est, tr, shifted)
    return Outcome(settings=s, scenario=scn, runs=runs, margins=cache["margins"],
                   bode=cache["bode"], true_edges=(ta_end, tb_end), bias0=scn.plant.null_bias,
                   ss_band=0.5 * (b0 - a0) / scn.lead.K,
                   elapsed=time.perf_counter() - t0)


def metric_rows(out: Outcome) -> dict:
    """The metrics table: ``{"metric": labels, <compensator>: formatted values...}`` plus
    the true values of the estimated quantities in the column ``true``."""
    cols: dict = {"metric": [lab for _, lab in TABLE_METRICS]}
    a, b = out.true_edges
    truth = {"a_hat": a, "b_hat": b, "null_bias_hat": 0.5 * (a + b)}
    for name, run in out.runs.items():
        vals = {**run.result.metrics, **run.estimates}
        col = [_fmt(vals.get(k)) for k, _ in TABLE_METRICS]
        if run.result.diverged:
            col = [f"diverged at {run.result.fault_time:.3g} s"] + col[1:]
        cols[name] = col
    cols["true"] = [_fmt(truth.get(k)) for k, _ in TABLE_METRICS]
    shifts = shift_values(out.settings.shifts)
    if shifts:  # the compared shifts: each metric's worst over them (with the main one)
        where = ", ".join(f"{v:+g}" for v in [out.settings.offset, *shifts])
        for key, lab in SHIFT_METRICS:
            cols["metric"].append(f"{lab}, worst of offsets {where}")
            for name, run in out.runs.items():
                vals = [run.result.metrics.get(key)] + [r.metrics.get(key) for r, _ in
                                                         run.shifted.values()]
                bad = any(r.diverged for r, _ in run.shifted.values()) or run.result.diverged
                vals = [v for v in vals if v is not None]
                cols[name].append("diverged" if bad else _fmt(max(vals) if vals else None))
            cols["true"].append("-")
    return cols


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return f"{v:.4g}"


def scenario_toml(s: Settings) -> str:
    """The scenario file of the settings: checked with ``build``, then written with
    ``tomli_w``; reading it back gives the same document."""
    import tomllib

    from nnbc.scenario.spec import build

    doc = scenario_doc(s)
    build(doc, source="<page>")
    text = toml_text(doc, s.seed)
    if tomllib.loads(text) != doc:  # pragma: no cover - tomli_w round trip
        raise AssertionError("scenario TOML does not read back as written")
    return text


def toml_text(doc: dict, seed: int = 0) -> str:
    """The scenario document as TOML text (``tomli_w``), with a header comment."""
    import tomli_w

    return ("# Scenario exported by `nnbc explore`; run it with `nnbc run FILE`.\n"
            f"# The page showed seed {seed} of the stochastic compensators.\n"
            + tomli_w.dumps(doc))


def export(out: Outcome, folder) -> list[Path]:
    """Write ``scenario.toml`` and the figures (``response.png``, ``bode.png``,
    ``inverse.png``, matplotlib) of the outcome into ``folder``, each file atomically."""
    from nnbc.fileio import atomic_write_text
    from nnbc.report.plots import bode_figure, experiment_figure, learned_compensation_figure

    folder = Path(folder)
    text = scenario_toml(out.settings)
    folder.mkdir(parents=True, exist_ok=True)
    files = [folder / "scenario.toml", folder / "response.png", folder / "bode.png",
             folder / "inverse.png"]
    atomic_write_text(files[0], text)
    results = [r.result for r in out.runs.values()]
    experiment_figure(results, files[1], title=f"{out.settings.kind}, seed {out.settings.seed}")
    bode_figure(out.scenario.plant, out.scenario.lead, files[2],
                spec=(out.settings.fc, out.settings.pm))
    a, b = out.true_edges
    entries = [{"label": name, "w": run.traces["inverse"][0], "wnn": run.traces["inverse"][1],
                "a": a, "b": b, "c": out.bias0} for name, run in out.runs.items()]
    learned_compensation_figure(entries, files[3], title="compensation against command")
    return files
