"""Two-way coupling of the SPH flame with the air grid (after Fujisawa, Sasaki & Mikawa 2020, in spirit).

The air is anything with the air interface of ``solvers/air_interface.py`` (``AirSolver``, ``UniformAir``, or
``GridAir``'s plain arrays in tests); its ``air_density`` and ``heat_capacity`` are the density and c_p its
temperature equation heats with.

The coupling writes INTO ``u, v, w`` and ``temperature`` in place (the arrays are read afresh on every call, so a
solver that swaps buffers between steps is fine, as long as it does not copy them between ``flame.step`` and
``air.step``). Per step, each particle:

- grid -> particle: samples the air velocity u_air and temperature T_air (trilinear, the shared sampler);
- relaxes v toward u_air over ``drag_time`` (entrainment; the impulse J goes to the grid as -J, a drag force);
- relaxes T toward T_air over ``heat_time`` (the heat Q = m c_p (T - T') goes into the grid's cells).

A particle removed inside the domain gives the grid its remaining sensible heat m c_p (T - T_ambient).
A cell of the grid holds the air mass air_density dx^d (d = 2: per metre of depth, like the 2D particle masses).

A low-Mach ``AirSolver`` (``density_model == "low_mach"``: a cell's density is ``air_density T_amb / T``) takes the
heat and the momentum at its own density: both are gathered into the solver's :meth:`exchange_buffers` (J per
cell; m/s at the ambient density) with the same scatter and handed to :meth:`AirSolver.add_heat` (``T <- T
exp(Q / (air_density c_p T_amb V))``, and the gas expands by it) and :meth:`AirSolver.add_momentum` (``du air_density /
rho_face``). The ``heat`` then also counts in the air's ``heat_added_J``.
"""
from __future__ import annotations

import numpy as np

from ember_bake.kernels.flame_coupling import relax, relax_and_scatter, scatter_cells, smooth_cells
from ember_bake.kernels.staggered import sample_at, sample_velocity_at


def air_heat_capacity(air, dimension: int) -> tuple[float, float]:
    """(air mass per cell kg, heat capacity per cell J/K) of ``air``'s grid (2D: per metre of depth)."""
    rho = float(air.air_density)
    c_p = float(air.heat_capacity)
    cell = float(air.dx) ** dimension
    return rho * cell, rho * c_p * cell


def _takes_heat_at_its_density(air) -> bool:
    return air.density_model == "low_mach"


