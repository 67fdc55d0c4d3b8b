"""Fixed-radius neighbour search: a uniform cell grid filled by a counting sort.

The particles' bounding box is cut into cubic cells of edge ``cell_size >= radius`` (m); the linear cell index
is ``c = ix + nx (iy + ny iz)`` (x fastest). A counting sort gives ``order`` (particle indices grouped by cell,
stable, so ties keep their input order) and ``cell_start`` (``nx ny nz + 1`` offsets): the particles of cell
``c`` are ``order[cell_start[c]:cell_start[c + 1]]``.

Solvers permute their particle arrays by ``order`` so that a cell's particles are contiguous, and the three
cells ``ix - 1 .. ix + 1`` of one (iy, iz) row then form ONE contiguous index range: a neighbour loop visits 9
ranges in 3D (3 in 2D) instead of 27 cells. :func:`row_range` gives that range; the SPH kernels use it.
With ``reach = 2`` the cells are half the radius and a search visits 5 x 5 rows of 5 cells: fewer candidates.

Everything is deterministic (no atomics, no parallel scatter), so a resumed bake repeats bit for bit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

# Upper bound on the cells of one search grid, as a multiple of the particle count (plus a floor): when the
# particles spread far apart the cells grow (a larger cell is still correct, only slower).
CELLS_PER_PARTICLE = 8
MIN_CELL_BUDGET = 4096
COUNTING_SORT_CELLS = 8  # stable_order_by_cell counts into cells up to this many per item, else argsort


@dataclass(frozen=True)
class CellGrid:
    """A search grid: ``lower`` corner (m), ``cell_size`` (m), ``dims`` (nx, ny, nz), ``reach`` (cells searched
    on each side), ``cell_start`` (int64,
    nx*ny*nz + 1), ``order`` (int64, N: particle indices sorted by cell) and ``cell_of`` (int64, N: each input
    particle's linear cell index)."""

    lower: tuple
    cell_size: float
    dims: tuple
    reach: int
    cell_start: np.ndarray
    order: np.ndarray
    cell_of: np.ndarray


@nb.njit(cache=True)
def _bounds(positions, lower, upper):
    n = positions.shape[0]
    for a in range(3):
        lower[a] = np.inf
        upper[a] = -np.inf
    for p in range(n):
        for a in range(3):
            x = positions[p, a]
            if x < lower[a]:
                lower[a] = x
            if x > upper[a]:
                upper[a] = x


@nb.njit(cache=True)
def _cell_indices(positions, lx, ly, lz, inv_cell, nx, ny, nz, cell_of):
    """Linear cell index of each particle (clamped into the grid)."""
    for p in range(positions.shape[0]):
        ix = min(max(int((positions[p, 0] - lx) * inv_cell), 0), nx - 1)
        iy = min(max(int((positions[p, 1] - ly) * inv_cell), 0), ny - 1)
        iz = min(max(int((positions[p, 2] - lz) * inv_cell), 0), nz - 1)
        cell_of[p] = ix + nx * (iy + ny * iz)


@nb.njit(cache=True)
def _counting_sort(cell_of, cell_count, cell_start, order):
    """Stable counting sort of particle indices by cell: fills ``cell_start`` (cell_count + 1) and ``order``."""
    for c in range(cell_count + 1):
        cell_start[c] = 0
    for p in range(cell_of.shape[0]):
        cell_start[cell_of[p] + 1] += 1
    for c in range(cell_count):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:-1].copy()
    for p in range(cell_of.shape[0]):
        c = cell_of[p]
        order[fill[c]] = p
        fill[c] += 1


@nb.njit(inline="always", cache=True)
def cell_coordinates(x, y, z, lx, ly, lz, inv_cell, nx, ny, nz):
    """Integer cell coordinates (ix, iy, iz) of a point, clamped into the grid."""
    ix = min(max(int((x - lx) * inv_cell), 0), nx - 1)
    iy = min(max(int((y - ly) * inv_cell), 0), ny - 1)
    iz = min(max(int((z - lz) * inv_cell), 0), nz - 1)
    return ix, iy, iz


