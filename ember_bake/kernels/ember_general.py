"""The general ember kernel: one fused pass per ember with every optional physics (shapes, physical cooling,
burning, contacts with the ground and obstacles, spin, dispersion noise). See ``kernels/embers.py`` and
docs/embers.md ("Optional physics")."""
import math

import numba as nb
import numpy as np

from ember_bake.constants import GRAVITY, STEFAN_BOLTZMANN
from ember_bake.kernels.ember_drag import drag_factor, exponential_drag_step
from ember_bake.kernels.ember_model import (
    ALIVE,
    BURNT_OUT,
    CONTACT_LANDED,
    CONTACT_TOUCHING,
    COOLING_PAPER,
    EXTINGUISHED,
    LANDING_STICK,
    LEFT_DOMAIN,
    OBSTACLE_BOX,
    OBSTACLE_SPHERE,
    SCHEME_ADAPTIVE,
    SCHEME_EXPONENTIAL_MIDPOINT,
)
from ember_bake.kernels.ember_paper import adaptive_motion
from ember_bake.kernels.libm import fma
from ember_bake.kernels.noise import counter_normal
from ember_bake.kernels.staggered import sample_trilinear, sample_velocity


@nb.njit(cache=True)
def _sample_air(u, v, w, x, y, z, ox, oy, oz, dx):
    # One non-inlined wrapper of the shared sampler: numba's IR inlining of each call site would multiply
    # the compile time of the step kernel (minutes), LLVM still inlines this where it pays.
    return sample_velocity(u, v, w, x, y, z, ox, oy, oz, dx)


@nb.njit(cache=True)
def _sample_cell(field, x, y, z, ox, oy, oz, dx, sx, sy, sz):
    return sample_trilinear(field, x, y, z, ox, oy, oz, dx, sx, sy, sz)


@nb.njit(cache=True)
def _air_velocity(u, v, w, x, y, z, ox, oy, oz, dx, turbulence, p, dispersion):
    ax, ay, az = _sample_air(u, v, w, x, y, z, ox, oy, oz, dx)
    if dispersion:
        ax += turbulence[p, 0]
        ay += turbulence[p, 1]
        az += turbulence[p, 2]
    return ax, ay, az


@nb.njit(cache=True)
def _drag_rate(ax, ay, az, ux, uy, uz, diameter, prm):
    """(1/tau in 1/s, Re) of an ember of ``diameter`` (m) moving at U in air at u_a."""
    sx = ax - ux
    sy = ay - uy
    sz = az - uz
    slip = math.sqrt(sx * sx + sy * sy + sz * sz)
    mu = prm[0].air_viscosity
    reynolds = prm[0].air_density * slip * diameter / mu
    g_factor = drag_factor(reynolds, int(prm[0].shape), prm[0].hl_a, prm[0].hl_b, prm[0].hl_c, prm[0].hl_d)
    rate = 18.0 * mu * g_factor * prm[0].drag_density_ratio / (prm[0].ember_density * diameter * diameter)
    return rate, reynolds