def air_bounds(air) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner (m) of ``air``'s grid (the cell-centred temperature's extent)."""
    lower = np.asarray(air.origin, dtype=np.float64)
    cells = np.asarray(air.temperature.shape, dtype=np.float64)
    return lower, lower + cells * float(air.dx)


def sample_air(*, air, positions, velocity_out=None, temperature_out=None):
    """Air velocity (N, 3) m/s and temperature (N,) K at ``positions`` (N, 3) m."""
    velocity = sample_velocity_at(u=air.u, v=air.v, w=air.w, positions=positions, origin=air.origin, dx=air.dx,
                                  out=velocity_out)
    temperature = sample_at(field=air.temperature, positions=positions, origin=air.origin, dx=air.dx,
                            out=temperature_out)
    return velocity, temperature


def exchange(*, air, positions, velocities, mass, temperature, air_velocity, air_temperature, dt: float,
             drag_time: float, heat_time: float, specific_heat: float, dimension: int, feedback: bool = True):
    """Drag and heat exchange with the grid over ``dt`` (s), in place on the particles AND the grid.

    With ``feedback=False`` (or ``air=None``) the air is a reservoir: the particles relax toward the sampled
    values but the grid is left untouched.

    ``air_velocity`` / ``air_temperature`` are the values sampled at ``positions`` (:func:`sample_air`).
    Returns ``(impulse, heat)``: per particle the impulse J (N, 3) it received (N s; 2D N s/m) and the heat Q
    (N,) it gave the grid (J; 2D J/m). The grid received -sum J and +sum Q, to round-off.
    """
    n = positions.shape[0]
    impulse = np.empty((n, 3))
    heat = np.empty(n)
    if n == 0:
        return impulse, heat
    if not (feedback and air is not None):  # a reservoir: relax toward it, nothing to scatter
        relax(velocities, mass, temperature, air_velocity, air_temperature, float(dt), float(drag_time),
              float(heat_time), float(specific_heat), impulse, heat)
        return impulse, heat
    face_mass, cell_heat = air_heat_capacity(air, dimension)
    o, dx = air.origin, float(air.dx)
    if _takes_heat_at_its_density(air):
        energy, du, dv, dw = air.exchange_buffers()
        relax_and_scatter(positions, velocities, mass, temperature, air_velocity, air_temperature, float(dt),
                          float(drag_time), float(heat_time), float(specific_heat), float(o[0]), float(o[1]),
                          float(o[2]), dx, du, dv, dw, energy, 1.0 / face_mass, 1.0, dimension == 3, impulse, heat)
        air.add_momentum(du, dv, dw)
        air.add_heat(energy)
        return impulse, heat
    relax_and_scatter(positions, velocities, mass, temperature, air_velocity, air_temperature, float(dt),
                      float(drag_time), float(heat_time), float(specific_heat), float(o[0]), float(o[1]),
                      float(o[2]), dx, air.u, air.v, air.w, air.temperature, 1.0 / face_mass, 1.0 / cell_heat,
                      dimension == 3, impulse, heat)
    return impulse, heat


def deposit_heat(*, air, positions, energy, dimension: int) -> None:
    """Add ``energy`` (N,) J (2D J/m) at ``positions`` into the grid temperature (cloud-in-cell weights)."""
    if positions.shape[0] == 0:
        return
    o = air.origin
    if _takes_heat_at_its_density(air):
        cell_energy = air.exchange_buffers()[0]
        scatter_cells(np.ascontiguousarray(positions), np.ascontiguousarray(energy, dtype=np.float64), float(o[0]),
                      float(o[1]), float(o[2]), float(air.dx), cell_energy)
        air.add_heat(cell_energy)
        return
    _, cell_heat = air_heat_capacity(air, dimension)
    scatter_cells(np.ascontiguousarray(positions), np.ascontiguousarray(energy) / cell_heat, float(o[0]),
                  float(o[1]), float(o[2]), float(air.dx), air.temperature)


def splat_fields(*, air, positions, volume, flame, fuel, smoothing_length: float, dimension: int,
                 flame_scale: float = 1.0) -> dict:
    """Cell-centred ``flame`` (0..1) and ``fuel`` (mass fraction) fields (nx, ny, nz) for the volumes.

    Each particle's volume V = m / rho (m^d) is spread with the SPH kernel of the flame's ``smoothing_length``
    h (m; kernels/flame_coupling.smooth_cells); a cell's value is ``min(1, sum_p w_p V_p f_p / dx^d)``: the
    particle quantity f weighted by the fraction of the cell the particles fill (so a cell inside burning gas
    reads its flame intensity, an empty cell 0). The spread is the particles' own resolution, not the air's
    cell: the field, and the flame height read from it, do not change when the air grid is refined
    (docs/flame.md, "The flame grid"). ``flame_scale`` (1: the particle's own): how many times its own volume a
    particle's flame fills (``solvers/flame.visible_flame_scale``), the ``flame`` spread with that volume and the
    smoothing length ``h flame_scale^(1/d)``.
    """
    shape = air.temperature.shape
    cell = float(air.dx) ** dimension
    out = {}
    o = air.origin
    for name, values, scale in (("flame", flame, float(flame_scale)), ("fuel", fuel, 1.0)):
        field = np.zeros(shape)
        if positions.shape[0]:
            smooth_cells(np.ascontiguousarray(positions), np.ascontiguousarray(scale * volume * values) / cell,
                         float(smoothing_length) * scale ** (1.0 / dimension), int(dimension), float(o[0]),
                         float(o[1]), float(o[2]), float(air.dx), field)
        np.clip(field, 0.0, 1.0, out=field)
        out[name] = field
    return out
