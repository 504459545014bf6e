"""Run the closed loop: the public front ends of the one driver (:mod:`nnbc.sim.driver`).

* :func:`simulate`: one run over whole input arrays;
* :func:`simulate_lanes`, :func:`simulate_sets`: many seeds (and sets of inputs) at once,
  in lanes where the compensator allows it, each result equal to its single run;
* :func:`simulate_streamed`, :func:`simulate_streamed_seeds`, :func:`run_long`: long runs
  whose reference, zone edges or both are generated chunk by chunk.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from nnbc.compensators.base import Compensator
from nnbc.errors import InputError
from nnbc.model import environment as env
from nnbc.model.plant import HWModel
from nnbc.scenario.conditions import Condition
from nnbc.sim.driver import RunSet, run_sets
from nnbc.sim.inputs import ArrayInputs, StreamedInputs
from nnbc.sim.lanes import MIN_LANES
from nnbc.sim.loop import Loop, new_accumulator, new_sensor_state, rngs, writable
from nnbc.sim.results import RunState, SimResult, SimResults

__all__ = ["simulate", "simulate_lanes", "simulate_sets", "ReferenceSet", "simulate_streamed",
           "simulate_streamed_seeds", "run_long", "Loop", "rngs", "writable",
           "new_accumulator", "new_sensor_state", "MIN_LANES"]


def simulate(plant: HWModel, lead, compensator: Compensator | str | None, ref, *,
             model=None, edges=None, noise_std: float = 0.0, u_limits=None,
             seed: int | None = None, decim: int = 1, chunk: int = 0,
             meta: dict | None = None, extra_noise=None, hold=None, quant: float = 0.0,
             hysteresis: float = 0.0, on_chunk=None, condition=None,
             initial_state: RunState | None = None) -> SimResult:
    """Simulate the loop lead + compensator + plant for the position reference ``ref``.

    Parameters
    ----------
    plant : HWModel
        The true plant that is simulated.
    lead : nnbc.model.lead.Lead
    compensator : Compensator, str or None
        A compensator, or a registry name with its default options
        (:func:`nnbc.compensators.make_compensator`); default: :class:`ConstantBias` at
        the identified zone centre.
    ref : ndarray
        Position reference, one value per sample of ``plant.ts``.
    model : HWModel, optional
        The identified model the compensator is built from (default: ``plant``); the
        true plant may differ from it (drifted zone, identified model).
    edges : (a, b), optional
        True dead-zone edges, scalars or one value per sample (default: the plant's).
    noise_std : float
        Standard deviation of white Gaussian noise added to the measured position.
    u_limits : (lo, hi), optional
        Command saturation (default: none).
    seed : int, optional
        Seeds the compensator's random initial weights and the noise (default 0, or the
        seed of ``initial_state``).
    decim : int
        Keep every ``decim``-th sample in the logs (integral metrics stay exact).
    extra_noise : array, optional
        Further additive measurement disturbance per sample (e.g. spikes).
    hold : bool array, optional
        Where True the measured position is held at its previous value (sensor dropout).
    quant : float
        LVDT quantisation step of the measured position (0: none).
    hysteresis : float
        Width of the valve's play-operator hysteresis on the command (0: none).
    chunk : int
        If positive, run the kernel in chunks of this many samples (a multiple of
        ``decim``); the result is identical to one call.
    meta : dict, optional
        Labels stored in the result (scenario, condition, reference, ...).
    on_chunk : callable, optional
        Called as ``on_chunk(k_end, compensator_state)`` after every chunk (e.g. to trace
        the NN weights).
    condition : dict or Condition, optional
        A scenario condition: any keys of a ``[conditions.NAME]`` table (``offset``,
        ``width_scale``, ``noise_std``, ``quantization``, ``creep_rate``, ``pressure``,
        ``hysteresis``, ...; :data:`nnbc.model.environment.KEYS`), checked as a scenario
        file is (an :class:`~nnbc.errors.InputError` naming the key).  It sets the true
        edges, the sensor and valve disturbances and the command limits of the run, as
        ``nnbc run`` does; ``noise_std`` and ``u_limits`` are then the defaults its own
        keys replace, and ``edges``, ``hold``, ``extra_noise``, ``quant``,
        ``hysteresis`` must not be given too.
    initial_state : RunState, optional
        ``first.final_state`` of an earlier run: this run continues it bit for bit (the
        same seed, compensator and options; ``ref`` is the rest of the reference; the
        noise stream, the compensator's learning and time-varying conditions continue;
        the metrics are of this part).

    Returns
    -------
    SimResult
        Logs, metrics, fault and final states of the run.

    Examples
    --------
    Continue a run in two parts, the same bits as one call:

    >>> whole = simulate(plant, lead, "nn-zone", ref, seed=3)          # doctest: +SKIP
    >>> first = simulate(plant, lead, "nn-zone", ref[:40000], seed=3)  # doctest: +SKIP
    >>> rest = simulate(plant, lead, "nn-zone", ref[40000:],
    ...                 initial_state=first.final_state)               # doctest: +SKIP
    """
    from nnbc.compensators import make_compensator

    if isinstance(compensator, str):
        compensator = make_compensator(compensator)
    if seed is None:
        seed = initial_state.seed if isinstance(initial_state, RunState) else 0
    meta = dict(meta or {})
    if condition is not None:
        explicit = {"edges": edges, "hold": hold, "extra_noise": extra_noise,
                    "quant": quant or None, "hysteresis": hysteresis or None}
        for key, val in explicit.items():
            if val is not None:
                raise InputError("give it in the condition, not beside it (the condition "
                                 "sets it)", key=key)
        if not isinstance(condition, Condition):
            condition = Condition.from_values("condition", condition,
                                              key_prefix="condition")
        k0 = initial_state.k if isinstance(initial_state, RunState) else 0
        t = (k0 + np.arange(len(np.asarray(ref)))) * plant.ts
        ci = condition.inputs(plant, t, noise_std, u_limits)
        edges, noise_std, u_limits = ci.edges, ci.noise_std, ci.u_limits
        hold, extra_noise, quant, hysteresis = (ci.hold, ci.extra_noise, ci.quant,
                                                ci.hysteresis)
        meta.setdefault("condition", condition.name)
        meta.setdefault("events", ci.events)
    inputs = ArrayInputs(plant, ref, edges=edges, extra_noise=extra_noise, hold=hold)
    return run_sets(plant, lead, compensator, [RunSet(inputs, [seed], [meta])], model=model,
                    noise_std=noise_std, u_limits=u_limits, decim=decim, chunk=chunk,
                    quant=quant, hysteresis=hysteresis, use_lanes=False,
                    on_chunk=on_chunk, initial_state=initial_state)[0][0]


class ReferenceSet(NamedTuple):
    """Runs of :func:`simulate_sets` that share a reference and true zone edges and differ
    in their seed.

    Attributes
    ----------
    ref : ndarray
        Position reference, one value per sample (every set of one call: one length).
    seeds : sequence of int
        One run per seed.
    edges : (ndarray or float, ndarray or float), optional
        The true zone edges (default: the plant's).
    metas : sequence of dict, optional
        One meta dict per seed (copied into each result's ``meta``).
    """

    ref: np.ndarray
    seeds: Sequence[int]
    edges: tuple | None = None
    metas: Sequence[dict] | None = None


def simulate_sets(plant, lead, compensator, sets, *, model=None, noise_std: float = 0.0,
                  u_limits=None, decim: int = 1, chunk: int = 0, extra_noise=None,
                  hold=None, quant: float = 0.0, hysteresis: float = 0.0,
                  lanes: int = 0, min_lanes: int = MIN_LANES) -> list[SimResults]:
    """Many runs at once, each equal to its :func:`simulate` bit for bit.

    Runs the lanes kernel supports advance together (more lanes per call amortise the
    lane loops' per-sample overhead, docs/performance.md).

    Parameters
    ----------
    sets : list of ReferenceSet
        References of one length; each set its own reference, true zone edges and seeds
        (e.g. the conditions of a scenario); everything else is shared.
    lanes : int
        The most runs per lanes group (0: all).
    min_lanes : int
        Groups of fewer runs run one by one (the lanes loop would be slower).

    Other Parameters
    ----------------
    plant, lead, compensator, model, noise_std, u_limits, decim, chunk, extra_noise, \
hold, quant, hysteresis
        As in :func:`simulate`.

    Returns
    -------
    list of SimResults
        One list of results per set, in the order of its seeds.

    Raises
    ------
    InputError
        If a set is not a :class:`ReferenceSet`.
    """
    for i, st in enumerate(sets):
        if not isinstance(st, ReferenceSet):
            raise InputError(f"simulate_sets: set {i} is a {type(st).__name__}, not a "
                             "ReferenceSet(ref, seeds, edges=None, metas=None)")
    run = [RunSet(ArrayInputs(plant, st.ref, edges=st.edges, extra_noise=extra_noise,
                              hold=hold), st.seeds, st.metas) for st in sets]
    out = run_sets(plant, lead, compensator, run, model=model, noise_std=noise_std,
                   u_limits=u_limits, decim=decim, chunk=chunk, quant=quant,
                   hysteresis=hysteresis, lanes=lanes, min_lanes=min_lanes)
    return [SimResults(res) for res in out]


def simulate_lanes(plant, lead, compensator, ref, seeds, *, model=None, edges=None,
                   noise_std: float = 0.0, u_limits=None, decim: int = 1, chunk: int = 0,
                   metas=None, extra_noise=None, hold=None, quant: float = 0.0,
                   hysteresis: float = 0.0, lanes: int = 0,
                   min_lanes: int = MIN_LANES) -> SimResults:
    """``[simulate(..., seed=s) for s in seeds]``, the same results bit for bit, with the
    runs advanced together in lanes when the compensator allows it (:func:`simulate_sets`
    with one set).

    Parameters
    ----------
    seeds : sequence of int
        One run per seed.
    metas : sequence of dict, optional
        One meta dict per seed.
    lanes, min_lanes : int
        As in :func:`simulate_sets`.

    Other Parameters
    ----------------
    plant, lead, compensator, ref, model, edges, noise_std, u_limits, decim, chunk, \
extra_noise, hold, quant, hysteresis
        As in :func:`simulate`.

    Returns
    -------
    SimResults
        The runs' results in the order of ``seeds``.
    """
    return simulate_sets(plant, lead, compensator, [ReferenceSet(ref, seeds, edges, metas)],
                         model=model, noise_std=noise_std, u_limits=u_limits, decim=decim,
                         chunk=chunk, extra_noise=extra_noise, hold=hold, quant=quant,
                         hysteresis=hysteresis, lanes=lanes, min_lanes=min_lanes)[0]


def _condition_edges(plant, vals: dict, n: int):
    """``edges_fn(k0, k1)``: the true zone edges of condition ``vals`` on samples
    ``k0 .. k1`` (a time-dependent shift is evaluated with the run's end time appended,
    as on the whole grid)."""
    ts = plant.ts
    a0, b0 = plant.edges
    t_end = (n - 1) * ts

    def edges(k0, k1):
        t = np.arange(k0, k1) * ts
        shift = env.zone_shift(vals, np.concatenate([t, [t_end]]))
        shift = shift[:-1] if np.ndim(shift) else shift
        a, b = env.true_edges(vals, a0, b0, shift)
        return (np.ascontiguousarray(np.broadcast_to(a, t.shape)),
                np.ascontiguousarray(np.broadcast_to(b, t.shape)))
    return edges


def simulate_streamed_seeds(plant, lead, comp, ref, vals: dict, seeds, *, decim: int = 1,
                            chunk: int = 500_000, metas=None, min_lanes=None) -> list:
    """:func:`simulate` for condition values ``vals`` (``nnbc.model.environment``; no
    dropout or spike) and each seed, with the per-sample zone edges and LVDT noise
    generated chunk by chunk, so a long run needs the reference and the decimated logs
    only; bit for bit ``simulate(..., **condition_inputs(vals, ...))``.  The seeds run
    in lanes when the compensator allows it and there are at least ``min_lanes``
    (default :data:`MIN_LANES`) of them."""
    if "dropout_ms" in vals or "spike_amplitude" in vals:
        raise InputError("dropout and spikes are not streamed (use simulate)", key="condition")
    chunk = max(decim, chunk - chunk % decim)
    ref = np.ascontiguousarray(ref, dtype=np.float64)
    n = len(ref)
    probe = env.condition_inputs(vals, plant, np.arange(2) * plant.ts).kwargs()
    inputs = StreamedInputs(plant, n, ref=ref, edges_fn=_condition_edges(plant, vals, n))
    return run_sets(plant, lead, comp, [RunSet(inputs, seeds, metas)], decim=decim,
                    chunk=chunk, noise_std=probe["noise_std"], quant=probe["quant"],
                    hysteresis=probe["hysteresis"], u_limits=probe["u_limits"],
                    min_lanes=MIN_LANES if min_lanes is None else min_lanes)[0]


def simulate_streamed(plant, lead, comp, ref, vals: dict, *, seed: int = 0, decim: int = 1,
                      chunk: int = 500_000, meta=None) -> SimResult:
    """:func:`simulate_streamed_seeds` for one seed."""
    return simulate_streamed_seeds(plant, lead, comp, ref, vals, [seed], decim=decim,
                                   chunk=chunk, metas=[meta])[0]


def run_long(plant, lead, compensator, ref_fn, n: int, *, model=None, noise_std=0.0,
             edges=None, u_limits=None, seed: int = 0, decim: int = 1000,
             chunk: int = 1 << 16, meta: dict | None = None) -> SimResult:
    """Run ``n`` samples of the loop with the reference ``ref_fn(t)`` (called on chunks
    of the time grid ``k * ts``), constant true edges ``edges`` (default: the plant's),
    logging every ``decim``-th sample: memory independent of ``n`` but for the logs."""
    n = int(n)
    if n < 2:
        raise InputError("need at least two samples", key="reference")
    if not (isinstance(decim, (int, np.integer)) and decim >= 1):
        raise InputError(f"must be a positive integer, got {decim}", key="simulation.decimate")
    chunk = max(decim, (int(chunk) // decim) * decim)  # a multiple of decim
    edges_fn = None
    if edges is not None:
        a_val, b_val = float(edges[0]), float(edges[1])

        def edges_fn(k0, k1):
            return np.full(k1 - k0, a_val), np.full(k1 - k0, b_val)
    inputs = StreamedInputs(plant, n, ref_fn=ref_fn, edges_fn=edges_fn)
    res = run_sets(plant, lead, compensator, [RunSet(inputs, [seed], [meta])], model=model,
                   noise_std=noise_std, u_limits=u_limits, decim=decim, chunk=chunk,
                   use_lanes=False)[0][0]
    res.meta.setdefault("samples", int(n))
    return res
