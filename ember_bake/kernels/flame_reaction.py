"""The one-step fuel reaction of the SPH flame (premixed, as Yoshida & Fujishiro 2023 section 3.1 assume).

Per particle, with fuel mass fraction Y and temperature T (K)::

    k_chem(T) = A exp(-T_a / T)   once lit, 0 before          (1/s; A pre-exponential, T_a activation temp.)
    k = k_chem / (1 + k_chem tau_mix)                          (chemistry and mixing in series)
    dY/dt = -k Y
    dT/dt = (1 - chi_r) dH_c / c_p * (-dY/dt)                   (chi_r: radiated fraction of the heat)

A particle is lit once it reaches T_ign, and stays lit (its fuel is below the emitted Y0 from then on): the
parcel's temperature is the mean of a mixture that entrains cold air, while its flame sheet stays at flame
temperature, so a burning parcel that the air cools below T_ign goes on burning at its mixing-limited rate
instead of carrying unburnt fuel out of the fire.

Over a step the fuel decays exactly at the step's starting k (unconditionally stable, never negative):
``dY = Y (1 - exp(-k dt))``. The flame intensity written for rendering is the reaction rate normalised by a
reference rate: ``flame = min(1, k Y / omega_ref)``.
"""
from __future__ import annotations

import math

import numba as nb

from ember_bake.kernels.flame_coupling import scatter_trilinear
from ember_bake.kernels.staggered import axis_weights


@nb.njit(parallel=True, cache=True)
def react(temperature, fuel, dt, pre_exponential, activation_temperature, ignition_temperature,
          heating_per_fuel, omega_ref, flame, burnt, mixing_time=0.0, initial_fuel=0.0):
    """Advance the reaction one step in place.

    ``mixing_time`` tau_mix (s) limits the rate to 1 / tau_mix (the gas burns no faster than it mixes);
    0 gives the bare Arrhenius rate. ``initial_fuel`` Y0 (the emitted mass fraction): a particle with less fuel
    than that has been lit and burns whatever its temperature (the default, 0, burns only at or above T_ign).

    ``temperature`` (K) and ``fuel`` (mass fraction) are updated; ``heating_per_fuel`` = (1 - chi_r) dH_c / c_p
    (K per unit mass fraction burnt); writes ``flame`` (0..1) and ``burnt`` (mass fraction burnt this step).
    """
    for p in nb.prange(temperature.shape[0]):
        t = temperature[p]
        y = fuel[p]
        if y > 0.0 and (t >= ignition_temperature or y < initial_fuel):
            k = pre_exponential * math.exp(-activation_temperature / max(t, 1.0))
            k = k / (1.0 + k * mixing_time)
            dy = y * -math.expm1(-k * dt)
            fuel[p] = y - dy
            temperature[p] = t + heating_per_fuel * dy
            burnt[p] = dy
            flame[p] = min(1.0, k * y / omega_ref)
        else:
            burnt[p] = 0.0
            flame[p] = 0.0


