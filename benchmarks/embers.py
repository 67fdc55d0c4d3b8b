"""Ember throughput: ember-steps per second of EmberSolver.step (interpolation + drag + cooling + bookkeeping).

The paper model (Schiller-Naumann drag with the ember density, trilinear air from a staggered grid,
exponential cooling) on N embers spread uniformly through a 3D grid whose air is a smooth swirling field, at
1 thread and at every thread numba has. The embers never die here (extinction at 10 K, no culling), so each
step does the same work; the first steps (numba compiling or loading its cache, the first sort) are not
timed. Embers are re-sorted by cell every SORT_EVERY steps inside the solver, as in a bake, and each timed
window is a whole number of those, so the sorting is paid for in the numbers. Each row also carries the
CPU-time rate (``cpu_rate``: process CPU seconds per step, scaled to the row's thread count) and the load
average: on a shared machine the wall rate measures the neighbours too.
Target: >= 40e6 ember-steps/s for 1e6 embers on 2 cores. The rows use the scene default scheme (``adaptive``);
``embers.scheme_cost`` times it side by side with the first-order paper kernel (``exponential``), alternating
windows so that both see the same spells of a drifting VM, and reports the cost ratio (issue #12: <= 1.25).
Also: the same at 32^3 and 256^3 (the cost should not depend on the grid beyond interpolation's cache misses),
the two-sample midpoint scheme, and the general kernel with what `model: physical` turns on. Timings are noisy
on a shared machine.
"""
from __future__ import annotations

import os
import time
from types import SimpleNamespace

import numba
import numpy as np

from ember_bake.kernels.staggered import cell_centres
from ember_bake.scene.sections.embers import EMBERS
from ember_bake.solvers.embers import SORT_EVERY, EmberSolver

DEFAULT_SCHEME = next(key.default for key in EMBERS.keys if key.name == "scheme")


def make_air(resolution: int):
    """A 2 m cube of ``resolution`` cells with a smooth swirling updraft (|u| ~ 1-3 m/s)."""
    dx = 2.0 / resolution
    cells = (resolution,) * 3
    origin = (-1.0, 0.0, -1.0)
    fields = []
    for axis, offset in enumerate(((0.0, 0.5, 0.5), (0.5, 0.0, 0.5), (0.5, 0.5, 0.0))):
        x, y, z = np.broadcast_arrays(*cell_centres(cells, origin, dx, offset))
        if axis == 0:
            fields.append(-2.0 * z + 0.3 * np.sin(3.0 * y))
        elif axis == 1:
            fields.append(1.5 + 0.5 * np.cos(2.0 * x) * np.cos(2.0 * z))
        else:
            fields.append(2.0 * x + 0.3 * np.cos(3.0 * y))
    u, v, w = (np.ascontiguousarray(f, dtype=np.float64) for f in fields)
    return SimpleNamespace(u=u, v=v, w=w, origin=origin, dx=dx)


# The general kernel's cost: what `embers.model: physical` turns on (physical drag, cooling and burning,
# ground contacts).
PHYSICAL = {"drag_density": "air", "cooling": "physical", "burning": True, "ground": True}


def make_solver(count: int, air, *, scheme: str = DEFAULT_SCHEME, seed: int = 0, model: str = "paper"
                ) -> EmberSolver:
    rng = np.random.default_rng(seed)
    options = PHYSICAL if model == "physical" else {}
    solver = EmberSolver(air=air, dt=1e-3, extinction_temperature=10.0, surrounding_temperature=5.0,
                         scheme=scheme, max_count=count, **options)
    positions = rng.uniform((-0.9, 0.1, -0.9), (0.9, 1.9, 0.9), size=(count, 3))
    births = {"ids": np.arange(count, dtype=np.uint64), "position": positions, "velocity": np.zeros((count, 3)),
              "diameter": np.full(count, solver.diameter), "temperature": rng.uniform(1100.0, 1200.0, count),
              "spin": np.zeros((count, 3))}
    solver._append(births)  # noqa: SLF001 - a benchmark fills the solver without a birth process
    # Random births arrive unsorted; a bake sorts them by cell within SORT_EVERY steps. Sort now, so the
    # few timed steps see the steady state.
    solver._compact(sort=True)  # noqa: SLF001
    return solver


