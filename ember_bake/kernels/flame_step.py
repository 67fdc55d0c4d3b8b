"""Per-particle updates of one SPH flame substep, fused into single passes (the orchestration is
``solvers/flame.py``; the SPH sums are ``kernels/sph.py``).

Each kernel is a plain loop over the particles that writes into the arrays it is given: one pass instead of the
several temporaries NumPy would make. The arithmetic per particle is the same as the NumPy expressions it
replaces, and no kernel sums across particles except with ``max`` (exact in any order), so the results do not
depend on the thread count.
"""
from __future__ import annotations

import math

import numba as nb

from ember_bake.kernels.noise import counter_normal
from ember_bake.kernels.staggered import sample_trilinear


@nb.njit(parallel=True, cache=True)
def permute_particles(order, positions, velocities, mass, temperature, fuel, age, ids, flame, density,
                      out_positions, out_velocities, out_mass, out_temperature, out_fuel, out_age, out_ids,
                      out_flame, out_density):
    """``out_x[s] = x[order[s]]`` for every particle array of the flame (``positions``/``velocities`` (N, 3),
    the rest (N,)): the particles in cell order."""
    for s in nb.prange(order.shape[0]):
        p = order[s]
        for a in range(3):
            out_positions[s, a] = positions[p, a]
            out_velocities[s, a] = velocities[p, a]
        out_mass[s] = mass[p]
        out_temperature[s] = temperature[p]
        out_fuel[s] = fuel[p]
        out_age[s] = age[p]
        out_ids[s] = ids[p]
        out_flame[s] = flame[p]
        out_density[s] = density[p]


@nb.njit(cache=True)
def max_speed_squared(velocities):
    """max_p |v_p|^2 ((m/s)^2) of ``velocities`` (N, 3); 0 for no particles."""
    most = 0.0
    for p in range(velocities.shape[0]):
        s = velocities[p, 0] ** 2 + velocities[p, 1] ** 2 + velocities[p, 2] ** 2
        most = max(most, s)
    return most


@nb.njit(cache=True)
def kick(acceleration, heating, temperature, air_temperature, velocities, buoyancy_gravity, dt):
    """Add the buoyancy ``b g (T - T_air) / T`` (``buoyancy_gravity`` = b g, m/s^2) to a_y of ``acceleration``
    (N, 3), then ``v += dt a`` and ``T += dt dT/dt`` (``heating``) in place. Returns max_p |a_p|^2 (m^2/s^4)
    of the acceleration with buoyancy."""
    most = 0.0
    for p in range(acceleration.shape[0]):
        t = temperature[p]
        acceleration[p, 1] += buoyancy_gravity * (t - air_temperature[p]) / t
        s = acceleration[p, 0] ** 2 + acceleration[p, 1] ** 2 + acceleration[p, 2] ** 2
        most = max(most, s)
        for a in range(3):
            velocities[p, a] += dt * acceleration[p, a]
        temperature[p] = t + dt * heating[p]
    return most


@nb.njit(cache=True)
def drift(positions, velocities, age, dt, floor, has_floor):
    """``x += dt v`` and ``age += dt`` in place; with ``has_floor``, a particle below y = ``floor`` (m) is
    mirrored above it and its v_y made upward."""
    for p in range(positions.shape[0]):
        for a in range(3):
            positions[p, a] += dt * velocities[p, a]
        if has_floor and positions[p, 1] < floor:
            positions[p, 1] = 2.0 * floor - positions[p, 1]
            velocities[p, 1] = math.fabs(velocities[p, 1])
        age[p] += dt


@nb.njit(cache=True)
def removal_mask(fuel, temperature, air_temperature, age, positions, burnt_fuel, excess_temperature, max_age,
                 lower, upper, axes, gone):
    """Mark in ``gone`` (N, bool) the particles to remove: burnt (fuel <= ``burnt_fuel``) and cooled (less than
    ``excess_temperature`` K above the air), older than ``max_age`` (s), or outside [``lower``, ``upper``] (m)
    along the first ``axes`` axes (0: no bounds). Returns how many."""
    count = 0
    for p in range(fuel.shape[0]):
        out = (fuel[p] <= burnt_fuel and temperature[p] - air_temperature[p] < excess_temperature) or age[p] > max_age
        for a in range(axes):
            out = out or positions[p, a] < lower[a] or positions[p, a] > upper[a]
        gone[p] = out
        count += out
    return count


@nb.njit(parallel=True, cache=True)
def disperse(positions, ids, diffusivity, seed, step_index, dt, ox, oy, oz, dx, dimension):
    """The unresolved eddies' random walk of the particles over ``dt`` (s), in place (Itô form, the standard
    Lagrangian model of turbulent diffusion; Pope, *Turbulent Flows*, 2000, §12.4)::

        dx = grad(D) dt + sqrt(2 D dt) xi,      xi ~ N(0, 1) per axis

    with ``diffusivity`` D (m^2/s) the air's cell-centred heat diffusivity (kappa + nu_t / Pr_t), so that the fuel
    mixes as the air's heat and burnt fraction do. The drift grad(D) (central differences of the trilinear D half a
    cell either side) keeps well-mixed particles well mixed where D varies (without it they would gather where it
    is small). xi is :func:`noise.counter_normal` of (``seed``, the particle's id, ``step_index``, axis): the same on
    any thread count and after a resume. ``dimension`` 2 moves x and y only. Grid corner ``ox, oy, oz``, cell ``dx``
    (m)."""
    half = 0.5 * dx
    for p in nb.prange(positions.shape[0]):
        x = positions[p, 0]
        y = positions[p, 1]
        z = positions[p, 2]
        d = max(sample_trilinear(diffusivity, x, y, z, ox, oy, oz, dx, 0.5, 0.5, 0.5), 0.0)
        for a in range(dimension):
            ex = half if a == 0 else 0.0
            ey = half if a == 1 else 0.0
            ez = half if a == 2 else 0.0
            upper = sample_trilinear(diffusivity, x + ex, y + ey, z + ez, ox, oy, oz, dx, 0.5, 0.5, 0.5)
            lower = sample_trilinear(diffusivity, x - ex, y - ey, z - ez, ox, oy, oz, dx, 0.5, 0.5, 0.5)
            positions[p, a] += (upper - lower) / dx * dt + math.sqrt(2.0 * d * dt) * counter_normal(
                seed, ids[p], step_index, a)
