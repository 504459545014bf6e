"""Scenario files (TOML): what to simulate.

A scenario names the plant, the lead design, the *conditions* (how the true plant differs
from the identified one), the *experiments* (references) and the *compensators*; a run is
every condition x experiment x compensator (x seed, for the stochastic compensators).
``scenarios/paper.toml`` spells out every default below, with comments.

Every key is checked: unknown keys, wrong types, non-finite numbers, ``a >= b``,
``ts <= 0``, a reference the plant cannot follow and an unstable loop give a
:class:`ScenarioError` naming the file and the key.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nnbc.compensators import BUILT_IN, make_compensator
from nnbc.compensators.base import Compensator
from nnbc.errors import InputError
from nnbc.model import environment as _env
from nnbc.model import plant as _plant
from nnbc.model.lead import Lead, design_lead, loop_check
from nnbc.scenario import budget as _budget
from nnbc.scenario import units as _units
from nnbc.scenario.conditions import CONDITION_KEYS, Condition, check_value
from nnbc.scenario.references import REFERENCES, make_reference, time_grid


class ScenarioError(InputError):
    """A scenario that cannot be run: ``source`` is the file, ``key`` the dotted key
    (``experiments.pulse.pos_end``; None for the file as a whole), and the message reads
    ``"<source>: <key>: <reason>"``."""


def _located(exc: ValueError, src: str, prefix: str | None = None) -> ScenarioError:
    """A lower layer's error as a :class:`ScenarioError` of the file ``src``: an
    :class:`InputError`'s key gets ``prefix`` in front; any other error's text becomes the
    reason, with ``prefix`` as the key."""
    if isinstance(exc, InputError):
        return ScenarioError(exc.reason, source=exc.source or src,
                             key=exc.prefixed_key(prefix), text=exc.text)
    return ScenarioError(str(exc), source=src, key=prefix)


#: The built-in defaults: the paper's experiments.  ``scenarios/paper.toml`` is the same,
#: commented (a test checks that they agree).
DEFAULTS: dict = {
    "name": "paper",
    "simulation": {"seeds": 20, "decimate": 1},
    "plant": {"model": "paper", "deadzone_form": "continuous", "ts": _plant.TS,
              "a": _plant.DZ_A, "b": _plant.DZ_B, "noise_std": 0.0},
    "controller": {"fc": 5.0, "pm": 60.0},
    "conditions": {
        "nominal": {"offset": 0.0},
        "bias-offset-plus": {"offset": 0.05},
        "bias-offset-minus": {"offset": -0.05},
    },
    "experiments": {
        "pulse": {"kind": "pulse", "duration": 8.0, "amplitude": 1.0, "pos_start": 1.0,
                  "pos_end": 3.0, "neg_start": 5.0, "neg_end": 7.0},
        "sine": {"kind": "sine", "duration": 8.0, "amplitude": 1.0, "frequency": 0.5},
    },
    # every built-in compensator with its defaults, in the registry's order
    "compensators": {c.name: {} for c in BUILT_IN},
}

_SECTIONS = {"name", "description", "simulation", "plant", "controller", "conditions",
             "experiments", "compensators", "units"}
_SIM_KEYS = {"seeds": int, "decimate": int}
_PLANT_KEYS = {"model": str, "deadzone_form": str, "ts": float, "a": float, "b": float,
               "noise_std": float, "u_min": float, "u_max": float}
_CTRL_KEYS = {"fc": float, "pm": float, "K": float, "fz": float, "fp": float}


@dataclass(frozen=True)
class Experiment:
    """One reference of a scenario: its name, kind, duration [s] and options."""
    name: str
    kind: str
    duration: float
    options: dict

    def reference(self, ts: float, where: str = "") -> tuple[np.ndarray, np.ndarray]:
        """``(t, ref)`` on the grid of step ``ts``; a bad option names ``where``."""
        t = time_grid(self.duration, ts)
        return t, make_reference(t, self.kind, self.options,
                                 where=where or f"experiments.{self.name}")

    def reference_fn(self, ts: float, n: int | None = None):
        """``(ref_fn, n)``: ``ref_fn(t)`` evaluates the reference chunk by chunk (a chirp
        without ``t1`` ends at the end of the run, as on the whole grid) for long runs
        (:func:`nnbc.sim.simulate.run_long`); ``n`` samples (default: the duration's)."""
        n = int(round(self.duration / ts)) if n is None else int(n)
        opts = dict(self.options)
        if self.kind == "chirp" and opts.get("t1", 0.0) <= 0:
            opts["t1"] = (n - 1) * ts
        where = f"experiments.{self.name}"
        return (lambda t: make_reference(t, self.kind, opts, where=where)), n


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the true plant, the lead, and the conditions, experiments
    and compensators whose product is run (:func:`load`, :func:`default`, :func:`build`).

    Attributes
    ----------
    name : str
        The scenario's name (also its default output folder).
    source : str
        The file it was read from (or ``"<defaults>"``).
    plant : HWModel
        The identified model the compensators are built from.
    lead : Lead
        The designed or given lead controller.
    noise_std : float
        LVDT noise of every condition, unless the condition sets its own.
    u_limits : tuple or None
        Command limits.
    seeds : int
        Seeds of the stochastic compensators.
    decimate : int
        Logging decimation.
    conditions, experiments, compensators : dict
        Name -> :class:`Condition`, :class:`Experiment`, compensator instance.
    doc : dict
        The merged document it was built from.
    warnings : tuple of str
        ``"<source>: <key>: <text>"`` lines about entries that run but probably not as
        meant (a pulse beyond the end of its experiment); ``nnbc run`` prints them.
    units : Units
        Display labels and scales of figures and tables (``[units]``,
        :mod:`nnbc.scenario.units`); the simulation stays in model units.
    """
    name: str
    source: str
    plant: _plant.HWModel
    lead: Lead
    noise_std: float
    u_limits: tuple | None
    seeds: int
    decimate: int
    conditions: dict
    experiments: dict
    compensators: dict
    doc: dict = field(repr=False, compare=False, default_factory=dict)
    warnings: tuple = field(repr=False, compare=False, default=())
    units: _units.Units = field(repr=False, compare=False, default=_units.Units())

    def seeds_for(self, comp: Compensator) -> list[int]:
        """The seeds run for ``comp``: all for a stochastic compensator, else ``[0]``."""
        return list(range(self.seeds)) if comp.stochastic else [0]


def pulse_warnings(where: str, duration: float, options: dict) -> list[tuple[str, str]]:
    """``(key, text)`` for each pulse of a pulse experiment that the run's ``duration``
    leaves out (it starts at or after the end: its plateau metrics are "-") or cuts
    short (it ends after the end).  The key is the pulse's start/end option if the
    scenario gives it, else the duration (the defaults are 1-3 s and 5-7 s)."""
    from nnbc.scenario.references import reference_options

    opts = {**reference_options("pulse"), **options}
    out = []
    for sign, start, end in (("positive", "pos_start", "pos_end"),
                             ("negative", "neg_start", "neg_end")):
        t0, t1 = float(opts[start]), float(opts[end])
        if t0 >= duration:
            key = f"{where}.{start}" if start in options else f"{where}.duration"
            out.append((key, f"the {sign} pulse [{t0:g}, {t1:g}) s starts at or after the "
                             f"end of the run (duration {duration:g} s): it never "
                             "happens, its plateau metrics are '-'"))
        elif t1 > duration:
            key = f"{where}.{end}" if end in options else f"{where}.duration"
            out.append((key, f"the {sign} pulse [{t0:g}, {t1:g}) s is cut short by the end "
                             f"of the run (duration {duration:g} s): its plateau lasts "
                             f"{duration - t0:g} s instead of {t1 - t0:g} s"))
    return out


def _check(src: str, where: str | None, key: str, val, typ):
    """``val`` checked against ``typ``; errors name ``src`` and ``where.key``."""
    full = f"{where}.{key}" if where else key
    return check_value(full, val, typ, ScenarioError, source=src)


def _table(doc: dict, key: str, spec: dict, src: str) -> dict:
    tab = doc.get(key, {})
    if not isinstance(tab, dict):
        raise ScenarioError("expected a table", source=src, key=key)
    out = {}
    for k, v in tab.items():
        if k not in spec:
            raise ScenarioError(f"unknown key (allowed: {', '.join(spec)})", source=src,
                                key=f"{key}.{k}")
        out[k] = _check(src, key, k, v, spec[k])
    return out


#: The longest scenario name (it names the default output folder).
MAX_NAME = 100


def name_problem(name: str) -> str | None:
    """Why ``name`` cannot name an output folder (None if it can): a scenario name is
    used as ``nnbc-results/<name>``, so it must be one path component."""
    if not name.strip():
        return "must not be empty"
    if len(name) > MAX_NAME:
        return f"{len(name)} characters, at most {MAX_NAME} (it names the output folder)"
    if any(c in name for c in "/\\\0") or name in (".", ".."):
        return f"{name!r} is not a folder name (no '/', '\\', '..'; it names the output folder)"
    if name.startswith("."):
        return f"{name!r} must not start with '.' (a hidden folder)"
    if any(ord(c) < 32 for c in name):
        return "control characters are not allowed"
    return None


def safe_name(name: str) -> str:
    """``name`` as a folder name: characters other than letters, digits and ``._+-``
    become ``-`` (``"wet run #2"`` -> ``"wet-run--2"``)."""
    import re

    return re.sub(r"[^A-Za-z0-9._+-]", "-", name)


def merge_defaults(doc: dict) -> dict:
    """The scenario document with the defaults filled in.  The three tables of named
    entries (conditions, experiments, compensators), if given, replace the defaults'."""
    out = copy.deepcopy(DEFAULTS)
    for key, val in doc.items():
        if key in ("conditions", "experiments", "compensators"):
            out[key] = copy.deepcopy(val)
        elif isinstance(val, dict) and isinstance(out.get(key), dict):
            out[key].update(copy.deepcopy(val))
        else:
            out[key] = copy.deepcopy(val)
    return out


def build(doc: dict, source: str = "<defaults>", base_dir: Path | None = None) -> Scenario:
    """Validate a (raw, user-written) scenario document and build the scenario."""
    src = source
    if not isinstance(doc, dict):
        raise ScenarioError("expected a TOML document", source=src)
    for key in doc:
        if key not in _SECTIONS:
            raise ScenarioError(f"unknown section (allowed: {', '.join(sorted(_SECTIONS))})",
                                source=src, key=key)
    full = merge_defaults(doc)
    name = _check(src, None, "name", full.get("name", "scenario"), str)
    bad = name_problem(name)
    if bad:
        raise ScenarioError(bad, source=src, key="name")
    if "description" in full:
        _check(src, None, "description", full["description"], str)
    sim = _table(full, "simulation", _SIM_KEYS, src)
    if sim["seeds"] < 1:
        raise ScenarioError(f"must be at least 1, got {sim['seeds']}", source=src,
                            key="simulation.seeds")
    if sim["decimate"] < 1:
        raise ScenarioError("must be at least 1", source=src, key="simulation.decimate")
    pl = _table(full, "plant", _PLANT_KEYS, src)
    pl_user = doc.get("plant", {}) if isinstance(doc.get("plant", {}), dict) else {}
    if pl["ts"] <= 0:
        raise ScenarioError(f"must be positive, got {pl['ts']}", source=src, key="plant.ts")
    if pl["model"] == "paper" and pl["ts"] != _plant.TS:
        # eq. (2)'s coefficients are the paper's identification at its sample time: the same
        # G(z) at another Ts is another (slower or faster) plant, not a resampled one
        raise ScenarioError(
            f"the paper model's G(z) (eq. 2) was identified at Ts = {_plant.TS:g} s and does "
            f"not hold at {pl['ts']:g} s; for another sample time use a model identified at "
            "it (plant.model = FILE, e.g. from nnbc identify)", source=src, key="plant.ts")
    # the size guard first: nothing below builds a grid of a job beyond --max-memory
    exps_raw = full.get("experiments")
    for ename, etab in (exps_raw.items() if isinstance(exps_raw, dict) else ()):
        d = etab.get("duration", 8.0) if isinstance(etab, dict) else None
        if isinstance(d, (int, float)) and not isinstance(d, bool) and math.isfinite(d) \
                and d > 0:
            try:
                _budget.check_samples(d, pl["ts"], source=src, key="plant.ts" if "ts" in
                                      pl_user else f"experiments.{ename}.duration")
            except ValueError as exc:
                raise _located(exc, src) from None
    if pl["noise_std"] < 0:
        raise ScenarioError(f"must be >= 0, got {pl['noise_std']}", source=src,
                            key="plant.noise_std")
    try:
        if pl["model"] == "paper":
            if not pl["a"] < pl["b"]:
                key = "plant.b" if "b" in pl_user and "a" not in pl_user else "plant.a"
                raise ScenarioError(f"need a < b (the dead-zone edges), got "
                                    f"a = {pl['a']:g}, b = {pl['b']:g}", source=src, key=key)
            model = _plant.paper_model(pl["deadzone_form"])
            model = _plant.HWModel(**{**model.__dict__, "ts": pl["ts"],
                                      "input_params": (pl["a"], pl["b"])})
        else:
            path = Path(pl["model"])
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            if not path.is_file():
                where = "" if Path(pl["model"]).is_absolute() else " (beside the scenario)"
                raise ScenarioError(f"no model file {path}{where}: give a model TOML file "
                                    "(e.g. from nnbc identify) or 'paper'",
                                    source=src, key="plant.model")
            model = _plant.load_model(path)
            for k in ("a", "b", "ts", "deadzone_form"):
                if k in pl_user:
                    raise ScenarioError("not allowed with a model file (the file defines it)",
                                        source=src, key=f"plant.{k}")
    except ScenarioError:
        raise
    except ValueError as exc:
        raise _located(exc, src) from None
    u_limits = None
    if "u_min" in pl or "u_max" in pl:
        u_limits = (pl.get("u_min", -math.inf), pl.get("u_max", math.inf))
        if not u_limits[0] < u_limits[1]:
            raise ScenarioError("must be below plant.u_max", source=src, key="plant.u_min")

    ctrl_user = doc.get("controller", {}) if isinstance(doc.get("controller", {}), dict) else {}
    ctrl = _table(full, "controller", _CTRL_KEYS, src)
    explicit = [k for k in ("K", "fz", "fp") if k in ctrl_user]
    try:
        if explicit:
            if len(explicit) != 3:
                missing = sorted({"K", "fz", "fp"} - set(explicit))[0]
                raise ScenarioError("K, fz and fp go together", source=src,
                                    key=f"controller.{missing}")
            lead = Lead(ctrl["K"], 2 * np.pi * ctrl["fz"], 2 * np.pi * ctrl["fp"])
        else:
            lead = design_lead(model, ctrl["fc"], ctrl["pm"])
    except ScenarioError:
        raise
    except ValueError as exc:
        raise _located(exc, src) from None
    mg = loop_check(model, lead)
    if not mg["closed_loop_stable"]:
        raise ScenarioError(f"the linearised closed loop is unstable "
                            f"(largest pole radius {mg['max_pole_radius']:.4f})",
                            source=src, key="controller")

    conditions = {}
    conds = full["conditions"]
    if not isinstance(conds, dict) or not conds:
        raise ScenarioError("expected at least one [conditions.NAME] table", source=src,
                            key="conditions")
    for cname, ctab in conds.items():
        where = f"conditions.{cname}"
        if not isinstance(ctab, dict):
            raise ScenarioError("expected a table", source=src, key=where)
        vals = {}
        for k, v in ctab.items():
            if k not in CONDITION_KEYS:
                raise ScenarioError(f"unknown key (allowed: {', '.join(CONDITION_KEYS)})",
                                    source=src, key=f"{where}.{k}")
            vals[k] = _check(src, where, k, v, CONDITION_KEYS[k])
        try:
            _env.validate(vals)
        except ValueError as exc:
            raise _located(exc, src, where) from None
        if u_limits is not None and ("u_min" in vals) != ("u_max" in vals):
            lo = vals.get("u_min", u_limits[0])
            hi = vals.get("u_max", u_limits[1])
            if not lo < hi:
                key = "u_min" if "u_min" in vals else "u_max"
                raise ScenarioError(f"the limits would be [{lo}, {hi}] with "
                                    "plant.u_min/u_max", source=src, key=f"{where}.{key}")
        conditions[cname] = Condition(cname, **vals)

    experiments = {}
    warnings = []
    exps = full["experiments"]
    if not isinstance(exps, dict) or not exps:
        raise ScenarioError("expected at least one [experiments.NAME] table", source=src,
                            key="experiments")
    y_turn = model.output_turning_point()
    for ename, etab in exps.items():
        where = f"experiments.{ename}"
        if not isinstance(etab, dict):
            raise ScenarioError("expected a table", source=src, key=where)
        etab = dict(etab)
        kind = _check(src, where, "kind", etab.pop("kind", "pulse"), str)
        if kind not in REFERENCES:
            raise ScenarioError(f"unknown reference {kind!r} (known: {', '.join(REFERENCES)})",
                                source=src, key=f"{where}.kind")
        duration = _check(src, where, "duration", etab.pop("duration", 8.0), float)
        if duration <= 0:
            raise ScenarioError(f"must be positive, got {duration}", source=src,
                                key=f"{where}.duration")
        if kind == "csv" and "path" in etab and base_dir is not None:
            p = Path(etab["path"]) if isinstance(etab["path"], str) else None
            if p is not None and not p.is_absolute():
                etab["path"] = str(base_dir / p)
        try:
            _budget.check_samples(duration, model.ts, source=src,
                                  key="plant.ts" if "ts" in pl_user else f"{where}.duration")
        except ValueError as exc:
            raise _located(exc, src) from None
        exp = Experiment(ename, kind, duration, etab)
        try:
            t, ref = exp.reference(model.ts)
        except ValueError as exc:
            raise _located(exc, src) from None
        if math.isfinite(y_turn) and ref.min() <= y_turn:
            k = int(np.argmin(ref))
            raise ScenarioError(f"reference {ref[k]:.4g} at t = {t[k]:.6g} s "
                                f"is beyond the plant's valid range (the output polynomial "
                                f"turns over at y = {y_turn:.3f})", source=src, key=where)
        experiments[ename] = exp
        if kind == "pulse":
            warnings += [f"{src}: {key}: {text}"
                         for key, text in pulse_warnings(where, duration, etab)]

    compensators = {}
    comps = full["compensators"]
    if not isinstance(comps, dict) or not comps:
        raise ScenarioError("expected at least one [compensators.NAME]", source=src,
                            key="compensators")
    for cname, opts in comps.items():
        if not isinstance(opts, dict):
            raise ScenarioError("expected a table", source=src, key=f"compensators.{cname}")
        try:
            compensators[cname] = make_compensator(cname, opts)
        except ValueError as exc:
            raise _located(exc, src) from None

    return Scenario(name=name, source=src, plant=model, lead=lead, noise_std=pl["noise_std"],
                    u_limits=u_limits, seeds=sim["seeds"], decimate=sim["decimate"],
                    conditions=conditions, experiments=experiments,
                    compensators=compensators, doc=full, warnings=tuple(warnings),
                    units=_display_units(full, src))


# ---- [units]: display labels and scales of figures and tables (nnbc.scenario.units)
def _display_units(full: dict, src: str) -> _units.Units:
    tab = _table(full, "units", _units.UNIT_KEYS, src)
    try:
        return _units.units_from(tab)
    except ValueError as exc:
        key, reason = exc.args
        raise ScenarioError(reason, source=src, key=f"units.{key}") from None


def load(path) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        A scenario TOML file (see ``scenarios/paper.toml``).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        With the file and the key, on any malformed or impossible entry.
    """
    from nnbc.fileio import read_toml

    path = Path(path)
    doc = read_toml(path, "scenario file", ScenarioError.whole(str(path)), allow_empty=False)
    return build(doc, source=str(path), base_dir=path.parent)


def default() -> Scenario:
    """The built-in paper scenario (what ``nnbc reproduce`` runs)."""
    return build({}, source="<built-in paper scenario>")
