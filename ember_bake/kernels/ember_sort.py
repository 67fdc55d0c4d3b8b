"""Ember storage order: sort keys by bricks of grid cells and one-pass parallel gathers (see
:meth:`ember_bake.solvers.embers.EmberSolver._compact` and docs/embers.md, "Performance")."""
import numba as nb
import numpy as np

from ember_bake.kernels.ember_model import PARALLEL_MIN

SORT_BRICK = 16  # cells per side of the bricks embers are sorted by (see ``sort_keys``)


def brick_shape(cells):
    """Cells per side (bx, by, bz) of the sorting bricks of a grid of ``cells``: SORT_BRICK, or the whole axis
    where it is shorter (2D: bz = 1)."""
    return tuple(min(SORT_BRICK, int(n)) for n in cells)


def sort_key_count(cells):
    """The keys ``sort_keys`` gives in a grid of ``cells`` are in [0, this)."""
    bricks = brick_shape(cells)
    return int(np.prod([-(-int(n) // b) * b for n, b in zip(cells, bricks)]))


@nb.njit(parallel=True, cache=True)
def _sort_keys_kernel(pos, slots, ox, oy, oz, dx, nx, ny, nz, bx, by, bz, out):
    nby = (ny + by - 1) // by
    nbz = (nz + bz - 1) // bz
    for q in nb.prange(slots.shape[0]):
        p = slots[q]
        i = _clamped_cell(pos[p, 0], ox, dx, nx)
        j = _clamped_cell(pos[p, 1], oy, dx, ny)
        k = _clamped_cell(pos[p, 2], oz, dx, nz)
        brick = ((i // bx) * nby + j // by) * nbz + k // bz
        out[q] = brick * (bx * by * bz) + ((i % bx) * by + j % by) * bz + k % bz


@nb.njit(inline="always", cache=True)
def _clamped_cell(x, origin, dx, n):
    g = (x - origin) / dx
    if not g > 0.0:  # also NaN
        g = 0.0
    return int(min(g, n - 1.0))


def sort_keys(position, slots, *, origin, dx, cells):
    """The key (int64) :meth:`EmberSolver._compact` sorts the embers ``position[slots]`` by in a grid of
    ``cells`` (positions clamped into it, NaN to the first cell): bricks of SORT_BRICK^3 cells in row-major
    order, and the cells row-major within each brick.

    Neighbouring embers then read neighbouring air samples. Bricks rather than plain row-major cells keep
    that true as the embers move: a run of embers from one row of cells, sheared apart, soon reads whole
    planes of the grid (the step cost rose 70 % in 200 steps in ``benchmarks/embers.py``'s swirl), while a
    brick's embers spread into its neighbours only (under 10 % in 200 steps)."""
    bx, by, bz = brick_shape(cells)
    out = np.empty(slots.shape[0], dtype=np.int64)
    _sort_keys_kernel(position, np.ascontiguousarray(slots, dtype=np.int64), float(origin[0]), float(origin[1]),
                      float(origin[2]), float(dx), int(cells[0]), int(cells[1]), int(cells[2]), bx, by, bz, out)
    return out


@nb.njit(parallel=True, cache=True)
def _gather_rows(array, order, out):
    columns = array.shape[1]
    for q in nb.prange(order.shape[0]):
        row = order[q]
        for c in range(columns):
            out[q, c] = array[row, c]


def gathered(array, order):
    """A new array shaped like ``array`` whose first ``len(order)`` rows are ``array[order]`` (the rest left
    unset): one parallel pass, reading in ``order`` and writing in sequence."""
    out = np.empty_like(array)
    rows = order.shape[0]
    if rows < PARALLEL_MIN:
        np.take(array, order, axis=0, out=out[:rows])
    else:
        _gather_rows(array.reshape(array.shape[0], -1), np.ascontiguousarray(order, dtype=np.int64),
                     out.reshape(out.shape[0], -1))
    return out
