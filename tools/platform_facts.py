"""Re-measures the platform facts in docs/facts.md that a short run can check (about 20 s on 2 cores):

  launch   the cost of launching one two-thread numba ``prange`` loop under each threading layer
           (omp, tbb, workqueue), each in its own process (a process can load only one layer);
  triad    STREAM-style triad a = b + s c over 3 x 2^24 float64 arrays with two threads (GB/s);
  gather   trilinear samples of a staggered 128^3 grid (u, v, w on their faces) at 10^6 random points plus a
           drag update, the points unsorted and sorted by cell, two threads (points per second).

Run: ``.venv/bin/python tools/platform_facts.py`` (prints one line per measurement). Run it on an idle machine:
another process holding the cores slows every number, the two-thread launch by orders of magnitude.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time

LAYERS = ("omp", "tbb", "workqueue")


def _launch_child() -> None:
    import numba as nb
    import numpy as np

    @nb.njit(parallel=True, cache=False)
    def tiny(a):
        for i in nb.prange(a.size):
            a[i] += 1.0

    nb.set_num_threads(2)
    a = np.zeros(2)
    tiny(a)
    times = []
    for _ in range(2000):
        start = time.perf_counter()
        tiny(a)
        times.append(time.perf_counter() - start)
    times.sort()
    print(f"{nb.threading_layer()} {1e6 * times[len(times) // 2]:.1f}")


def launch() -> None:
    for layer in LAYERS:
        env = dict(os.environ, NUMBA_THREADING_LAYER=layer, NUMBA_NUM_THREADS="2")
        done = subprocess.run([sys.executable, __file__, "--launch-child"], capture_output=True, text=True, env=env)
        if done.returncode:
            print(f"launch  {layer:9s} not available ({done.stderr.strip().splitlines()[-1:]})")
            continue
        got, micro = done.stdout.split()
        print(f"launch  {layer:9s} median {float(micro):8.1f} us per two-thread prange launch (layer {got})")


def triad() -> None:
    import numba as nb
    import numpy as np

    @nb.njit(parallel=True, fastmath=False)
    def kernel(a, b, c, s):
        for i in nb.prange(a.size):
            a[i] = b[i] + s * c[i]

    nb.set_num_threads(min(2, nb.config.NUMBA_NUM_THREADS))
    n = 1 << 24
    a, b, c = np.zeros(n), np.ones(n), np.full(n, 2.0)
    kernel(a, b, c, 3.0)
    best = min(_timed(kernel, a, b, c, 3.0) for _ in range(10))
    print(f"triad   {3 * 8 * n / best / 1e9:.1f} GB/s, {nb.get_num_threads()} threads (best of 10)")


def _timed(function, *args) -> float:
    start = time.perf_counter()
    function(*args)
    return time.perf_counter() - start


def gather() -> None:
    import numba as nb
    import numpy as np

    @nb.njit(inline="always")
    def sample(field, x, y, z):
        i, j, k = int(x), int(y), int(z)
        i = min(max(i, 0), field.shape[0] - 2)
        j = min(max(j, 0), field.shape[1] - 2)
        k = min(max(k, 0), field.shape[2] - 2)
        fx, fy, fz = x - i, y - j, z - k
        c00 = field[i, j, k] * (1 - fx) + field[i + 1, j, k] * fx
        c10 = field[i, j + 1, k] * (1 - fx) + field[i + 1, j + 1, k] * fx
        c01 = field[i, j, k + 1] * (1 - fx) + field[i + 1, j, k + 1] * fx
        c11 = field[i, j + 1, k + 1] * (1 - fx) + field[i + 1, j + 1, k + 1] * fx
        return (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz

    @nb.njit(parallel=True)
    def step(u, v, w, p, vel, dt, k):
        for n in nb.prange(p.shape[0]):
            x, y, z = p[n, 0], p[n, 1], p[n, 2]
            ua = sample(u, x, y - 0.5, z - 0.5)   # u on x faces: offset half a cell in y and z
            va = sample(v, x - 0.5, y, z - 0.5)
            wa = sample(w, x - 0.5, y - 0.5, z)
            vel[n, 0] += dt * k * (ua - vel[n, 0])
            vel[n, 1] += dt * (k * (va - vel[n, 1]) - 9.81)
            vel[n, 2] += dt * k * (wa - vel[n, 2])

    nb.set_num_threads(min(2, nb.config.NUMBA_NUM_THREADS))
    rng = np.random.default_rng(0)
    m = 128
    u, v, w = (rng.standard_normal((m + 1, m + 1, m + 1)).astype(np.float32) for _ in range(3))
    points = rng.uniform(0, m, (1_000_000, 3))
    cells = points.astype(np.int64)
    order = np.argsort((cells[:, 0] * m + cells[:, 1]) * m + cells[:, 2], kind="stable")
    for label, p in (("unsorted", points), ("sorted by cell", np.ascontiguousarray(points[order]))):
        vel = np.zeros_like(p)
        step(u, v, w, p, vel, 1e-3, 5.0)
        best = min(_timed(step, u, v, w, p, vel, 1e-3, 5.0) for _ in range(5))
        print(f"gather  {label:15s} {len(p) / best:.3g} points/s, {nb.get_num_threads()} threads (best of 5)")


if __name__ == "__main__":
    if sys.argv[1:] == ["--launch-child"]:
        _launch_child()
    else:
        os.environ.setdefault("NUMBA_THREADING_LAYER", "omp")
        launch()
        triad()
        gather()
