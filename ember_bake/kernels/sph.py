"""SPH sums for the burning gas: the smoothing kernel, density by summation, and the pair forces.

Kernel: the M4 cubic spline (Monaghan 1992) with smoothing length ``h`` (m) and support radius ``2h``::

    q = r / h
    W(r, h) = sigma_d * (1 - 3/2 q^2 + 3/4 q^3)   0 <= q < 1
            = sigma_d * (2 - q)^3 / 4            1 <= q < 2
            = 0                                   q >= 2
    sigma_1 = 2 / (3 h),  sigma_2 = 10 / (7 pi h^2),  sigma_3 = 1 / (pi h^3)

so that the integral of W over the line / plane / space is 1. ``grad_i W_ij = F(r_ij) (x_i - x_j)`` with
``F = (dW/dr) / r`` (1/m^(d+2)), finite at r = 0.

Sums (Monaghan 2005, "Smoothed particle hydrodynamics", Rep. Prog. Phys. 68; Cleary & Monaghan 1999 for heat):

- density      rho_i = sum_j m_j W_ij                                   (self term included)
- momentum     dv_i/dt = - sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2 + Pi_ij) grad_i W_ij
- viscosity    Pi_ij = - K_ij (v_ij . x_ij) / (rho_bar_ij (r_ij^2 + eta^2)),
               K_ij = 2 (d + 2) nu + alpha c_s h [v_ij . x_ij < 0]   (physical nu plus Monaghan's artificial)
- heat         dT_i/dt = sum_j 4 m_j kappa / (rho_i + rho_j) (T_i - T_j) (x_ij . grad_i W_ij) / (r_ij^2 + eta^2)

with ``x_ij = x_i - x_j``, ``v_ij = v_i - v_j``, ``rho_bar = (rho_i + rho_j)/2``, ``eta^2 = 0.01 h^2``. Each pair
term is antisymmetric, so total momentum and (with one c_p) total heat are conserved to round-off.

The density pass scans the cell grid of :mod:`ember_bake.kernels.neighbours` (particles sorted by cell) over
the partners j > i only (each pair once, added to both), in branch-free loops over contiguous index ranges that
vectorise, and records those partners in a half table that the force pass walks, again adding each pair's
value to both sides. Both passes run in parallel over slabs of cell layers along the slowest axis of the cell
index (:func:`slab_starts`; the partners j > i of a slab lie in it and the next one): all even slabs at once,
then all odd ones, so no two threads write the same particle and every particle receives its terms in one
fixed order. The slabs depend on the grid only, so results do not depend on the thread count and a resume
repeats bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ember_bake.kernels.libm import fma
from ember_bake.kernels.neighbours import cell_coordinates
from ember_bake.kernels.threads import threads_for

SUPPORT = 2.0  # support radius of the cubic spline, in smoothing lengths
ETA2 = 0.01  # eta^2 / h^2: keeps the viscosity and heat terms finite for close pairs
PARALLEL_MIN = 4096  # fewer particles than this run the pair passes on one thread


@nb.njit(inline="always", cache=True)
def cubic_sigma(h, dimension):
    """Normalisation sigma_d of the cubic spline (1/m^d) for smoothing length ``h`` (m)."""
    if dimension == 3:
        return 1.0 / (math.pi * h * h * h)
    if dimension == 2:
        return 10.0 / (7.0 * math.pi * h * h)
    return 2.0 / (3.0 * h)


@nb.njit(inline="always", cache=True)
def cubic_w_and_f(r, inv_h, sigma):
    """(W, F) at distance ``r`` > 0 with ``inv_h = 1/h``, branch-free: with a = (2 - q)+ and b = (1 - q)+,
    W = sigma (a^3/4 - b^3) and dW/dq = sigma (3 b^2 - 3/4 a^2), F = dW/dq / (h r)."""
    q = r * inv_h
    a = max(2.0 - q, 0.0)
    b = max(1.0 - q, 0.0)
    w = sigma * (0.25 * a * a * a - b * b * b)
    f = sigma * (3.0 * b * b - 0.75 * a * a) * inv_h / r
    return w, f


@nb.njit(inline="always", cache=True)
def cubic_w(r, h, sigma):
    """W(r, h) (1/m^d) of the cubic spline; ``sigma`` from :func:`cubic_sigma`."""
    q = r / h
    if q < 1.0:
        return sigma * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
    if q < 2.0:
        t = 2.0 - q
        return sigma * 0.25 * t * t * t
    return 0.0


@nb.njit(inline="always", cache=True)
def cubic_f(r, h, sigma):
    """F(r) = (dW/dr) / r (1/m^(d+2)); ``grad_i W_ij = F (x_i - x_j)``. Finite (-3 sigma/h^2) at r = 0."""
    q = r / h
    if q < 1.0:
        return sigma / (h * h) * (-3.0 + 2.25 * q)
    if q < 2.0:
        t = 2.0 - q
        return -0.75 * sigma * t * t / (h * r)
    return 0.0


@nb.njit(cache=True)
def _kernel_values(r, h, dimension, out):
    sigma = cubic_sigma(h, dimension)
    for p in range(r.shape[0]):
        out[p] = cubic_w(r[p], h, sigma)


@nb.njit(cache=True)
def _kernel_gradients(offsets, h, dimension, out):
    sigma = cubic_sigma(h, dimension)
    for p in range(offsets.shape[0]):
        r = math.sqrt(offsets[p, 0] ** 2 + offsets[p, 1] ** 2 + offsets[p, 2] ** 2)
        f = cubic_f(r, h, sigma)
        for a in range(3):
            out[p, a] = f * offsets[p, a]


def kernel(*, r: np.ndarray, h: float, dimension: int) -> np.ndarray:
    """W(r, h) (1/m^d) at distances ``r`` (m) in ``dimension`` 1, 2 or 3."""
    r = np.ascontiguousarray(r, dtype=np.float64).ravel()
    out = np.empty_like(r)
    _kernel_values(r, float(h), int(dimension), out)
    return out


def kernel_gradient(*, offsets: np.ndarray, h: float, dimension: int) -> np.ndarray:
    """grad W (1/m^(d+1)), shape (N, 3), at ``offsets`` = x - x_j (N, 3) m."""
    offsets = np.ascontiguousarray(offsets, dtype=np.float64).reshape(-1, 3)
    out = np.empty_like(offsets)
    _kernel_gradients(offsets, float(h), int(dimension), out)
    return out


# ------------------------------------------------------------------------------------ symmetric pair passes
@nb.njit(inline="always", cache=True)
def _gap(coordinate, cell_lower, cell, margin):
    """Distance (m) from ``coordinate`` to the cell [cell_lower, cell_lower + cell), less ``margin`` (>= 0)."""
    return max(max(cell_lower - coordinate, coordinate - cell_lower - cell) - margin, 0.0)


@nb.njit(inline="always", cache=True)
def _forward_rows(cell_start, i, xi, yi, zi, lx, ly, lz, cell, nx, ny, nz, reach, radius2, begins, ends):
    """The sorted-index ranges holding every j > i partner of ``i`` exactly once across all particles: the rest
    of i's own row after i, then the rows (cy, cz) after i's row in (z, y) order within ``reach``, each cut
    to the cells a sphere of radius^2 ``radius2`` around i can reach in it (a row no partner can be in is
    skipped; a margin of 1e-9 cells covers rounding at the cell walls). Writes them into ``begins``/``ends``
    and returns their number."""
    inv_cell = 1.0 / cell
    ix, iy, iz = cell_coordinates(xi, yi, zi, lx, ly, lz, inv_cell, nx, ny, nz)
    margin = 1e-9 * cell
    count = 0
    for cz in range(iz, min(iz + reach + 1, nz)):
        gz = _gap(zi, lz + cz * cell, cell, margin)
        y0 = iy if cz == iz else max(iy - reach, 0)
        for cy in range(y0, min(iy + reach + 1, ny)):
            gy = _gap(yi, ly + cy * cell, cell, margin)
            room = radius2 - gy * gy - gz * gz
            if room <= 0.0:
                continue
            half = math.sqrt(room) + margin
            first = max(int((xi - half - lx) * inv_cell), ix - reach, 0)
            last = min(int((xi + half - lx) * inv_cell), ix + reach, nx - 1)
            row = nx * (cy + ny * cz)
            b = i + 1 if cy == iy and cz == iz else cell_start[row + first]
            e = cell_start[row + last + 1]
            if e > b:
                begins[count] = b
                ends[count] = e
                count += 1
    return count


@nb.njit(inline="always", cache=True)
def _density_slab(x, y, z, mass, cell_start, lx, ly, lz, cell, nx, ny, nz, reach, radius2, sigma, inv_h, begin,
                  end, density, scratch, begins, ends, table, counts):
    """The density pairs of the particles ``begin <= i < end`` (one slab), in index order: see
    :func:`_density_pairs`."""
    last = table.shape[1] - 1
    for i in range(begin, end):
        xi = x[i]
        yi = y[i]
        zi = z[i]
        mi = mass[i]
        count = _forward_rows(cell_start, i, xi, yi, zi, lx, ly, lz, cell, nx, ny, nz, reach, radius2, begins,
                              ends)
        total = 0.0
        k = 0
        for r in range(count):
            b0 = begins[r]
            for j in range(b0, ends[r]):
                dx = xi - x[j]
                dy = yi - y[j]
                dz = zi - z[j]
                q = math.sqrt(dx * dx + dy * dy + dz * dz) * inv_h
                a = max(2.0 - q, 0.0)
                b = max(1.0 - q, 0.0)
                scratch[j - b0] = sigma * (0.25 * a * a * a - b * b * b)
            for j in range(b0, ends[r]):
                wj = scratch[j - b0]
                total = fma(mass[j], wj, total)  # here, in index order: a reduction in the vector loop would be
                density[j] = fma(mi, wj, density[j])  # regrouped by the vectoriser, differently with alignment
                table[i, min(k, last)] = j
                k += wj > 0.0
        counts[i] = k
        density[i] += total


@nb.njit(parallel=True, cache=True)
def _density_pairs(x, y, z, mass, cell_start, slab_start, lx, ly, lz, cell, nx, ny, nz, reach, h, dimension,
                   density, scratch, table, counts):
    """Summation density, each pair evaluated ONCE (i < j) and added to both, in parallel over slabs.

    ``slab_start`` (slabs + 1) cuts the sorted particles into slabs of at least ``reach`` cell layers along the
    slowest axis of the cell index (:func:`slab_starts`), so the partners j > i of a particle of slab s lie in
    slabs s and s + 1. All even slabs run at once, then all odd slabs: no two threads write the same
    particle, and each particle receives its terms in one fixed order (its own slab's in index order and the
    slab before's in index order, the even one first) whatever the thread count. Per range of candidates a
    branch-free loop (W = 0 beyond 2h) fills the slab's ``scratch`` row with the weights and vectorises; a
    second loop adds them to the partners and records the partners j > i with W > 0 in the half table
    ``table[i, :counts[i]]`` (branch-free; a count reaching the width means it overflowed, the last column
    being scratch)."""
    slabs = slab_start.shape[0] - 1
    sigma = cubic_sigma(h, dimension)
    inv_h = 1.0 / h
    radius2 = (SUPPORT * h) ** 2
    rows = (2 * reach + 1) ** 2
    for phase in range(2):
        for t in nb.prange((slabs - phase + 1) // 2):
            s = 2 * t + phase
            if phase == 0:  # the self terms of slabs s and s + 1, which only this slab's thread writes now
                for i in range(slab_start[s], slab_start[min(s + 2, slabs)]):
                    density[i] = mass[i] * sigma
            begins = np.empty(rows, dtype=np.int64)
            ends = np.empty(rows, dtype=np.int64)
            _density_slab(x, y, z, mass, cell_start, lx, ly, lz, cell, nx, ny, nz, reach, radius2, sigma, inv_h,
                          slab_start[s], slab_start[s + 1], density, scratch[s], begins, ends, table, counts)


@nb.njit(inline="always", cache=True)
def _force_slab(positions, velocities, mass, density, pressure_term, temperature, table, counts, begin, end,
                sigma, inv_h, eta2, k_physical, k_artificial, heat_factor, acceleration, heating):
    """The force pairs of the particles ``begin <= i < end`` (one slab), in index order: see
    :func:`_force_pairs`."""
    for i in range(begin, end):
        xi = positions[i, 0]
        yi = positions[i, 1]
        zi = positions[i, 2]
        ui = velocities[i, 0]
        vi = velocities[i, 1]
        wi = velocities[i, 2]
        mi = mass[i]
        rhoi = density[i]
        pri = pressure_term[i]
        ti = temperature[i]
        sx = 0.0
        sy = 0.0
        sz = 0.0
        st = 0.0
        for c in range(counts[i]):
            j = table[i, c]
            dx = xi - positions[j, 0]
            dy = yi - positions[j, 1]
            dz = zi - positions[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            if r2 > 0.0:
                _, f = cubic_w_and_f(math.sqrt(r2), inv_h, sigma)
            else:  # coincident particles: no direction to push along
                f = 0.0
            vdotr = (ui - velocities[j, 0]) * dx + (vi - velocities[j, 1]) * dy + (wi - velocities[j, 2]) * dz
            k = k_physical + (k_artificial if vdotr < 0.0 else 0.0)
            inv_r2 = 1.0 / (r2 + eta2)
            inv_sum = 1.0 / (rhoi + density[j])
            s = f * (pri + pressure_term[j] - 2.0 * k * vdotr * inv_r2 * inv_sum)
            px = s * dx
            py = s * dy
            pz = s * dz
            e = heat_factor * f * inv_sum * (ti - temperature[j]) * r2 * inv_r2
            mj = mass[j]
            sx -= mj * px
            sy -= mj * py
            sz -= mj * pz
            st += mj * e
            acceleration[j, 0] += mi * px
            acceleration[j, 1] += mi * py
            acceleration[j, 2] += mi * pz
            heating[j] -= mi * e
        acceleration[i, 0] += sx
        acceleration[i, 1] += sy
        acceleration[i, 2] += sz
        heating[i] += st


@nb.njit(parallel=True, cache=True)
def _force_pairs(positions, velocities, mass, density, pressure_term, temperature, table, counts, slab_start, h,
                 dimension, viscosity, artificial_viscosity, sound_speed, diffusivity, acceleration, heating):
    """Pressure, viscous and heat-diffusion pair terms over the half table of :func:`_density_pairs`, each
    pair ONCE (i < j): the pair's value X is computed once and added as -m_j X to i and +m_i X to j, so
    momentum and heat balance to round-off. Parallel over the slabs of ``slab_start`` as the density pass
    (even slabs, then odd): one fixed order of the terms of every particle whatever the thread count.
    ``pressure_term`` is p / rho^2; writes ``acceleration`` (N, 3) and ``heating`` dT/dt (N,)."""
    slabs = slab_start.shape[0] - 1
    sigma = cubic_sigma(h, dimension)
    inv_h = 1.0 / h
    eta2 = ETA2 * h * h
    k_physical = 2.0 * (dimension + 2) * viscosity
    k_artificial = artificial_viscosity * sound_speed * h
    heat_factor = 4.0 * diffusivity
    for phase in range(2):
        for t in nb.prange((slabs - phase + 1) // 2):
            s = 2 * t + phase
            if phase == 0:  # zero slabs s and s + 1, which only this slab's thread writes now
                for i in range(slab_start[s], slab_start[min(s + 2, slabs)]):
                    acceleration[i, 0] = 0.0
                    acceleration[i, 1] = 0.0
                    acceleration[i, 2] = 0.0
                    heating[i] = 0.0
            _force_slab(positions, velocities, mass, density, pressure_term, temperature, table, counts,
                        slab_start[s], slab_start[s + 1], sigma, inv_h, eta2, k_physical, k_artificial,
                        heat_factor, acceleration, heating)


def slab_starts(grid) -> np.ndarray:
    """Sorted-index bounds (slabs + 1, int64) of the slabs the pair passes run in parallel.

    The slabs cut the slowest axis of the cell index (z, or y when the grid has one layer in z) into runs of
    whole cell layers, as even as they divide, each at least ``reach`` layers thick: a multiple of 4 of them
    where there are 8 or more (4 where 4 to 7), so that two threads split each phase evenly. They depend on
    the grid only, never on the thread count.
    """
    nx, ny, nz = grid.dims
    layers, stride = (nz, nx * ny) if nz > 1 else (ny, nx)
    count = max(layers // grid.reach, 1)
    if count >= 8:
        count -= count % 4
    elif count >= 4:
        count = 4
    edges = (np.arange(count + 1, dtype=np.int64) * layers) // count
    return np.ascontiguousarray(grid.cell_start[edges * stride])


@dataclass
class Neighbours:
    """The half neighbour table of the last density pass: ``table[i, :counts[i]]`` are the sorted indices
    j > i within the support of i (each pair once; the force pass applies it to both), and the slabs
    (:func:`slab_starts`) both passes run in parallel."""

    table: np.ndarray
    counts: np.ndarray
    slab_start: np.ndarray


def sph_density(*, positions: np.ndarray, mass: np.ndarray, grid, h: float, dimension: int,
                out: np.ndarray | None = None, width: int = 32, table: np.ndarray | None = None,
                serial_below: int = PARALLEL_MIN):
    """Summation density rho_i (kg/m^d) of particles SORTED by ``grid`` (a neighbours.CellGrid built with
    radius 2h from these positions, which were then permuted by ``grid.order``).

    Returns ``(density, neighbours)``; the :class:`Neighbours` half table feeds :func:`sph_forces`. It starts
    ``width`` wide and widens itself (rerunning the pass) when a particle has more partners j > i; ``table``
    (int32, at least N rows, C-contiguous) is memory to reuse for it, whose own width is then the starting
    one. Fewer than ``serial_below`` particles run on one thread (the same sums: the slabs do not depend on
    the thread count).
    """
    n = positions.shape[0]
    if out is None:
        out = np.empty(n)
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    x, y, z = (np.ascontiguousarray(positions[:, a]) for a in range(3))
    mass = np.ascontiguousarray(mass, dtype=np.float64)
    reach = grid.reach
    slab_start = slab_starts(grid)
    longest = int(np.diff(grid.cell_start).max()) if n else 0
    scratch = np.empty((slab_start.shape[0] - 1, longest * (2 * reach + 1) + 1))
    counts = np.empty(n, dtype=np.int64)
    if table is not None and (table.shape[0] < n or table.dtype != np.int32 or not table.flags.c_contiguous):
        table = None
    while True:
        rows = table[:n] if table is not None else np.empty((n, width), dtype=np.int32)
        with threads_for(n, serial_below):
            _density_pairs(x, y, z, mass, grid.cell_start, slab_start, grid.lower[0], grid.lower[1], grid.lower[2],
                           grid.cell_size, grid.dims[0], grid.dims[1], grid.dims[2], reach, float(h),
                           int(dimension), out, scratch, rows, counts)
        most = int(counts.max()) if n else 0
        if most < rows.shape[1]:  # the last column is the scan's scratch slot
            return out, Neighbours(rows, counts, slab_start)
        width = most + 8
        table = None


def sph_forces(*, positions, velocities, mass, density, pressure, temperature, neighbours: Neighbours, h: float,
               dimension: int, viscosity: float, artificial_viscosity: float, sound_speed: float,
               diffusivity: float, acceleration: np.ndarray | None = None, heating: np.ndarray | None = None,
               serial_below: int = PARALLEL_MIN):
    """Pressure + viscous acceleration (m/s^2, (N, 3)) and heat-diffusion rate dT/dt (K/s, (N,)).

    ``viscosity`` nu (m^2/s), ``artificial_viscosity`` alpha (-), ``sound_speed`` c_s (m/s), ``diffusivity``
    kappa (m^2/s); ``neighbours`` from :func:`sph_density` on the same sorted particles. Returns
    (acceleration, heating), written into the arrays given (C-contiguous float64) or new ones.
    """
    n = positions.shape[0]
    f64 = np.float64
    positions = np.ascontiguousarray(positions, dtype=f64)
    velocities = np.ascontiguousarray(velocities, dtype=f64)
    mass = np.ascontiguousarray(mass, dtype=f64)
    density = np.ascontiguousarray(density, dtype=f64)
    temperature = np.ascontiguousarray(temperature, dtype=f64)
    pressure_term = np.divide(pressure, density * density)
    if acceleration is None or not (acceleration.flags.c_contiguous and acceleration.dtype == f64):
        result = np.empty((n, 3))
    else:
        result = acceleration
    if heating is None or not (heating.flags.c_contiguous and heating.dtype == f64):
        rate = np.empty(n)
    else:
        rate = heating
    with threads_for(n, serial_below):
        _force_pairs(positions, velocities, mass, density, pressure_term, temperature, neighbours.table,
                     neighbours.counts, neighbours.slab_start, float(h), int(dimension), float(viscosity),
                     float(artificial_viscosity), float(sound_speed), float(diffusivity), result, rate)
    if acceleration is not None and acceleration is not result:
        acceleration[...] = result
        result = acceleration
    if heating is not None and heating is not rate:
        heating[...] = rate
        rate = heating
    return result, rate


def pressure_from_density(*, density, rest_density, sound_speed: float, out=None):
    """Weakly compressible equation of state p = c_s^2 max(rho - rho_rest, 0) (Pa in 3D, N/m in 2D).

    Clamping negative pressures avoids the tensile instability (clumping) where the gas thins into air.
    ``rest_density`` may be per particle (the hot gas's lower rest density, see docs/flame.md).
    """
    if out is None:
        out = np.empty_like(density)
    np.subtract(density, rest_density, out=out)
    np.maximum(out, 0.0, out=out)
    out *= sound_speed * sound_speed
    return out