@nb.njit(inline="always", cache=True)
def row_range(cell_start, ix, iy, iz, nx, ny, reach):
    """Sorted-index range [begin, end) of the cells ix-reach .. ix+reach (clamped) of row (iy, iz)."""
    row = nx * (iy + ny * iz)
    first = max(ix - reach, 0)
    last = min(ix + reach, nx - 1)
    return cell_start[row + first], cell_start[row + last + 1]


@nb.njit(parallel=True, cache=True)
def _neighbour_table(sorted_positions, cell_start, lx, ly, lz, inv_cell, nx, ny, nz, reach, radius2, table,
                     counts):
    """Fill ``table[i, :counts[i]]`` with the sorted indices of i's neighbours (itself excluded); a count
    reaching the table's width means it overflowed (the last column is scratch; the caller widens it and
    runs again)."""
    n = sorted_positions.shape[0]
    last = table.shape[1] - 1
    for i in nb.prange(n):
        xi = sorted_positions[i, 0]
        yi = sorted_positions[i, 1]
        zi = sorted_positions[i, 2]
        ix, iy, iz = cell_coordinates(xi, yi, zi, lx, ly, lz, inv_cell, nx, ny, nz)
        k = 0
        for cz in range(max(iz - reach, 0), min(iz + reach + 1, nz)):
            for cy in range(max(iy - reach, 0), min(iy + reach + 1, ny)):
                begin, end = row_range(cell_start, ix, cy, cz, nx, ny, reach)
                for j in range(begin, end):
                    dx = xi - sorted_positions[j, 0]
                    dy = yi - sorted_positions[j, 1]
                    dz = zi - sorted_positions[j, 2]
                    table[i, min(k, last)] = j  # branch-free: the slot advances only on a hit
                    k += (dx * dx + dy * dy + dz * dz < radius2) & (j != i)
        counts[i] = k


