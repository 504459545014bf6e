"""References shared by the tests of nnbc.sim."""

from nnbc.scenario.references import make_reference, time_grid


def short_pulse(duration, ts):
    """``(t, ref)``: a pulse train of period 0.8 s (both signs), for short runs."""
    t = time_grid(duration, ts)
    return t, make_reference(t, "pulse", {"amplitude": 1.0, "period": 0.8, "pos_start": 0.05,
                                          "pos_end": 0.3, "neg_start": 0.45, "neg_end": 0.7})
