"""The one simulation driver: runs of one loop (plant, lead, compensator options), in
chunks, one by one or many at once in lanes.

Every public runner (:func:`nnbc.sim.simulate.simulate`, ``simulate_sets``,
``simulate_lanes``, ``simulate_streamed``, ``run_long``) is a front end to
:func:`run_sets`: it is the only place that builds :class:`~nnbc.sim.loop.Loop` objects,
draws the measurement noise, advances chunks and decides which runs share lanes.  The
inputs come from sources (:mod:`nnbc.sim.inputs`) that validate them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nnbc.errors import InputError
from nnbc.sim.inputs import check_settings
from nnbc.sim.lanes import MIN_LANES, Lanes, lanes_supported
from nnbc.sim.loop import Loop


@dataclass
class RunSet:
    """Runs that share their inputs and differ in their seed.

    ``inputs``: an :class:`~nnbc.sim.inputs.ArrayInputs` or
    :class:`~nnbc.sim.inputs.StreamedInputs`; ``seeds``; ``metas``: one meta dict per seed
    (or None)."""

    inputs: object
    seeds: list
    metas: list | None = None

    def __post_init__(self):
        self.seeds = [int(s) for s in self.seeds]
        self.metas = list(self.metas) if self.metas is not None else [None] * len(self.seeds)
        if len(self.metas) != len(self.seeds):
            raise InputError(f"one meta per seed: {len(self.metas)} metas for "
                             f"{len(self.seeds)} seeds", key="metas")


def draw_noise(rng: np.random.Generator, m: int, noise_std: float, extra=None) -> np.ndarray:
    """The next ``m`` samples of a run's measurement disturbance: white noise from the
    run's noise generator ``rng`` (:attr:`Loop.rng_noise`; none if ``noise_std`` is 0;
    drawn in order, so chunked draws equal one draw) plus ``extra``."""
    noise = (rng.standard_normal(m) * noise_std) if noise_std > 0 else np.zeros(m)
    if extra is not None:
        noise = noise + extra
    return noise


def as_compensator(compensator):
    """``compensator`` as a :class:`~nnbc.compensators.base.Compensator`: a configuration
    as it is, ``None`` as it is (the loop's default, constant bias at the identified zone
    centre), a registered name (``"nn-tracking-sigma"``) built with its default options by
    :func:`~nnbc.compensators.base.make_compensator`; anything else is an
    :class:`~nnbc.errors.InputError` naming the argument."""
    from nnbc.compensators.base import Compensator, make_compensator
    from nnbc.errors import InputError

    if compensator is None or isinstance(compensator, Compensator):
        return compensator
    if isinstance(compensator, str):
        return make_compensator(compensator)
    raise InputError(f"expected a Compensator (nnbc.make_compensator) or a registered name, "
                     f"got {type(compensator).__name__} {compensator!r:.60}", key="compensator")


def run_sets(plant, lead, compensator, sets, *, model=None, noise_std: float = 0.0,
             u_limits=None, decim: int = 1, chunk: int = 0, quant: float = 0.0,
             hysteresis: float = 0.0, lanes: int = 0, min_lanes: int = MIN_LANES,
             use_lanes: bool = True, on_chunk=None, initial_state=None) -> list:
    """Run every seed of every :class:`RunSet` and return one list of
    :class:`~nnbc.sim.results.SimResult` per set, each equal bit for bit to the run of its
    seed alone.

    Runs the lanes kernel supports (:func:`~nnbc.sim.lanes.lanes_supported`) go in groups
    of ``lanes`` (0: all) when a group has at least ``min_lanes`` runs and its sets share
    the sensor-hold pattern; the others (all, if ``use_lanes`` is false) run one by one.
    ``chunk``: samples per kernel call (0: the whole run; a multiple of ``decim``);
    ``on_chunk(k_end, state)``: called after every chunk of a run that runs alone (e.g.
    to trace the NN weights).  ``initial_state``: a result's ``final_state`` that the
    only run of the call continues (:meth:`~nnbc.sim.loop.Loop.restore`).
    """
    check_settings(decim=decim, chunk=chunk, noise_std=noise_std, quant=quant,
                   hysteresis=hysteresis)
    compensator = as_compensator(compensator)
    if not sets:
        return []
    n = sets[0].inputs.n
    if any(st.inputs.n != n for st in sets):
        from nnbc.errors import InputError

        raise InputError("the references of a call need one length", key="reference")
    runs = [(si, sd, m) for si, st in enumerate(sets)
            for sd, m in zip(st.seeds, st.metas, strict=True)]
    out = [[] for _ in sets]
    if not runs:
        return out
    for st in sets:
        st.inputs.start(decim)
    loops = [Loop(plant, lead, compensator, n, model=model, seed=sd, decim=decim,
                  u_limits=u_limits) for _, sd, _ in runs]
    if initial_state is not None:
        if len(loops) != 1:
            raise InputError("continues one run only", key="initial_state")
        loops[0].restore(initial_state)
        use_lanes = False
    step = chunk if chunk else n
    bounds = [(k0, min(n, k0 + step)) for k0 in range(0, n, step)]
    # which runs share lanes: those the lanes kernel supports, whose sets share the
    # sensor-hold pattern of the first of them, in groups of at least min_lanes
    ok = [i for i, lp in enumerate(loops) if use_lanes and lanes_supported(lp)]
    if ok:
        first = sets[runs[ok[0]][0]].inputs
        ok = [i for i in ok if sets[runs[i][0]].inputs.same_hold(first)]
    width = lanes if lanes > 0 else len(loops)
    groups = [g for g in (ok[g0:g0 + width] for g0 in range(0, len(ok), width))
              if len(g) >= max(1, min_lanes)]
    laned = {i for g in groups for i in g}
    done = [None] * len(runs)
    for i, (si, _, _) in enumerate(runs):
        if i in laned:
            continue
        lp = loops[i]
        for k0, k1 in bounds:
            ref, a, b, extra, hold = sets[si].inputs.chunk(k0, k1)
            noise = draw_noise(lp.rng_noise, k1 - k0, noise_std, extra)
            alive = lp.advance(k0, ref, a, b, noise, hold, quant, hysteresis)
            if on_chunk is not None:
                on_chunk(lp.k_done, lp.cs)
            if not alive:
                break
        done[i] = lp.result(sets[si].inputs.ref_log(decim), runs[i][2])
    for g in groups:
        group = [loops[i] for i in g]
        used = sorted({runs[i][0] for i in g})
        col_of = {si: c for c, si in enumerate(used)}
        lanes_ = Lanes(group, cols=[col_of[runs[i][0]] for i in g])
        for k0, k1 in bounds:
            chunks = [sets[si].inputs.chunk(k0, k1) for si in used]
            REF, A, B = (np.ascontiguousarray(np.stack([c[q] for c in chunks], axis=1))
                         for q in range(3))
            if noise_std > 0 or any(c[3] is not None for c in chunks):
                noise = np.ascontiguousarray(np.stack(
                    [draw_noise(lp.rng_noise, k1 - k0, noise_std,
                                chunks[col_of[runs[i][0]]][3])
                     for i, lp in zip(g, group, strict=True)], axis=1))
            else:
                noise = np.empty((0, len(group)))
            if not lanes_.advance(k0, REF, A, B, noise, chunks[0][4], quant, hysteresis):
                break
        for i, lp in zip(g, lanes_.finish(), strict=True):
            si = runs[i][0]
            done[i] = lp.result(sets[si].inputs.ref_log(decim), runs[i][2])
    for (si, _, _), r in zip(runs, done, strict=True):
        out[si].append(r)
    return out
