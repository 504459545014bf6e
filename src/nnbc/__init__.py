"""nnbc: neural-network null-bias compensation for electro-hydraulic flight-control actuators.

The public API, for scripts and notebooks::

    import nnbc
    model = nnbc.paper_model()
    lead = nnbc.design_lead(model, fc=5.0, pm=60.0)
    comp = nnbc.make_compensator("nn-tracking-sigma")
    t = nnbc.time_grid(8.0, model.ts)
    ref = nnbc.make_reference(t, "pulse")
    res = nnbc.simulate(model, lead, comp, ref, seed=0)
    res.metrics["sse_mean"]

Layers (docs/architecture.md): ``kernels`` (compiled) <- ``model``, ``compensators`` <-
``scenario`` <- ``sim`` <- ``studies``, ``identify``, ``export`` <- ``report`` <-
``explore``, ``cli``.  The names below are loaded
on first use, so ``import nnbc`` stays cheap (the command line's start-up imports
neither numba's kernels nor scipy nor matplotlib).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# Before any compiled kernel is loaded: drop numba caches built from older sources.
from nnbc import _jitcache  # noqa: E402,F401

#: public name -> (module, attribute)
_API = {
    # model
    "HWModel": ("nnbc.model.plant", "HWModel"),
    "paper_model": ("nnbc.model.plant", "paper_model"),
    "load_model": ("nnbc.model.plant", "load_model"),
    "save_model": ("nnbc.model.plant", "save_model"),
    "simulate_open_loop": ("nnbc.model.plant", "simulate_open_loop"),
    "Lead": ("nnbc.model.lead", "Lead"),
    "design_lead": ("nnbc.model.lead", "design_lead"),
    "margins": ("nnbc.model.lead", "margins"),
    # compensators
    "COMPENSATORS": ("nnbc.compensators", "COMPENSATORS"),
    "Compensator": ("nnbc.compensators", "Compensator"),
    "make_compensator": ("nnbc.compensators", "make_compensator"),
    # simulation
    "simulate": ("nnbc.sim.simulate", "simulate"),
    "SimResult": ("nnbc.sim.results", "SimResult"),
    "SimResults": ("nnbc.sim.results", "SimResults"),
    "RunState": ("nnbc.sim.results", "RunState"),
    "simulate_lanes": ("nnbc.sim.simulate", "simulate_lanes"),
    "simulate_sets": ("nnbc.sim.simulate", "simulate_sets"),
    "ReferenceSet": ("nnbc.sim.simulate", "ReferenceSet"),
    "Condition": ("nnbc.scenario.conditions", "Condition"),
    "time_grid": ("nnbc.scenario.references", "time_grid"),
    "make_reference": ("nnbc.scenario.references", "make_reference"),
    # studies
    "Scenario": ("nnbc.scenario.spec", "Scenario"),
    "load_scenario": ("nnbc.scenario.spec", "load"),
    "paper_scenario": ("nnbc.scenario.spec", "default"),
    "run_scenario": ("nnbc.studies.experiments", "run_scenario"),
    "run_heldout": ("nnbc.studies.heldout", "run_suite"),
    # export
    "generate_c": ("nnbc.export.c", "generate"),
    # identification
    "identify": ("nnbc.identify", None),  # the package, callable as identify(...)
    # FMI co-simulation units
    "export_fmu": ("nnbc.export.fmu", "export_fmu"),
    # errors
    "NnbcError": ("nnbc.errors", "NnbcError"),
    "InputError": ("nnbc.errors", "InputError"),
    "FaultCause": ("nnbc.kernels.codes", "Fault"),
    "ScenarioError": ("nnbc.scenario.spec", "ScenarioError"),
}

__all__ = sorted(_API)


def __getattr__(name: str):
    try:
        mod, attr = _API[name]
    except KeyError:
        raise AttributeError(f"module 'nnbc' has no attribute {name!r}") from None
    module = importlib.import_module(mod)
    value = module if attr is None else getattr(module, attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