def ember_steps_per_second(count: int, resolution: int, threads: int, steps: int, scheme=DEFAULT_SCHEME,
                           detail=False, model="paper"):
    """Best of three windows of ``steps`` steps (a multiple of SORT_EVERY includes its share of sorting).

    With ``detail`` returns (wall rate, CPU-time rate): the process CPU time per step scaled to ``threads``
    full cores - on a shared machine the wall rate also measures the neighbours; the CPU rate is what the
    code costs (it overstates the wall rate an idle machine gives by the parallel loop's spin-waiting, not
    understates it)."""
    air = make_air(resolution)
    solver = make_solver(count, air, scheme=scheme, model=model)
    previous = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        for _ in range(3):  # compile / load the cache, first sort
            solver.step(1e-3)
        best = cpu_best = float("inf")
        for _ in range(3):  # best of three: the machine is shared
            started, cpu_started = time.perf_counter(), time.process_time()
            for _ in range(steps):
                solver.step(1e-3)
            best = min(best, (time.perf_counter() - started) / steps)
            cpu_best = min(cpu_best, (time.process_time() - cpu_started) / steps)
    finally:
        numba.set_num_threads(previous)
    if solver.alive_count() != count:
        raise RuntimeError("benchmark embers died; the timing would be wrong")
    if detail:
        return count / best, count * threads / cpu_best
    return count / best


def _steps(count: int, quick: bool) -> int:
    # Whole sorting windows (one compaction + sort each) for the large counts; a few for the small ones.
    return SORT_EVERY * (1 if quick or count >= 100_000 else 3)


def _row(name, count, resolution, threads, scheme, steps, model="paper"):
    rate, cpu_rate = ember_steps_per_second(count, resolution, threads, steps, scheme=scheme, detail=True,
                                            model=model)
    return {"name": name, "value": rate, "unit": "ember-steps/s",
            "params": {"embers": count, "grid": f"{resolution}^3", "threads": threads, "scheme": scheme,
                       "model": model, "cpu_rate": float(f"{cpu_rate:.4g}"),
                       "load": round(os.getloadavg()[0], 2)}}


def scheme_cost(count: int, resolution: int, threads: int, steps: int, schemes, windows: int = 5) -> dict:
    """Best wall rate (ember-steps/s) of each scheme over ``windows`` windows of ``steps`` steps, the schemes'
    windows alternating (A B A B ...) so that a slow spell of the machine falls on both."""
    air = make_air(resolution)
    solvers = {scheme: make_solver(count, air, scheme=scheme) for scheme in schemes}
    previous = numba.get_num_threads()
    numba.set_num_threads(threads)
    best = {scheme: float("inf") for scheme in schemes}
    try:
        for solver in solvers.values():
            for _ in range(3):
                solver.step(1e-3)
        for _ in range(windows):
            for scheme, solver in solvers.items():
                started = time.perf_counter()
                for _ in range(steps):
                    solver.step(1e-3)
                best[scheme] = min(best[scheme], (time.perf_counter() - started) / steps)
    finally:
        numba.set_num_threads(previous)
    return {scheme: count / seconds for scheme, seconds in best.items()}


def run(quick: bool) -> list:
    rows = []
    parallel = numba.config.NUMBA_NUM_THREADS
    counts = (10_000, 100_000) if quick else (10_000, 100_000, 1_000_000)
    thread_counts = sorted({1, parallel})
    for count in counts:
        for threads in thread_counts:
            rows.append(_row(f"embers.step.{count}", count, 128, threads, DEFAULT_SCHEME, _steps(count, quick)))
    big = counts[-1]
    for resolution in ((32,) if quick else (32, 256)):
        rows.append(_row(f"embers.step.{big}.grid{resolution}", big, resolution, parallel, DEFAULT_SCHEME,
                         _steps(big, quick)))
    rates = scheme_cost(big, 128, parallel, _steps(big, quick) // (4 if big >= 1_000_000 else 1),
                        (DEFAULT_SCHEME, "exponential"), windows=3 if quick else 6)
    params = {"embers": big, "grid": "128^3", "threads": parallel, "load": round(os.getloadavg()[0], 2),
              "windows": "alternating, best of each"}
    for scheme, rate in rates.items():
        rows.append({"name": f"embers.scheme_cost.{scheme}", "value": rate, "unit": "ember-steps/s",
                     "params": {**params, "scheme": scheme}})
    rows.append({"name": "embers.scheme_cost.ratio", "value": rates["exponential"] / rates[DEFAULT_SCHEME],
                 "unit": "x", "params": {**params, "of": f"{DEFAULT_SCHEME} over exponential (cost per ember-step)",
                                         "target": "<= 1.25"}})
    rows.append(_row(f"embers.step.{big}.midpoint", big, 128, parallel, "exponential_midpoint", _steps(big, quick)))
    rows.append(_row(f"embers.step.{big}.physical", big, 128, parallel, DEFAULT_SCHEME, _steps(big, quick),
                     model="physical"))
    return rows


if __name__ == "__main__":
    import sys

    for row in run(quick="--quick" in sys.argv):
        print(f"{row['name']:<34} {row['value']:>14.4g} {row['unit']}  {row['params']}")
