"""The scenario layer: what a run is made of, above the model and compensator
configuration and below the simulation driver, every study, the identification, the
export and the explore page.

* :mod:`nnbc.scenario.references` -- the reference signals (pulse, sine, staircases,
  multisines, CSV files, ...) and the time grid;
* :mod:`nnbc.scenario.spec` -- :class:`~nnbc.scenario.spec.Scenario` (plant, lead,
  experiments, conditions, compensators), its TOML format and its checks;
* :mod:`nnbc.scenario.budget` -- the size guard: what a set of runs will cost in memory and
  time, before anything is allocated.
"""