@nb.njit(cache=True)
def _contact_response(pos, vel, p, nx, ny, nz, restitution, friction, rest_speed, x0, y0, z0, stick, support):
    """Bounce off a surface of unit normal n: normal speed reversed times e, tangential reduced by Coulomb
    friction of the impulse (1 + e)|U.n|, clamped at zero (no reversal); slow rebounds stop (rest).

    Where friction holds the ember (static: no tangential speed left, no rebound) the step's tangential
    displacement is undone too, so a resting ember does not creep under a wind weaker than friction.
    With ``stick`` a contact whose rebound stops (slower than ``rest_speed``) on a surface that friction can hold
    an ember on lands it for good: its velocity is zero and it stays where it touched (the step's tangential
    displacement undone). Friction holds a body at rest on a slope of inclination a where tan a <= mu, i.e.
    n_y >= ``support`` = 1 / sqrt(1 + mu^2) (the ground: n_y = 1); on steeper faces (a wall) it bounces and slides.
    Returns CONTACT_LANDED for such a landing, CONTACT_TOUCHING for any other contact (the ember moved into the
    surface), else 0.
    """
    un = vel[p, 0] * nx + vel[p, 1] * ny + vel[p, 2] * nz
    if un >= 0.0:
        return 0
    if stick and ny >= support and -restitution * un < rest_speed:
        vel[p, 0] = 0.0
        vel[p, 1] = 0.0
        vel[p, 2] = 0.0
        dx = pos[p, 0] - x0
        dy = pos[p, 1] - y0
        dz = pos[p, 2] - z0
        dn = dx * nx + dy * ny + dz * nz
        pos[p, 0] -= dx - dn * nx
        pos[p, 1] -= dy - dn * ny
        pos[p, 2] -= dz - dn * nz
        return CONTACT_LANDED
    tx = vel[p, 0] - un * nx
    ty = vel[p, 1] - un * ny
    tz = vel[p, 2] - un * nz
    tangential = math.sqrt(tx * tx + ty * ty + tz * tz)
    keep = 0.0
    if tangential > 0.0:
        keep = max(0.0, 1.0 - friction * (1.0 + restitution) * (-un) / tangential)
    rebound = -restitution * un
    if rebound < rest_speed:
        rebound = 0.0
    vel[p, 0] = tx * keep + rebound * nx
    vel[p, 1] = ty * keep + rebound * ny
    vel[p, 2] = tz * keep + rebound * nz
    if keep == 0.0 and rebound == 0.0:
        dx = pos[p, 0] - x0
        dy = pos[p, 1] - y0
        dz = pos[p, 2] - z0
        dn = dx * nx + dy * ny + dz * nz
        pos[p, 0] -= dx - dn * nx
        pos[p, 1] -= dy - dn * ny
        pos[p, 2] -= dz - dn * nz
    return CONTACT_TOUCHING


