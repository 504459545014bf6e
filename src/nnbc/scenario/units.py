"""Display units of a scenario: the ``[units]`` table (docs/outputs.md, "Units").

The model is normalised (docs/model.md): positions in LVDT units (the reference 1.0 is
the paper's full-stroke pulse), commands in EHSV command units (the dead zone is
[0.6447, 0.7445] of them), time in seconds.  A rig engineer's figures and tables speak
millimetres and milliamperes; ``[units]`` says how one model unit reads physically::

    [units]
    position = "mm"          # the label of positions and errors
    position_scale = 12.5    # 1 LVDT unit = 12.5 mm
    command = "mA"
    command_scale = 8.0      # 1 command unit = 8 mA
    time = "ms"
    time_scale = 1000.0      # 1 s = 1000 ms

Only what is *shown* changes: every figure and table label and the values drawn or
printed in them (value x scale).  The simulation, ``metrics.csv``/``metrics.json`` and
the scenario's own keys (offsets, edges, noise) stay in model units, so a scenario reads
the same with any ``[units]``.  Defaults: today's "LVDT units", "command units", "s",
scales 1.
"""

from __future__ import annotations

import math
from typing import NamedTuple


class Units(NamedTuple):
    """Labels and scales of displayed quantities (physical = scale x model value).

    Attributes
    ----------
    position : str
        Label of positions and position errors (default ``"LVDT units"``).
    position_scale : float
        Physical position per model position unit.
    command : str
        Label of EHSV commands (default ``"command units"``).
    command_scale : float
        Physical command per model command unit.
    time : str
        Label of time (default ``"s"``).
    time_scale : float
        Displayed time per second.
    """

    position: str = "LVDT units"
    position_scale: float = 1.0
    command: str = "command units"
    command_scale: float = 1.0
    time: str = "s"
    time_scale: float = 1.0

    def pos(self, what: str) -> str:
        """Axis label of a position quantity, e.g. ``"position y [mm]"``."""
        return f"{what} [{self.position}]"

    def cmd(self, what: str) -> str:
        """Axis label of a command quantity."""
        return f"{what} [{self.command}]"

    def t(self, what: str = "time") -> str:
        """Axis label of time."""
        return f"{what} [{self.time}]"

    @property
    def iae(self) -> str:
        """The unit of an integral of |error| over time (``"LVDT units · s"``)."""
        return f"{self.position} · {self.time}"

    def scale_of(self, metric: str) -> float:
        """The display scale of a metric of :mod:`nnbc.sim.metrics` by its dimension:
        IAE position x time, TV of the command command, counts 1, other errors
        position."""
        return METRIC_SCALE.get(metric, lambda u: u.position_scale)(self)


#: Metric -> its display scale (metrics not listed are positions).
METRIC_SCALE = {
    "iae": lambda u: u.position_scale * u.time_scale,
    "tv_command": lambda u: u.command_scale,
}

#: Keys of ``[units]`` and their types.
UNIT_KEYS = {"position": str, "position_scale": float, "command": str,
             "command_scale": float, "time": str, "time_scale": float}


def units_from(table: dict) -> Units:
    """:class:`Units` from a validated ``[units]`` table (types already checked).

    Raises
    ------
    ValueError
        As ``(key, reason)`` in ``args``: a scale that is not a positive finite number or
        an empty label.
    """
    u = Units(**table)
    for k in ("position_scale", "command_scale", "time_scale"):
        v = getattr(u, k)
        if not (math.isfinite(v) and v > 0):
            raise ValueError(k, f"must be a positive number, got {v!r}")
    for k in ("position", "command", "time"):
        if not getattr(u, k).strip():
            raise ValueError(k, "must not be empty")
    return u
