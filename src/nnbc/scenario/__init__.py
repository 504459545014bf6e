"""The scenario layer: what a run is made of, below every study, the identification,
the export and the explore page.

* :mod:`nnbc.scenario.spec` -- :class:`~nnbc.scenario.spec.Scenario` (plant, lead,
  experiments, conditions, compensators), its TOML format and its checks;
* :mod:`nnbc.scenario.budget` -- the size guard: what a set of runs will cost in memory and
  time, before anything is allocated.
"""
