"""Size guard: the memory and time a job will take, estimated before anything is allocated.

Every command checks its job against a memory limit (``--max-memory``; default half of
the machine's available memory, :func:`default_limit`) before it builds a time grid or
a run: a scenario's durations and sample time when it is loaded
(:func:`check_samples`), a whole scenario run (:func:`scenario_estimate`), the
robustness study and a sweep's plan.  Beyond the limit the job is refused with one
:class:`~nnbc.errors.InputError` naming the key, the estimate and how to shrink it.

The model (docs/outputs.md has the measurements it was checked against):

* a run of ``n`` samples logged every ``decim``-th sample keeps ``LOG_BYTES`` bytes per
  logged sample while it runs (the logs, the result's arrays and the metrics'
  temporaries); the runs of a task (one experiment x compensator, all its conditions
  and seeds, in lanes) are held together;
* the inputs of a task: ``INPUT_BYTES`` per sample (time, reference, hold, edges) plus a
  noise array per run when there is noise;
* the representative runs (seed 0) keep their full traces for the figures
  (``TRACE_BYTES`` per logged sample);
* a process starts at ``BASE_BYTES`` (numpy, numba, the compiled kernels).

Time: ``NS_NN`` per sample for the NN compensators, ``NS_CLASSICAL`` for the others,
divided among the workers.
"""

from __future__ import annotations

import math
import os

from nnbc.errors import InputError

LOG_BYTES = 64
INPUT_BYTES = 24
TRACE_BYTES = 32
BASE_BYTES = 250e6
NS_NN = 300e-9
NS_CLASSICAL = 80e-9
#: Jobs estimated longer than this [s] print their estimate before they start.
ANNOUNCE_SECONDS = 20.0

_LIMIT: float | None = None


def default_limit() -> float:
    """Half of ``MemAvailable`` (Linux), else half of the physical memory, else 4 GB."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return 0.5 * int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return 0.5 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 4e9


def limit() -> float:
    """The memory limit in bytes (set by :func:`set_limit`, else :func:`default_limit`)."""
    return default_limit() if _LIMIT is None else _LIMIT


def set_limit(nbytes: float | None) -> None:
    """Set the memory limit [bytes] the checks refuse above (None: the default share of
    RAM)."""
    global _LIMIT
    _LIMIT = None if nbytes is None else float(nbytes)


def parse_size(text: str, flag: str = "--max-memory") -> float:
    """``"2G"``, ``"500M"``, ``"1.5GB"``, ``"800MiB"`` or a number of bytes."""
    s = str(text).strip().upper().replace("IB", "").rstrip("B")
    mult = {"K": 1e3, "M": 1e6, "G": 1e9, "T": 1e12}
    try:
        if s and s[-1] in mult:
            val = float(s[:-1]) * mult[s[-1]]
        else:
            val = float(s)
    except ValueError:
        raise InputError(f"expected a size such as 2G or 500M, got {text!r}",
                         source=flag) from None
    if not (math.isfinite(val) and val > 0):
        raise InputError(f"must be a positive size, got {text!r}", source=flag)
    return val


def human(nbytes: float) -> str:
    """A byte count as kB, MB, GB or TB with three digits."""
    for unit, f in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if nbytes >= f:
            return f"{nbytes / f:.3g} {unit}"
    return f"{nbytes / 1e3:.3g} kB"


def human_time(seconds: float) -> str:
    """A duration as s, min, h or days."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 3 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.3g} days"


def _limit_text() -> str:
    return f"--max-memory {human(limit())}"


def check_samples(duration: float, ts: float, *, source: str, key: str) -> int:
    """The number of samples ``round(duration / ts)``, refused before any array exists if
    one run's logs alone would pass the limit."""
    n = duration / ts
    need = n * (LOG_BYTES + INPUT_BYTES)
    if not math.isfinite(need) or need > limit():
        raise InputError(f"{duration:g} s at ts = {ts:g} s is {n:.3g} samples, about "
                         f"{human(need)} for one run (limit {_limit_text()}); shorten the "
                         "duration or use a model identified at a longer sample time "
                         "(simulation.decimate thins the logs only)", source=source, key=key)
    return int(round(n))


def _ns(comp) -> float:
    return NS_NN if getattr(comp, "stochastic", False) else NS_CLASSICAL


def scenario_estimate(scn, seeds: int | None = None, workers: int = 1,
                      long_runs: int = 0, long_samples: int = 0) -> dict:
    """Estimated peak memory [bytes] and time [s] of running every case of ``scn``
    (``seeds`` overrides its seed count; ``long_runs`` extra runs of ``long_samples``
    samples, logged every 50th, for the divergence check)."""
    seeds = scn.seeds if seeds is None else int(seeds)
    ts = scn.plant.ts
    decim = max(1, scn.decimate)
    n_cond = len(scn.conditions)
    task_max, kept, seconds, runs = 0.0, 0.0, 0.0, 0
    noisy = scn.noise_std > 0 or any(c.noise_std is not None for c in scn.conditions.values())
    for exp in scn.experiments.values():
        n = exp.duration / ts
        n_log = math.ceil(n / decim)
        for comp in scn.compensators.values():
            lanes = n_cond * (seeds if comp.stochastic else 1)
            runs += lanes
            task = n * INPUT_BYTES * (1 + n_cond) + lanes * n_log * LOG_BYTES
            if noisy:
                task += lanes * n * 8
            task_max = max(task_max, task)
            kept += n_cond * n_log * TRACE_BYTES
            seconds += lanes * n * _ns(comp)
    if long_runs:
        task_max = max(task_max, long_samples * INPUT_BYTES
                       + long_runs * math.ceil(long_samples / 50) * LOG_BYTES)
        seconds += long_runs * long_samples * NS_NN
        runs += long_runs
    w = max(1, int(workers))
    return {"bytes": BASE_BYTES + min(w, max(1, runs)) * task_max + kept,
            "seconds": seconds / w, "runs": runs}


def check(est: dict, *, source: str, key: str, hint: str) -> dict:
    """Refuse an estimate beyond the limit (one :class:`InputError` naming ``key``)."""
    if not math.isfinite(est["bytes"]) or est["bytes"] > limit():
        raise InputError(f"the job needs about {human(est['bytes'])} ({est['runs']:,} runs, "
                         f"~{human_time(est['seconds'])}), beyond {_limit_text()}; {hint}",
                         source=source, key=key)
    return est


def announce(est: dict, what: str, stream=None,
             threshold: float = ANNOUNCE_SECONDS) -> None:
    """Print the estimate of a job estimated to take at least ``threshold`` seconds (one
    line on stderr; ``threshold=0``: always, as ``--verbose`` does)."""
    import sys

    if est["seconds"] >= threshold:
        print(f"  {what}: {est['runs']:,} runs, estimated {human_time(est['seconds'])} and "
              f"{human(est['bytes'])} peak memory", file=stream or sys.stderr, flush=True)
