"""Hammerstein-Wiener identification from input/output data (paper Section II.B).

Modules: :mod:`~nnbc.identify.data` (files, experiments), :mod:`~nnbc.identify.structures`
(structures and blocks), :mod:`~nnbc.identify.linear` (starting values),
:mod:`~nnbc.identify.estimate` (the fit), :mod:`~nnbc.identify.search` (structure
search), :mod:`~nnbc.identify.results` (measures, ``identify.json``),
:mod:`~nnbc.identify.synthetic` (test data).  Figures: :mod:`nnbc.report.identify`;
command line: :mod:`nnbc.cli.identify`.
"""

from nnbc.identify.data import Record, Segment, estimation_length, load_data, load_record, plan
from nnbc.identify.estimate import (
    Fit,
    IdentificationError,
    Options,
    evaluate,
    fit_structure,
    identify,
    identify_records,
    max_pole,
)
from nnbc.identify.results import IdentResult, StartInfo, fit_percent, rms, simulated_csv
from nnbc.identify.structures import Param, Simulator, Structure, f_in, f_out, parse_nl
from nnbc.identify.synthetic import closed_loop_data, pulse_reference, random_pulse_train


class _CallableModule(__import__("types").ModuleType):
    """``nnbc.identify`` is both this package and, called, :func:`identify` (the public
    API name ``nnbc.identify(u, y, ts, ...)``)."""

    def __call__(self, *args, **kwargs):
        return identify(*args, **kwargs)


__import__("sys").modules[__name__].__class__ = _CallableModule
__wrapped__ = identify  # inspect.signature / the docs follow it to the function

__all__ = ["Record", "Segment", "estimation_length", "load_data", "load_record", "plan",
           "Fit", "IdentificationError", "Options", "evaluate", "fit_structure", "identify",
           "identify_records", "max_pole", "IdentResult", "StartInfo", "fit_percent", "rms",
           "simulated_csv", "Param", "Simulator", "Structure", "f_in", "f_out", "parse_nl",
           "closed_loop_data", "pulse_reference", "random_pulse_train"]