@nb.njit(cache=True)
def _collide(pos, vel, p, radius, prm, obstacle_kind, obstacle_data, x0, y0, z0):
    """Push an ember (a sphere of ``radius``) out of the ground and the obstacles; returns its contact code
    (0, CONTACT_TOUCHING or, with ``landing: stick``, CONTACT_LANDED)."""
    contact = 0
    e_n = prm[0].restitution
    mu_f = prm[0].friction
    v_rest = prm[0].rest_speed
    stick = prm[0].landing == LANDING_STICK
    support = 1.0 / math.sqrt(1.0 + mu_f * mu_f)  # least n_y of a face friction holds an ember on
    for o in range(obstacle_kind.shape[0]):
        kind = obstacle_kind[o]
        cx = obstacle_data[o, 0]
        cy = obstacle_data[o, 1]
        cz = obstacle_data[o, 2]
        rx = pos[p, 0] - cx
        ry = pos[p, 1] - cy
        rz = pos[p, 2] - cz
        if kind == OBSTACLE_BOX:
            hx = obstacle_data[o, 3] * 0.5 + radius
            hy = obstacle_data[o, 4] * 0.5 + radius
            hz = obstacle_data[o, 5] * 0.5 + radius
            if abs(rx) < hx and abs(ry) < hy and abs(rz) < hz:
                # Leave along the axis of least penetration.
                px = hx - abs(rx)
                py = hy - abs(ry)
                pz = hz - abs(rz)
                if px <= py and px <= pz:
                    sign = 1.0 if rx >= 0.0 else -1.0
                    pos[p, 0] = cx + sign * hx
                    contact = max(contact, _contact_response(pos, vel, p, sign, 0.0, 0.0, e_n, mu_f, v_rest,
                                                             x0, y0, z0, stick, support))
                elif py <= pz:
                    sign = 1.0 if ry >= 0.0 else -1.0
                    pos[p, 1] = cy + sign * hy
                    contact = max(contact, _contact_response(pos, vel, p, 0.0, sign, 0.0, e_n, mu_f, v_rest,
                                                             x0, y0, z0, stick, support))
                else:
                    sign = 1.0 if rz >= 0.0 else -1.0
                    pos[p, 2] = cz + sign * hz
                    contact = max(contact, _contact_response(pos, vel, p, 0.0, 0.0, sign, e_n, mu_f, v_rest,
                                                             x0, y0, z0, stick, support))
        elif kind == OBSTACLE_SPHERE:
            reach = obstacle_data[o, 3] + radius
            distance = math.sqrt(rx * rx + ry * ry + rz * rz)
            if distance < reach:
                if distance > 0.0:
                    nx, ny, nz = rx / distance, ry / distance, rz / distance
                else:
                    nx, ny, nz = 0.0, 1.0, 0.0
                pos[p, 0] = cx + nx * reach
                pos[p, 1] = cy + ny * reach
                pos[p, 2] = cz + nz * reach
                contact = max(contact, _contact_response(pos, vel, p, nx, ny, nz, e_n, mu_f, v_rest, x0, y0, z0,
                                                         stick, support))
        else:  # upright cylinder: base centre (cx, cy, cz), radius, height
            reach = obstacle_data[o, 3] + radius
            height = obstacle_data[o, 4]
            radial = math.sqrt(rx * rx + rz * rz)
            if radial < reach and ry > -radius and ry < height + radius:
                side = reach - radial
                top = height + radius - ry
                bottom = ry + radius
                if side <= top and side <= bottom:
                    if radial > 0.0:
                        nx, nz = rx / radial, rz / radial
                    else:
                        nx, nz = 1.0, 0.0
                    pos[p, 0] = cx + nx * reach
                    pos[p, 2] = cz + nz * reach
                    contact = max(contact, _contact_response(pos, vel, p, nx, 0.0, nz, e_n, mu_f, v_rest,
                                                             x0, y0, z0, stick, support))
                elif top <= bottom:
                    pos[p, 1] = cy + height + radius
                    contact = max(contact, _contact_response(pos, vel, p, 0.0, 1.0, 0.0, e_n, mu_f, v_rest,
                                                             x0, y0, z0, stick, support))
                else:
                    pos[p, 1] = cy - radius
                    contact = max(contact, _contact_response(pos, vel, p, 0.0, -1.0, 0.0, e_n, mu_f, v_rest,
                                                             x0, y0, z0, stick, support))
    if prm[0].ground != 0.0:
        floor = prm[0].ground_height + radius
        if pos[p, 1] < floor:
            pos[p, 1] = floor
            landed = _contact_response(pos, vel, p, 0.0, 1.0, 0.0, e_n, mu_f, v_rest, x0, y0, z0, stick, support)
            contact = max(contact, max(landed, CONTACT_TOUCHING))
    return contact


