"""Synthetic test data: the package's own closed loop and reference signals."""

from __future__ import annotations

import numpy as np

from nnbc.model.plant import HWModel


def closed_loop_data(model: HWModel, ref, noise_std: float = 0.0, seed: int = 0,
                     bias: float | None = None, lead=None):
    """Test data from the package's classical loop (:func:`nnbc.sim.simulate.simulate`):
    ``model`` under the lead (default: :func:`nnbc.model.lead.design_lead` on ``model``,
    the loop of ``nnbc reproduce``) plus a constant bias (default: the zone centre), with
    white noise of std ``noise_std`` on the measurement the controller sees.

    Returns
    -------
    u, y_measured, y_true : ndarray
        The EHSV command, the measured and the true position (the measurement noise is
        the loop's own, drawn from the seed's noise generator).
    """
    from nnbc.compensators.classical import ConstantBias
    from nnbc.model.lead import design_lead
    from nnbc.sim.simulate import rngs, simulate

    ref = np.ascontiguousarray(ref, dtype=np.float64)
    lead = design_lead(model) if lead is None else lead
    res = simulate(model, lead, ConstantBias(bias=bias), ref, noise_std=noise_std, seed=seed)
    if res.diverged:
        raise ValueError(f"closed_loop_data: the loop stopped at t = {res.fault_time} s "
                         f"({res.cause})")
    noise = (rngs(seed)[1].standard_normal(ref.size) * noise_std if noise_std > 0
             else np.zeros(ref.size))
    return res.u.copy(), res.y + noise, res.y.copy()


def random_pulse_train(n: int, ts: float, levels: float = 0.9, hold=(0.3, 0.8),
                       seed: int = 0) -> np.ndarray:
    """Multi-level random pulse train: levels uniform in ``[-levels, levels]`` held for
    uniform random durations in ``hold`` seconds; starts at 0."""
    rng = np.random.default_rng(seed)
    r = np.zeros(n)
    k = int(round(rng.uniform(*hold) / ts / 2))
    while k < n:
        d = int(round(rng.uniform(*hold) / ts))
        r[k: k + d] = rng.uniform(-levels, levels)
        k += d
    return r


def pulse_reference(ts: float, t_end: float = 8.0) -> np.ndarray:
    """+1 from 1 s to 3 s, -1 from 5 s to 7 s, 0 otherwise."""
    t = np.arange(int(round(t_end / ts))) * ts
    return np.where((t >= 1) & (t < 3), 1.0, 0.0) + np.where((t >= 5) & (t < 7), -1.0, 0.0)