@nb.njit(cache=True)
def limit_by_oxygen(positions, mass, burnt, fuel, temperature, flame, heating_per_fuel, burnt_air,
                    air_temperature, ox, oy, oz, dx, cell_air_mass, ambient_temperature, low_mach,
                    oxygen_per_fuel, oxygen_fraction, available_share, work):
    """Cap what :func:`react` burnt by the oxygen the air's cells hold (the non-premixed reaction,
    ``flame.reaction: oxygen_limited``; FDS's eddy dissipation rate ``min(Y_F, Y_O2 / r) / tau_mix`` per cell).

    A cell c holds the air mass ``M_c = cell_air_mass`` (kg; 2D kg/m; ``rho_amb dx^d``), times ``T_amb / T_c``
    with ``low_mach``, of which ``(1 - Z_c)`` is unburnt (``burnt_air`` Z, 0..1) with the oxygen mass fraction
    ``oxygen_fraction`` (0.232). Over the step it can give ``available_share`` (``1 - exp(-dt / tau_mix)``) of its
    oxygen, which burns ``1 / oxygen_per_fuel`` (kg of fuel per kg of O2) as much fuel. The particles' demand
    ``m_p burnt_p`` (kg of fuel, ``burnt`` the mass fraction :func:`react` burnt) is spread over the cells with
    the cloud-in-cell weights of the heat (``flame_coupling.scatter_cells``); a cell whose demand exceeds its
    oxygen gives the factor ``f_c = oxygen / (r demand) < 1``, and a particle burns ``f_p = min_c f_c`` (over the
    cells it touches) of its demand, so no cell gives more oxygen than it holds. The fuel not burnt goes back to
    the particle (``fuel``, and ``temperature`` by ``heating_per_fuel`` K per unit mass fraction), ``flame`` is
    scaled by f_p, and each cell's burnt fraction grows by the oxygen it gave over its unburnt oxygen.

    ``positions`` (N, 3) m, ``mass`` (N,) kg; ``burnt_air`` and ``air_temperature`` (K) the cell grid (nx, ny,
    nz), corner (ox, oy, oz), cell ``dx`` (m); ``work`` a float grid of the same shape. One thread, particles in
    index order: deterministic. Returns the fraction of the demand burnt (1 for no demand)."""
    nx, ny, nz = burnt_air.shape
    work[...] = 0.0
    asked = 0.0
    for p in range(positions.shape[0]):
        demand = mass[p] * burnt[p]
        if demand > 0.0:
            asked += demand
            scatter_trilinear(work, demand, positions[p, 0], positions[p, 1], positions[p, 2], ox, oy, oz, dx,
                              0.5, 0.5, 0.5)
    if asked == 0.0:
        return 1.0
    # work <- the factor f_c of each cell
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                demand = work[i, j, k]
                if demand > 0.0:
                    air_mass = cell_air_mass * (ambient_temperature / air_temperature[i, j, k] if low_mach else 1.0)
                    oxygen = air_mass * oxygen_fraction * max(1.0 - burnt_air[i, j, k], 0.0) * available_share
                    work[i, j, k] = min(1.0, oxygen / (oxygen_per_fuel * demand))
                else:
                    work[i, j, k] = 1.0
    given = 0.0
    for p in range(positions.shape[0]):
        dy = burnt[p]
        if dy <= 0.0:
            continue
        i0, i1, fx = axis_weights((positions[p, 0] - ox) / dx - 0.5, nx)
        j0, j1, fy = axis_weights((positions[p, 1] - oy) / dx - 0.5, ny)
        k0, k1, fz = axis_weights((positions[p, 2] - oz) / dx - 0.5, nz)
        factor = 1.0
        for a in range(2):
            wa = 1.0 - fx if a == 0 else fx
            i = i0 if a == 0 else i1
            for b in range(2):
                wb = 1.0 - fy if b == 0 else fy
                j = j0 if b == 0 else j1
                for c in range(2):
                    wc = 1.0 - fz if c == 0 else fz
                    kk = k0 if c == 0 else k1
                    if wa * wb * wc > 0.0:
                        factor = min(factor, work[i, j, kk])
        kept = dy * (1.0 - factor)
        burnt[p] = dy - kept
        fuel[p] += kept
        temperature[p] -= heating_per_fuel * kept
        flame[p] *= factor
        given += mass[p] * burnt[p]
    # the oxygen given, as burnt fraction of each cell's unburnt air
    work[...] = 0.0
    for p in range(positions.shape[0]):
        if burnt[p] > 0.0:
            scatter_trilinear(work, mass[p] * burnt[p] * oxygen_per_fuel, positions[p, 0], positions[p, 1],
                              positions[p, 2], ox, oy, oz, dx, 0.5, 0.5, 0.5)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if work[i, j, k] > 0.0:
                    air_mass = cell_air_mass * (ambient_temperature / air_temperature[i, j, k] if low_mach else 1.0)
                    burnt_air[i, j, k] = min(1.0, burnt_air[i, j, k] + work[i, j, k] / (air_mass * oxygen_fraction))
    return given / asked