@nb.njit(inline="always", cache=True)
def _advance_one(p, dt, u, v, w, flat_air, air_temperature, ox, oy, oz, dx, pos, vel, diameter, birth_diameter,
                 temperature, age, spin, turbulence, ids, status, contact, prm, obstacle_kind, obstacle_data,
                 step_index, paper_decay, schmidt_cbrt, prandtl_cbrt):
    """Advance ember ``p`` by ``dt`` seconds; ``paper_decay`` = exp(-lambda dt) of the paper cooling and
    ``schmidt_cbrt``, ``prandtl_cbrt`` = Sc^1/3, Pr^1/3 are hoisted out of the loop (a libm call each less per
    ember). See the module docstring for the equations.

    A landed ember (``contact`` CONTACT_LANDED, ``landing: stick``) does not move: it cools (and burns) where it
    lies, the air sampled at its place setting Re for convection, and is removed at ``prm[0].fade_temperature``,
    as is any ember touching the ground or an obstacle; a flying one at ``prm[0].extinction_temperature``."""
    dispersion = prm[0].dispersion != 0.0
    three_d = prm[0].dimension > 2.5
    ember_id = ids[p]
    contacts_on = prm[0].ground != 0.0 or obstacle_kind.shape[0] > 0  # else ``contact`` may be a placeholder
    landed = False
    if contacts_on:
        landed = contact[p] == CONTACT_LANDED
    if dispersion and not landed:
        # Ornstein-Uhlenbeck unresolved velocity, exact update: stationary rms sigma, correlation time T_L.
        decay = math.exp(-dt / prm[0].dispersion_time)
        kick = prm[0].dispersion_velocity * math.sqrt(max(0.0, 1.0 - decay * decay))
        seed = int(prm[0].seed)
        components = 3 if three_d else 2
        for c in range(components):
            turbulence[p, c] = decay * turbulence[p, c] + kick * counter_normal(seed, ember_id, step_index, c)

    x = pos[p, 0]
    y = pos[p, 1]
    z = pos[p, 2]
    ux = vel[p, 0]
    uy = vel[p, 1]
    uz = vel[p, 2]
    d = diameter[p]
    g_eff = -GRAVITY * (1.0 - prm[0].air_density / prm[0].ember_density)

    scheme = int(prm[0].scheme)
    if landed:
        # At rest where it landed; the air blowing over it (without the unresolved part: it lies in the
        # ground's sheltered layer) sets the Reynolds number of its convection and burning.
        ax, ay, az = _sample_air(u, v, w, x, y, z, ox, oy, oz, dx)
        _, reynolds = _drag_rate(ax, ay, az, 0.0, 0.0, 0.0, d, prm)
        nx, ny, nz, nux, nuy, nuz = x, y, z, 0.0, 0.0, 0.0
    elif scheme == SCHEME_ADAPTIVE:
        tx = 0.0
        ty = 0.0
        tz = 0.0
        if dispersion:
            tx = turbulence[p, 0]
            ty = turbulence[p, 1]
            tz = turbulence[p, 2]
        # The expressions of _paper_constants (the same bits; an inlined call inside this inlined function
        # is beyond numba's IR inliner).
        reynolds_coefficient = prm[0].air_density / prm[0].air_viscosity
        rate_coefficient = 18.0 * prm[0].air_viscosity * prm[0].drag_density_ratio / prm[0].ember_density
        uf, vf, wf, dims = flat_air
        nx, ny, nz, nux, nuy, nuz, reynolds, _ = adaptive_motion(
            uf, vf, wf, dims, ox, oy, oz, 1.0 / dx, x, y, z, ux, uy, uz, d, dt, g_eff, reynolds_coefficient,
            rate_coefficient, int(prm[0].shape), prm[0].hl_a, prm[0].hl_b, prm[0].hl_c, prm[0].hl_d, tx, ty, tz)
    else:
        ax, ay, az = _air_velocity(u, v, w, x, y, z, ox, oy, oz, dx, turbulence, p, dispersion)
        rate, reynolds = _drag_rate(ax, ay, az, ux, uy, uz, d, prm)
        if scheme == SCHEME_EXPONENTIAL_MIDPOINT:
            hx, hy, hz, hux, huy, huz = exponential_drag_step(x, y, z, ux, uy, uz, ax, ay, az, g_eff, rate,
                                                              0.5 * dt)
            ax, ay, az = _air_velocity(u, v, w, hx, hy, hz, ox, oy, oz, dx, turbulence, p, dispersion)
            rate, reynolds = _drag_rate(ax, ay, az, hux, huy, huz, d, prm)
        nx, ny, nz, nux, nuy, nuz = exponential_drag_step(x, y, z, ux, uy, uz, ax, ay, az, g_eff, rate, dt)
    pos[p, 0] = nx
    pos[p, 1] = ny
    pos[p, 2] = nz
    vel[p, 0] = nux
    vel[p, 1] = nuy
    vel[p, 2] = nuz

    # Heat.
    t_s = prm[0].surrounding_temperature
    t_p = temperature[p]
    burning = prm[0].burning != 0.0
    burn_rate = 0.0
    if burning:
        # d^2-law with convective (film-theory) enhancement: d(d^2)/dt = -K0 Sh/2, Sh = 2 + 0.6 Re^1/2 Sc^1/3.
        burn_rate = prm[0].burning_rate * (1.0 + 0.3 * math.sqrt(reynolds) * schmidt_cbrt)
    if int(prm[0].cooling) == COOLING_PAPER:
        temperature[p] = fma(t_p - t_s, paper_decay, t_s)
    else:
        t_air = t_s
        if prm[0].convect_to_air != 0.0:
            t_air = _sample_cell(air_temperature, x, y, z, ox, oy, oz, dx, 0.5, 0.5, 0.5)
        nusselt = 2.0 + 0.6 * math.sqrt(reynolds) * prandtl_cbrt
        h_conv = nusselt * prm[0].air_conductivity / d  # W/(m^2 K)
        # eps sigma (T^4 - T_s^4) = h_rad (T - T_s), h_rad frozen at the current T (exact at T = T_s).
        h_rad = prm[0].emissivity * STEFAN_BOLTZMANN * (t_p + t_s) * (t_p * t_p + t_s * t_s)
        capacity = prm[0].ember_density * d * prm[0].heat_capacity * prm[0].sphericity / 6.0  # m c / S, J/(m^2 K)
        heat_rate = (h_conv + h_rad) / capacity  # 1/s
        # Heat kept from burning: mdot dH chi / (m c) = 1.5 K dH chi / (d^2 c), K/s.
        heating = 1.5 * burn_rate * prm[0].heat_of_combustion * prm[0].heat_retained / (d * d * prm[0].heat_capacity)
        t_eq = (h_conv * t_air + h_rad * t_s) / (h_conv + h_rad) + heating / heat_rate
        temperature[p] = t_eq + (t_p - t_eq) * math.exp(-heat_rate * dt)
    if burning:
        d2 = d * d - burn_rate * dt
        limit = prm[0].burnout_fraction * birth_diameter[p]
        if d2 <= limit * limit:
            diameter[p] = limit
            status[p] = BURNT_OUT
        else:
            diameter[p] = math.sqrt(d2)

    if prm[0].rotation != 0.0 and landed:
        spin[p, 0] = 0.0
        spin[p, 1] = 0.0
        spin[p, 2] = 0.0
    elif prm[0].rotation != 0.0:
        # A torque-free sphere spins at half the air's vorticity; Stokes rotational relaxation
        # I dw/dt = pi mu d^3 (Omega/2 - w) (scaled like the drag by rho_drag / rho_a), time 1/(60 mu/(rho_p d^2)).
        half = 0.5 * dx
        vx1, vy1, vz1 = _sample_air(u, v, w, x + half, y, z, ox, oy, oz, dx)
        vx0, vy0, vz0 = _sample_air(u, v, w, x - half, y, z, ox, oy, oz, dx)
        wx1, wy1, wz1 = _sample_air(u, v, w, x, y + half, z, ox, oy, oz, dx)
        wx0, wy0, wz0 = _sample_air(u, v, w, x, y - half, z, ox, oy, oz, dx)
        dvdx = (vy1 - vy0) / dx
        dudy = (wx1 - wx0) / dx
        omega_x = 0.0
        omega_y = 0.0
        if three_d:
            zx1, zy1, zz1 = _sample_air(u, v, w, x, y, z + half, ox, oy, oz, dx)
            zx0, zy0, zz0 = _sample_air(u, v, w, x, y, z - half, ox, oy, oz, dx)
            omega_x = (wz1 - wz0) / dx - (zy1 - zy0) / dx
            omega_y = (zx1 - zx0) / dx - (vz1 - vz0) / dx
        omega_z = dvdx - dudy
        spin_rate = 60.0 * prm[0].air_viscosity * prm[0].drag_density_ratio / (prm[0].ember_density * d * d)
        keep = math.exp(-spin_rate * dt)
        spin[p, 0] = 0.5 * omega_x + (spin[p, 0] - 0.5 * omega_x) * keep
        spin[p, 1] = 0.5 * omega_y + (spin[p, 1] - 0.5 * omega_y) * keep
        spin[p, 2] = 0.5 * omega_z + (spin[p, 2] - 0.5 * omega_z) * keep

    touched = 0
    extinction = prm[0].extinction_temperature
    if contacts_on:
        if not landed:
            touched = _collide(pos, vel, p, 0.5 * diameter[p], prm, obstacle_kind, obstacle_data, x, y, z)
            contact[p] = touched
            touched = min(touched, 1)  # counted as one contact
        if contact[p] != 0:
            extinction = prm[0].fade_temperature

    age[p] += dt
    if temperature[p] <= extinction and status[p] == ALIVE:
        status[p] = EXTINGUISHED
    if prm[0].domain_cull != 0.0 and status[p] == ALIVE:
        px = pos[p, 0]
        py = pos[p, 1]
        pz = pos[p, 2]
        outside = (px < prm[0].domain_lo_x or px > prm[0].domain_hi_x
                   or py < prm[0].domain_lo_y or py > prm[0].domain_hi_y)
        if three_d and (pz < prm[0].domain_lo_z or pz > prm[0].domain_hi_z):
            outside = True
        if outside:
            status[p] = LEFT_DOMAIN
    return touched


