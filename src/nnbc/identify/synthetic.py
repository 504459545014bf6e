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


def hw_record(n: int = 50_000, seed: int = 0, noise: float = 0.01):
    """A synthetic Hammerstein-Wiener record for benchmarks and tests: input random levels
    in [-1, 1] held 5-60 samples plus 5 % white noise; ``w = u + 0.3 u^2 - 0.25 u^3``;
    ``x = (0.08 q^-1 + 0.05 q^-2) / (1 - 1.5 q^-1 + 0.63 q^-2) w``; ``y = tanh(x) + 0.2``
    plus white noise of ``noise`` times std(y).

    Returns
    -------
    u, y : ndarray
    """
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    u = np.empty(n)
    k = 0
    while k < n:
        d = int(rng.integers(5, 61))
        u[k: k + d] = rng.uniform(-1, 1)
        k += d
    u += 0.05 * rng.standard_normal(n)
    w = u + 0.3 * u ** 2 - 0.25 * u ** 3
    x = lfilter([0.0, 0.08, 0.05], [1.0, -1.5, 0.63], w)
    y = np.tanh(x) + 0.2
    return u, y + noise * np.std(y) * rng.standard_normal(n)