def build_cell_grid(*, positions: np.ndarray, radius: float, dimension: int = 3, reach: int = 1,
                    max_cells: int | None = None) -> CellGrid:
    """The search grid for ``positions`` (N, 3) m and search ``radius`` (m).

    Cells have edge ``max(radius / reach, (box volume / max_cells)^(1/d))``: a search visits the cells within
    ``reach`` of a particle's own along each axis (``reach = 2`` halves the cells and scans about 40% fewer
    candidates in 3D). ``max_cells`` defaults to ``max(MIN_CELL_BUDGET, CELLS_PER_PARTICLE N)`` (times
    ``reach^d``). In 2D (``dimension=2``) the grid has one layer in z.
    """
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    n = positions.shape[0]
    axes = 3 if dimension == 3 else 2
    if max_cells is None:
        max_cells = max(MIN_CELL_BUDGET, CELLS_PER_PARTICLE * n) * reach ** axes
    lower = np.zeros(3)
    upper = np.zeros(3)
    if n:
        _bounds(positions, lower, upper)
    else:
        lower[:] = 0.0
        upper[:] = 0.0
    extent = upper - lower
    cell = float(radius) / reach
    volume = float(np.prod(extent[:axes] + cell))
    cell = max(cell, (volume / max_cells) ** (1.0 / axes))
    while True:
        dims = [int(extent[a] // cell) + 1 for a in range(axes)] + ([1] if axes == 2 else [])
        if dims[0] * dims[1] * dims[2] <= max_cells or n == 0:
            break
        cell *= 1.1
    nx, ny, nz = dims
    cell_of = np.empty(n, dtype=np.int64)
    _cell_indices(positions, lower[0], lower[1], lower[2], 1.0 / cell, nx, ny, nz, cell_of)
    cell_start = np.empty(nx * ny * nz + 1, dtype=np.int64)
    order = np.empty(n, dtype=np.int64)
    _counting_sort(cell_of, nx * ny * nz, cell_start, order)
    return CellGrid(lower=tuple(float(v) for v in lower), cell_size=cell, dims=(nx, ny, nz), reach=int(reach),
                    cell_start=cell_start, order=order, cell_of=cell_of)


def neighbour_table(*, sorted_positions: np.ndarray, grid: CellGrid, radius: float, width: int = 64):
    """Neighbours closer than ``radius`` (m) of particles already SORTED by ``grid``.

    Returns ``(table, counts)``: ``table[i, :counts[i]]`` (int32) are i's neighbours (sorted indices, ascending
    within each visited row of cells, itself excluded). The table widens itself when a particle has more
    than ``width`` neighbours.
    """
    n = sorted_positions.shape[0]
    while True:
        table = np.empty((n, width), dtype=np.int32)
        counts = np.zeros(n, dtype=np.int64)
        _neighbour_table(sorted_positions, grid.cell_start, grid.lower[0], grid.lower[1], grid.lower[2],
                         1.0 / grid.cell_size, grid.dims[0], grid.dims[1], grid.dims[2], grid.reach,
                         float(radius) ** 2, table, counts)
        most = int(counts.max()) if n else 0
        if most < width:
            return table, counts
        width = most + 8


def neighbour_lists(*, positions: np.ndarray, radius: float, dimension: int = 3, reach: int = 1):
    """All pairs closer than ``radius`` (m), as compressed lists in the INPUT order of ``positions``.

    Returns ``(offsets, neighbours)``: the neighbours of particle ``i`` (itself excluded) are
    ``neighbours[offsets[i]:offsets[i + 1]]``, ascending. Meant for tests and tools; the SPH solver walks the
    cell grid directly.
    """
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    grid = build_cell_grid(positions=positions, radius=radius, dimension=dimension, reach=reach)
    sorted_positions = np.ascontiguousarray(positions[grid.order])
    table, counts = neighbour_table(sorted_positions=sorted_positions, grid=grid, radius=radius, width=8)
    n = positions.shape[0]
    out_counts = np.empty(n, dtype=np.int64)
    out_counts[grid.order] = counts
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(out_counts, out=offsets[1:])
    out = np.empty(offsets[-1], dtype=np.int64)
    for s in range(n):
        p = grid.order[s]
        out[offsets[p]:offsets[p + 1]] = np.sort(grid.order[table[s, :counts[s]]])
    return offsets, out


def brute_force_lists(*, positions: np.ndarray, radius: float):
    """The same lists as :func:`neighbour_lists` by testing every pair (O(N^2); the tests' reference)."""
    positions = np.asarray(positions, dtype=np.float64)
    n = positions.shape[0]
    offsets = [0]
    out = []
    for i in range(n):
        d2 = np.sum((positions - positions[i]) ** 2, axis=1)
        near = np.nonzero(d2 < radius * radius)[0]
        near = near[near != i]
        out.append(near)
        offsets.append(offsets[-1] + near.size)
    return np.asarray(offsets, dtype=np.int64), (np.concatenate(out) if out else np.zeros(0, np.int64))


def stable_order_by_cell(cell_of: np.ndarray, cell_count: int) -> np.ndarray:
    """The permutation (int64) that sorts ``cell_of`` (int64 cell indices in [0, cell_count)) stably: the same
    as ``np.argsort(cell_of, kind="stable")``. A counting sort, O(N + cells), when the cells are no more
    than ``COUNTING_SORT_CELLS`` per item (its cell table would otherwise outweigh the items), else argsort."""
    cell_of = np.ascontiguousarray(cell_of, dtype=np.int64)
    if cell_count > COUNTING_SORT_CELLS * max(cell_of.shape[0], 1):
        return np.argsort(cell_of, kind="stable")
    cell_start = np.empty(int(cell_count) + 1, dtype=np.int64)
    order = np.empty(cell_of.shape[0], dtype=np.int64)
    _counting_sort(cell_of, int(cell_count), cell_start, order)
    return order