@nb.njit(parallel=True, cache=True)
def _advance_range(u, v, w, uf, vf, wf, dims, air_temperature, ox, oy, oz, dx, pos, vel, diameter, birth_diameter,
                   temperature,
                   age, spin, turbulence, ids, status, contact, prm, obstacle_kind, obstacle_data, step_index,
                   start, stop, dt, dt_each):
    # _advance_one is inlined (numba IR) into this one loop: called as a function it would pass ~20 arrays
    # with their reference counts per ember, which cost more than the physics and serialise the threads.
    per_ember = dt_each.shape[0] > 0
    cooling_rate = prm[0].cooling_rate
    shared_decay = math.exp(-cooling_rate * dt)
    schmidt_cbrt = prm[0].schmidt ** (1.0 / 3.0)
    prandtl_cbrt = prm[0].prandtl ** (1.0 / 3.0)
    contacts = 0
    for p in nb.prange(start, stop):
        if status[p] == ALIVE:
            step = dt
            decay = shared_decay
            if per_ember:
                step = dt_each[p - start]
                decay = math.exp(-cooling_rate * step)
            # (uf, vf, wf, dims) as one tuple: past 30 arguments CPython compiles the call as f(*args), which
            # numba's IR inliner refuses.
            contacts += _advance_one(p, step, u, v, w, (uf, vf, wf, dims), air_temperature, ox, oy, oz, dx, pos,
                                     vel, diameter,
                                     birth_diameter, temperature, age, spin, turbulence, ids, status, contact,
                                     prm, obstacle_kind, obstacle_data, step_index, decay, schmidt_cbrt,
                                     prandtl_cbrt)
    return contacts


@nb.njit(cache=True)
def _stationary_turbulence(seed, ids, sigma, components, out):
    for p in range(ids.shape[0]):
        for c in range(components):
            # step_index -1 (wrapped): a counter no step uses.
            out[p, c] = sigma * counter_normal(seed, ids[p], np.uint64(0xFFFFFFFFFFFFFFFF) >> np.uint64(2), c)


def stationary_turbulence(*, seed, ids, velocity, dimension):
    """Unresolved velocities (N, 3) m/s drawn from the stationary OU distribution N(0, velocity^2) per
    component (z = 0 in 2D), a deterministic function of (seed, id): a newborn is already in the eddies."""
    out = np.zeros((ids.shape[0], 3))
    _stationary_turbulence(int(seed) % (1 << 52), np.ascontiguousarray(ids, dtype=np.uint64), float(velocity),
                           3 if dimension == 3 else 2, out)
    return out
