"""Ember kernels: one fused pass per step over every live ember (motion, heat, burning, contacts, spin).

Physics (SI units, +y up, g = (0, -9.81, 0); Yoshida & Fujishiro, "Visual simulation of sparks considering
thermal airflow", eq. (1), and docs/embers.md for the derivations):

Motion, a sphere of volume-equivalent diameter d, mass m = rho_p pi d^3 / 6::

    m dU/dt = 1/2 C_d rho_drag A |u_a - U| (u_a - U) + (rho_p - rho_a) V g,      A = pi d^2 / 4,

with ``rho_drag`` = rho_p (the paper, ``drag_density: ember``) or rho_a (physics). Written as a linear
relaxation so that Re -> 0 never divides by zero::

    dU/dt = (u_a - U) / tau + g_eff,   g_eff = (1 - rho_a / rho_p) g,
    1 / tau = 18 mu G(Re) (rho_drag / rho_a) / (rho_p d^2),   G(Re) = C_d Re / 24,

because 1/2 C_d rho_drag A |du| = 3 pi mu d G (rho_drag / rho_a) (substitute C_d = 24 G / Re and
Re = rho_a |du| d / mu). Schiller-Naumann (the paper's C_d): G = 1 + 0.15 Re^0.687 for Re <= 1000 and
0.44 Re / 24 above; G(0) = 1 is Stokes drag. Non-spherical shapes use Haider & Levenspiel (1989).

Integrator: with G and u_a frozen over the step the ODE is linear with constant coefficients and is solved
exactly (exponential integrator), so every dt/tau is stable and the new velocity is a convex combination of
the old one and the local terminal velocity u_a + tau g_eff for the frozen tau. ``SCHEME_EXPONENTIAL`` freezes
them at the start of the step (first order, the paper's); ``SCHEME_EXPONENTIAL_MIDPOINT`` re-samples them after
an exact half step (second order, two air samples); ``SCHEME_ADAPTIVE`` (the default) takes them at a bounded
predicted half step, the air from the same samples and their gradient, with per-ember substeps where the drag
is stiff (second order, never overshoots the terminal speed: see the section "The adaptive scheme" below and
docs/embers.md). All are exact for Stokes drag in uniform air.

Cooling: ``COOLING_PAPER`` T <- T_s + (T - T_s) exp(-lambda dt) with lambda = -ln(1 - k) / dt_ref (the
paper's T^{n+1} = (1 - k)(T^n - T_s) + T_s at its own step, independent of dt at any other).
``COOLING_PHYSICAL`` convection (Ranz-Marshall Nu = 2 + 0.6 Re^1/2 Pr^1/3) plus radiation eps sigma (T^4 - T_s^4),
linearised about the current T and integrated exponentially (stable for any dt).
"""
import decimal
import math

import numba as nb
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from ember_bake.constants import GRAVITY, STEFAN_BOLTZMANN
from ember_bake.kernels.libm import fma
from ember_bake.kernels.staggered import sample_trilinear, sample_velocity

# Ember status codes (int8). Anything but ALIVE is removed at the next compaction.
ALIVE = 0
EXTINGUISHED = 1  # cooled to the extinction temperature
BURNT_OUT = 2  # shrank below the burnout fraction of its birth diameter
LEFT_DOMAIN = 3  # flew out of the domain box

SCHEME_EXPONENTIAL = 0
SCHEME_EXPONENTIAL_MIDPOINT = 1
SCHEME_ADAPTIVE = 2
SCHEMES = {"exponential": SCHEME_EXPONENTIAL, "exponential_midpoint": SCHEME_EXPONENTIAL_MIDPOINT,
           "adaptive": SCHEME_ADAPTIVE}

# The adaptive scheme takes one step while beta dt <= STIFFNESS_LIMIT at the start and at the predicted half
# step, beta = d(1/tau)/d ln|u_a - U| the rate at which the drag rate changes as the slip relaxes; else per-ember
# substeps that satisfy it. 0.05 keeps the path within 0.5 % of a converged reference for 0.05-50 mm embers
# launched at 0-10 m/s (docs/embers.md, tests/solvers/test_ember_accuracy.py); error ~ limit^1.5-2.
STIFFNESS_LIMIT = 0.05
MAX_SUBSTEPS = 100_000  # per ember and step: past this the rest of the step is taken whole (never reached in
# the tests: a 0.05 mm ember launched at 10 m/s with the paper's drag needs about 3000 in its first 1 ms step)

SHAPE_SPHERE = 0  # Schiller-Naumann, as the paper
SHAPE_HAIDER_LEVENSPIEL = 1  # disk / cylinder through their sphericity

COOLING_PAPER = 0
COOLING_PHYSICAL = 1

OBSTACLE_BOX = 0
OBSTACLE_SPHERE = 1
OBSTACLE_CYLINDER = 2
OBSTACLE_SHAPES = {"box": OBSTACLE_BOX, "sphere": OBSTACLE_SPHERE, "cylinder": OBSTACLE_CYLINDER}

# Layout of the float64 parameter vector the step kernel reads (see ``pack_parameters``).
P_AIR_DENSITY = 0  # rho_a, kg/m^3
P_AIR_VISCOSITY = 1  # mu, Pa s
P_EMBER_DENSITY = 2  # rho_p, kg/m^3
P_DRAG_DENSITY_RATIO = 3  # rho_drag / rho_a
P_SCHEME = 4
P_SHAPE = 5
P_HL_A = 6  # Haider-Levenspiel coefficients of the shape's sphericity
P_HL_B = 7
P_HL_C = 8
P_HL_D = 9
P_SPHERICITY = 10  # surface of the volume-equivalent sphere / the shape's surface
P_COOLING = 11
P_COOLING_RATE = 12  # lambda, 1/s (paper cooling)
P_SURROUNDING_TEMPERATURE = 13  # T_s, K
P_EXTINCTION_TEMPERATURE = 14  # K
P_HEAT_CAPACITY = 15  # J/(kg K)
P_EMISSIVITY = 16
P_AIR_CONDUCTIVITY = 17  # W/(m K)
P_PRANDTL = 18
P_CONVECT_TO_AIR = 19  # 1: convection towards the sampled air temperature, 0: towards T_s
P_BURNING = 20
P_BURNING_RATE = 21  # K0 of d(d^2)/dt = -K0 Sh/2, m^2/s
P_SCHMIDT = 22
P_BURNOUT_FRACTION = 23  # burnt out when d < fraction * birth diameter
P_HEAT_OF_COMBUSTION = 24  # J/kg
P_HEAT_RETAINED = 25  # fraction of the combustion heat that stays in the ember
P_GROUND = 26  # 1: the plane y = P_GROUND_HEIGHT is solid
P_GROUND_HEIGHT = 27  # m
P_RESTITUTION = 28
P_FRICTION = 29
P_REST_SPEED = 30  # m/s: slower normal rebounds stop (the ember rests)
P_DOMAIN_CULL = 31  # 1: embers leaving the box below die (LEFT_DOMAIN)
P_DOMAIN_LO_X = 32
P_DOMAIN_LO_Y = 33
P_DOMAIN_LO_Z = 34
P_DOMAIN_HI_X = 35
P_DOMAIN_HI_Y = 36
P_DOMAIN_HI_Z = 37
P_ROTATION = 38
P_DISPERSION = 39
P_DISPERSION_VELOCITY = 40  # rms unresolved velocity per component, m/s
P_DISPERSION_TIME = 41  # Lagrangian time scale T_L, s
P_DIMENSION = 42  # 2 or 3
P_SEED = 43  # for the counter-based dispersion noise (integer held exactly in a float64)
PARAMETER_COUNT = 44


# ---------------------------------------------------------------------------------------- Re^0.687, fast
# Schiller-Naumann's Re^0.687 is the single most expensive operation of an ember step: libm's pow is ~35
# cycles. With x = 2^e m (m in [1, 2)) and m in the POWER_INTERVALS-th interval around its centre c,
#     x^p = 2^(p e) c^p (1 + s)^p,   s = (m - c) / c,  |s| < 1 / (2 POWER_INTERVALS),
# the two factors from tables and (1 + s)^p by its binomial series to s^8 (first dropped term < 1e-18).
# Tables from 40-digit decimal arithmetic; the result is within 3 ulp of the correctly rounded value
# (tests/kernels/test_ember_kernels.py) at 2.5x the speed.
SCHILLER_NAUMANN_EXPONENT = 0.687
NEWTON_DRAG_SLOPE = 0.44 / 24.0  # G = C_d Re / 24 = this Re above Re 1000 (C_d = 0.44), folded once: x * c, not x / 24
POWER_INTERVALS_BITS = 6
POWER_INTERVALS = 1 << POWER_INTERVALS_BITS


def _power_tables(exponent):
    # 40-digit decimal arithmetic (7 ms), each entry then rounded once to float64: the same tables on every
    # platform, whatever its long double.
    with decimal.localcontext() as context:
        context.prec = 40
        p = decimal.Decimal(exponent)  # the float64 exponent, exactly
        step = decimal.Decimal(2) ** p
        value = (1 / step) ** 1023
        binade_power = []  # 2^(p e) for every biased exponent a float64 has (0 and subnormals read as
        for _ in range(2048):  # 2^-1023 m: harmless, they give x^p < 1e-210)
            binade_power.append(float(value))
            value *= step
        centres = [1 + (decimal.Decimal(j) + decimal.Decimal("0.5")) / POWER_INTERVALS
                   for j in range(POWER_INTERVALS)]
        centre_power = [float(c ** p) for c in centres]
        inverse_centre = [float(1 / c) for c in centres]
        series = [decimal.Decimal(1)]
        for k in range(1, 9):
            series.append(series[-1] * (p - (k - 1)) / k)
    return tuple(np.array(values, dtype=np.float64) for values in
                 (centre_power, inverse_centre, [float(c) for c in centres], binade_power,
                  [float(c) for c in series]))


(_POWER_CENTRE_POWER, _POWER_INVERSE_CENTRE, _POWER_CENTRE, _POWER_BINADE,
 _POWER_SERIES) = _power_tables(SCHILLER_NAUMANN_EXPONENT)


@intrinsic
def _float_bits(typingctx, value):
    """The IEEE-754 bits of a float64, as an int64."""
    if not (isinstance(value, types.Float) and value.bitwidth == 64):
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def _bits_float(typingctx, bits):
    """The float64 whose IEEE-754 bits are ``bits`` (int64)."""
    if not (isinstance(bits, types.Integer) and bits.bitwidth == 64):
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(bits), codegen


@nb.njit(inline="always", cache=True)
def schiller_naumann_power(reynolds):
    """Re^0.687 (dimensionless) for a finite Re >= 0, within 3 ulp (see the tables above); 0 gives < 1e-210."""
    bits = _float_bits(reynolds)
    binade = (bits >> 52) & 0x7FF  # biased exponent, 0..2046 for finite values
    interval = (bits >> (52 - POWER_INTERVALS_BITS)) & (POWER_INTERVALS - 1)
    mantissa = _bits_float((bits & 0x000FFFFFFFFFFFFF) | 0x3FF0000000000000)
    s = (mantissa - _POWER_CENTRE[interval]) * _POWER_INVERSE_CENTRE[interval]
    c = _POWER_SERIES
    tail = c[8]
    tail = fma(tail, s, c[7])
    tail = fma(tail, s, c[6])
    tail = fma(tail, s, c[5])
    tail = fma(tail, s, c[4])
    tail = fma(tail, s, c[3])
    tail = fma(tail, s, c[2])
    tail = fma(tail, s, c[1]) * s  # (1 + s)^p - 1
    centre = _POWER_CENTRE_POWER[interval]
    return _POWER_BINADE[binade] * fma(centre, tail, centre)


@nb.njit(cache=True)
def drag_factor(reynolds, shape, hl_a, hl_b, hl_c, hl_d):
    """G(Re) = C_d Re / 24 (dimensionless), finite and >= 1 at Re = 0.

    Sphere (Schiller & Naumann 1933, the paper's eq.): 1 + 0.15 Re^0.687 for Re <= 1000, else 0.44 Re / 24.
    Haider & Levenspiel (1989), C_d = 24/Re (1 + A Re^B) + C / (1 + D / Re): G = 1 + A Re^B + C Re^2 / (24 (Re + D)).
    """
    if shape == SHAPE_SPHERE:
        if reynolds <= 1000.0:
            return 1.0 + 0.15 * schiller_naumann_power(reynolds)
        return reynolds * NEWTON_DRAG_SLOPE
    return 1.0 + hl_a * reynolds ** hl_b + hl_c * reynolds * reynolds / (24.0 * (reynolds + hl_d))


@nb.njit(cache=True)
def phi_functions(h):
    """phi1(h) = (1 - e^-h)/h and phi2(h) = (h - 1 + e^-h)/h^2 for h >= 0, without cancellation.

    phi1 -> 1 and phi2 -> 1/2 as h -> 0; both -> 1/h as h -> infinity.
    """
    if h < 0.01:
        # Taylor series; the first dropped terms are below 2e-16 relative at h = 0.01. Above, the only
        # cancellation (in phi2) costs about 2 eps / h, below 5e-14.
        m = -h
        phi1 = fma(m, fma(m, fma(m, fma(m, fma(m, 1.0 / 720.0, 1.0 / 120.0), 1.0 / 24.0), 1.0 / 6.0), 0.5), 1.0)
        phi2 = fma(m, fma(m, fma(m, fma(m, fma(m, 1.0 / 5040.0, 1.0 / 720.0), 1.0 / 120.0), 1.0 / 24.0),
                          1.0 / 6.0), 0.5)
        return phi1, phi2
    one_minus_decay = -math.expm1(-h)
    inverse = 1.0 / h  # one division: without fastmath each is a real divide, the costliest scalar operation
    return one_minus_decay * inverse, (h - one_minus_decay) * inverse * inverse


@nb.njit(cache=True)
def exponential_drag_step(x, y, z, ux, uy, uz, ax, ay, az, g_eff, rate, dt):
    """Exact solution over dt of dU/dt = rate (u_a - U) + g_eff e_y (rate >= 0 in 1/s, air u_a constant).

    Returns the new position (m) and velocity (m/s)::

        U(dt) = U + (u_a - U) h phi1(h) + g dt phi1(h)
        X(dt) = X + U dt + (u_a - U) dt (1 - phi1(h)) + g dt^2 phi2(h),   h = rate dt.
    """
    h = rate * dt
    phi1, phi2 = phi_functions(h)
    relax = h * phi1  # 1 - e^-h, in [0, 1)
    lag = dt * h * phi2  # = dt (1 - phi1), without the cancellation
    sx = ax - ux
    sy = ay - uy
    sz = az - uz
    fall = g_eff * dt
    nx = fma(sx, lag, fma(ux, dt, x))
    ny = fma(fall * dt, phi2, fma(sy, lag, fma(uy, dt, y)))
    nz = fma(sz, lag, fma(uz, dt, z))
    return nx, ny, nz, fma(sx, relax, ux), fma(fall, phi1, fma(sy, relax, uy)), fma(sz, relax, uz)


@nb.njit(cache=True)
def _mix64(z):
    """SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijective 64-bit hash."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@nb.njit(cache=True)
def counter_normal(seed, ember_id, step_index, component):
    """A standard normal number that depends only on its four integer arguments (Box-Muller on two hashes).

    Counter-based so that the noise is the same on any thread count and after a resume (no RNG state).
    """
    key = _mix64(np.uint64(seed) ^ np.uint64(0x9E3779B97F4A7C15))
    key = _mix64(key ^ np.uint64(ember_id))
    key = _mix64(key ^ (np.uint64(step_index) * np.uint64(4) + np.uint64(component)))
    bits2 = _mix64(key ^ np.uint64(0xD1B54A32D192ED03))
    u1 = (float(key >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)
    u2 = float(bits2 >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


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
    mu = prm[P_AIR_VISCOSITY]
    reynolds = prm[P_AIR_DENSITY] * slip * diameter / mu
    g_factor = drag_factor(reynolds, int(prm[P_SHAPE]), prm[P_HL_A], prm[P_HL_B], prm[P_HL_C], prm[P_HL_D])
    rate = 18.0 * mu * g_factor * prm[P_DRAG_DENSITY_RATIO] / (prm[P_EMBER_DENSITY] * diameter * diameter)
    return rate, reynolds


@nb.njit(cache=True)
def _contact_response(pos, vel, p, nx, ny, nz, restitution, friction, rest_speed, x0, y0, z0):
    """Bounce off a surface of unit normal n: normal speed reversed times e, tangential reduced by Coulomb
    friction of the impulse (1 + e)|U.n|, clamped at zero (no reversal); slow rebounds stop (rest).

    Where friction holds the ember (static: no tangential speed left, no rebound) the step's tangential
    displacement is undone too, so a resting ember does not creep under a wind weaker than friction.
    Returns 1 on contact (the ember moved into the surface), else 0.
    """
    un = vel[p, 0] * nx + vel[p, 1] * ny + vel[p, 2] * nz
    if un >= 0.0:
        return 0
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
    return 1


@nb.njit(cache=True)
def _collide(pos, vel, p, radius, prm, obstacle_kind, obstacle_data, x0, y0, z0):
    """Push an ember (a sphere of ``radius``) out of the ground and the obstacles; returns 1 on contact."""
    contact = 0
    e_n = prm[P_RESTITUTION]
    mu_f = prm[P_FRICTION]
    v_rest = prm[P_REST_SPEED]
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
                    contact |= _contact_response(pos, vel, p, sign, 0.0, 0.0, e_n, mu_f, v_rest, x0, y0, z0)
                elif py <= pz:
                    sign = 1.0 if ry >= 0.0 else -1.0
                    pos[p, 1] = cy + sign * hy
                    contact |= _contact_response(pos, vel, p, 0.0, sign, 0.0, e_n, mu_f, v_rest, x0, y0, z0)
                else:
                    sign = 1.0 if rz >= 0.0 else -1.0
                    pos[p, 2] = cz + sign * hz
                    contact |= _contact_response(pos, vel, p, 0.0, 0.0, sign, e_n, mu_f, v_rest, x0, y0, z0)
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
                contact |= _contact_response(pos, vel, p, nx, ny, nz, e_n, mu_f, v_rest, x0, y0, z0)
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
                    contact |= _contact_response(pos, vel, p, nx, 0.0, nz, e_n, mu_f, v_rest, x0, y0, z0)
                elif top <= bottom:
                    pos[p, 1] = cy + height + radius
                    contact |= _contact_response(pos, vel, p, 0.0, 1.0, 0.0, e_n, mu_f, v_rest, x0, y0, z0)
                else:
                    pos[p, 1] = cy - radius
                    contact |= _contact_response(pos, vel, p, 0.0, -1.0, 0.0, e_n, mu_f, v_rest, x0, y0, z0)
    if prm[P_GROUND] != 0.0:
        floor = prm[P_GROUND_HEIGHT] + radius
        if pos[p, 1] < floor:
            pos[p, 1] = floor
            _contact_response(pos, vel, p, 0.0, 1.0, 0.0, e_n, mu_f, v_rest, x0, y0, z0)
            contact = 1
    return contact


@nb.njit(inline="always", cache=True)
def _advance_one(p, dt, u, v, w, flat_air, air_temperature, ox, oy, oz, dx, pos, vel, diameter, birth_diameter,
                 temperature, age, spin, turbulence, ids, status, contact, prm, obstacle_kind, obstacle_data,
                 step_index, paper_decay, schmidt_cbrt, prandtl_cbrt):
    """Advance ember ``p`` by ``dt`` seconds; ``paper_decay`` = exp(-lambda dt) of the paper cooling and
    ``schmidt_cbrt``, ``prandtl_cbrt`` = Sc^1/3, Pr^1/3 are hoisted out of the loop (a libm call each less per
    ember). See the module docstring for the equations."""
    dispersion = prm[P_DISPERSION] != 0.0
    three_d = prm[P_DIMENSION] > 2.5
    ember_id = ids[p]
    if dispersion:
        # Ornstein-Uhlenbeck unresolved velocity, exact update: stationary rms sigma, correlation time T_L.
        decay = math.exp(-dt / prm[P_DISPERSION_TIME])
        kick = prm[P_DISPERSION_VELOCITY] * math.sqrt(max(0.0, 1.0 - decay * decay))
        seed = int(prm[P_SEED])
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
    g_eff = -GRAVITY * (1.0 - prm[P_AIR_DENSITY] / prm[P_EMBER_DENSITY])

    scheme = int(prm[P_SCHEME])
    if scheme == SCHEME_ADAPTIVE:
        tx = 0.0
        ty = 0.0
        tz = 0.0
        if dispersion:
            tx = turbulence[p, 0]
            ty = turbulence[p, 1]
            tz = turbulence[p, 2]
        # The expressions of _paper_constants (the same bits; an inlined call inside this inlined function
        # is beyond numba's IR inliner).
        reynolds_coefficient = prm[P_AIR_DENSITY] / prm[P_AIR_VISCOSITY]
        rate_coefficient = 18.0 * prm[P_AIR_VISCOSITY] * prm[P_DRAG_DENSITY_RATIO] / prm[P_EMBER_DENSITY]
        uf, vf, wf, dims = flat_air
        nx, ny, nz, nux, nuy, nuz, reynolds, _ = adaptive_motion(
            uf, vf, wf, dims, ox, oy, oz, 1.0 / dx, x, y, z, ux, uy, uz, d, dt, g_eff, reynolds_coefficient,
            rate_coefficient, int(prm[P_SHAPE]), prm[P_HL_A], prm[P_HL_B], prm[P_HL_C], prm[P_HL_D], tx, ty, tz)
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
    t_s = prm[P_SURROUNDING_TEMPERATURE]
    t_p = temperature[p]
    burning = prm[P_BURNING] != 0.0
    burn_rate = 0.0
    if burning:
        # d^2-law with convective (film-theory) enhancement: d(d^2)/dt = -K0 Sh/2, Sh = 2 + 0.6 Re^1/2 Sc^1/3.
        burn_rate = prm[P_BURNING_RATE] * (1.0 + 0.3 * math.sqrt(reynolds) * schmidt_cbrt)
    if int(prm[P_COOLING]) == COOLING_PAPER:
        temperature[p] = fma(t_p - t_s, paper_decay, t_s)
    else:
        t_air = t_s
        if prm[P_CONVECT_TO_AIR] != 0.0:
            t_air = _sample_cell(air_temperature, x, y, z, ox, oy, oz, dx, 0.5, 0.5, 0.5)
        nusselt = 2.0 + 0.6 * math.sqrt(reynolds) * prandtl_cbrt
        h_conv = nusselt * prm[P_AIR_CONDUCTIVITY] / d  # W/(m^2 K)
        # eps sigma (T^4 - T_s^4) = h_rad (T - T_s), h_rad frozen at the current T (exact at T = T_s).
        h_rad = prm[P_EMISSIVITY] * STEFAN_BOLTZMANN * (t_p + t_s) * (t_p * t_p + t_s * t_s)
        capacity = prm[P_EMBER_DENSITY] * d * prm[P_HEAT_CAPACITY] * prm[P_SPHERICITY] / 6.0  # m c / S, J/(m^2 K)
        heat_rate = (h_conv + h_rad) / capacity  # 1/s
        # Heat kept from burning: mdot dH chi / (m c) = 1.5 K dH chi / (d^2 c), K/s.
        heating = 1.5 * burn_rate * prm[P_HEAT_OF_COMBUSTION] * prm[P_HEAT_RETAINED] / (d * d * prm[P_HEAT_CAPACITY])
        t_eq = (h_conv * t_air + h_rad * t_s) / (h_conv + h_rad) + heating / heat_rate
        temperature[p] = t_eq + (t_p - t_eq) * math.exp(-heat_rate * dt)
    if burning:
        d2 = d * d - burn_rate * dt
        limit = prm[P_BURNOUT_FRACTION] * birth_diameter[p]
        if d2 <= limit * limit:
            diameter[p] = limit
            status[p] = BURNT_OUT
        else:
            diameter[p] = math.sqrt(d2)

    if prm[P_ROTATION] != 0.0:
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
        spin_rate = 60.0 * prm[P_AIR_VISCOSITY] * prm[P_DRAG_DENSITY_RATIO] / (prm[P_EMBER_DENSITY] * d * d)
        keep = math.exp(-spin_rate * dt)
        spin[p, 0] = 0.5 * omega_x + (spin[p, 0] - 0.5 * omega_x) * keep
        spin[p, 1] = 0.5 * omega_y + (spin[p, 1] - 0.5 * omega_y) * keep
        spin[p, 2] = 0.5 * omega_z + (spin[p, 2] - 0.5 * omega_z) * keep

    touched = 0
    if prm[P_GROUND] != 0.0 or obstacle_kind.shape[0] > 0:  # else ``contact`` may be a one-slot placeholder
        touched = _collide(pos, vel, p, 0.5 * diameter[p], prm, obstacle_kind, obstacle_data, x, y, z)
        contact[p] = touched

    age[p] += dt
    if temperature[p] <= prm[P_EXTINCTION_TEMPERATURE] and status[p] == ALIVE:
        status[p] = EXTINGUISHED
    if prm[P_DOMAIN_CULL] != 0.0 and status[p] == ALIVE:
        px = pos[p, 0]
        py = pos[p, 1]
        pz = pos[p, 2]
        outside = (px < prm[P_DOMAIN_LO_X] or px > prm[P_DOMAIN_HI_X]
                   or py < prm[P_DOMAIN_LO_Y] or py > prm[P_DOMAIN_HI_Y])
        if three_d and (pz < prm[P_DOMAIN_LO_Z] or pz > prm[P_DOMAIN_HI_Z]):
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
    cooling_rate = prm[P_COOLING_RATE]
    shared_decay = math.exp(-cooling_rate * dt)
    schmidt_cbrt = prm[P_SCHMIDT] ** (1.0 / 3.0)
    prandtl_cbrt = prm[P_PRANDTL] ** (1.0 / 3.0)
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


# --------------------------------------------------------------------------------------------------------------
# The paper model's own kernel: Schiller-Naumann spheres, paper cooling, no burning, contacts, spin or
# dispersion (domain culling and both schemes stay). The general kernel above pays for every option with
# branches and per-ember parameter reads; this one has none of them and is small enough that its sampler
# inlines in seconds. Same equations and the same order of operations as the general kernel; the only
# differences are algebraic (1/dx and 1/(rho_p d^2) multiplied instead of divided) and fused multiply-adds,
# a few ulps per step (tests/kernels/test_ember_kernels.py compares the two). Each ember is still a pure
# function of its own state, so thread count, order and resume never change a result.

PARALLEL_MIN = 4096  # fewer embers than this are advanced on one thread
# No fastmath at all, not even FMA contraction: LLVM contracts (or not) a*b+c differently in a vectorised loop
# and its scalar remainder, and the vector width differs between CPUs (AVX2 here, AVX-512 there), so an
# ember's bits would depend on its slot, the chunking and the CPU vendor (issue #12: 1 position in 3600 an
# ulp apart on AMD EPYC). Plain IEEE-754 operations give the same bits in every loop on every x86-64 CPU.


@nb.njit(inline="always", cache=True)
def _axis(g, n):
    """Lower sample index and upper weight of index coordinate ``g`` along ``n`` samples, clamped.

    The same numbers as ``staggered.axis_weights`` (constant extrapolation outside; ``n == 1`` gives
    (0, 0.0); NaN clamps to the lower end), without branches: the upper index is ``i + 1`` where ``n > 1``.
    """
    if not g > 0.0:
        g = 0.0
    g = min(g, n - 1.0)
    i = max(min(int(g), n - 2), 0)
    return i, g - i


@nb.njit(inline="always", cache=True)
def _lerp8(f, b, di, dj, dk, fx, fy, fz):
    """Trilinear value from the flat field ``f`` at base index ``b`` (uint64) with corner strides di, dj, dk."""
    b1 = b + dk
    f000 = f[b]
    f010 = f[b + dj]
    f001 = f[b1]
    f011 = f[b1 + dj]
    c00 = fma(fx, f[b + di] - f000, f000)  # a + f (b - a): one subtraction and one FMA per lerp
    c10 = fma(fx, f[b + dj + di] - f010, f010)
    c01 = fma(fx, f[b1 + di] - f001, f001)
    c11 = fma(fx, f[b1 + dj + di] - f011, f011)
    c0 = fma(fy, c10 - c00, c00)
    c1 = fma(fy, c11 - c01, c01)
    return fma(fz, c1 - c0, c0)


@nb.njit(inline="always", cache=True)
def _paper_air(uf, vf, wf, dims, x, y, z, ox, oy, oz, inv_dx):
    """Staggered trilinear air velocity (m/s) at (x, y, z) m from flat u, v, w (a local variant of
    ``staggered.sample_velocity``: the six axis weights are shared by the three components).

    ``dims`` (int64, 15): sample counts x-face, x-centre, y-face, y-centre, z-face, z-centre, then the
    strides (i, j) of u, v, w and the corner steps (0 on an axis of one sample) packed as described in
    :func:`_paper_dims`.
    """
    gx = (x - ox) * inv_dx
    gy = (y - oy) * inv_dx
    gz = (z - oz) * inv_dx
    ixf, fxf = _axis(gx, dims[0])
    ixc, fxc = _axis(gx - 0.5, dims[1])
    iyf, fyf = _axis(gy, dims[2])
    iyc, fyc = _axis(gy - 0.5, dims[3])
    izf, fzf = _axis(gz, dims[4])
    izc, fzc = _axis(gz - 0.5, dims[5])
    u_i, u_j, v_i, v_j, w_i, w_j = dims[6], dims[7], dims[8], dims[9], dims[10], dims[11]
    step_xc, step_yc, step_zc = dims[12], dims[13], dims[14]
    # u: x face, y and z centres; v: y face; w: z face. A face axis has n + 1 >= 2 samples, so its step is
    # the stride; a centre axis of one sample (2D z, uniform air) has step 0.
    bu = np.uint64(ixf * u_i + iyc * u_j + izc)
    bv = np.uint64(ixc * v_i + iyf * v_j + izc)
    bw = np.uint64(ixc * w_i + iyc * w_j + izf)
    ax = _lerp8(uf, bu, np.uint64(u_i * min(dims[0] - 1, 1)), np.uint64(u_j * step_yc), np.uint64(step_zc),
                fxf, fyc, fzc)
    ay = _lerp8(vf, bv, np.uint64(v_i * step_xc), np.uint64(v_j * min(dims[2] - 1, 1)), np.uint64(step_zc),
                fxc, fyf, fzc)
    az = _lerp8(wf, bw, np.uint64(w_i * step_xc), np.uint64(w_j * step_yc), np.uint64(min(dims[4] - 1, 1)),
                fxc, fyc, fzf)
    return ax, ay, az


@nb.njit(inline="always", cache=True)
def _paper_rate(ax, ay, az, ux, uy, uz, d, reynolds_per_slip_diameter, rate_per_g_over_d2):
    """1/tau (1/s) with Schiller-Naumann G(Re) = 1 + 0.15 Re^0.687 (Re <= 1000), 0.44 Re / 24 above."""
    sx = ax - ux
    sy = ay - uy
    sz = az - uz
    reynolds = reynolds_per_slip_diameter * math.sqrt(sx * sx + sy * sy + sz * sz) * d
    if reynolds <= 1000.0:
        g_factor = 1.0 + 0.15 * schiller_naumann_power(reynolds)
    else:
        g_factor = reynolds * NEWTON_DRAG_SLOPE
    return rate_per_g_over_d2 * g_factor / (d * d)


# --------------------------------------------------------------------------------------------------------------
# The adaptive scheme (the default): second order, one air gather per step, per-ember substeps where stiff.
#
# One step of dt from (X, U) with the air a0 and its gradient J (1/s) at X, k0 = 1/tau and beta0 there:
#   predictor (first order, bounded for any k0 dt):  r = min(k0 dt/2, 1), q = min(k0 dt/4, 1)
#       U_h = U + (a0 - U) r + g_eff min(dt/2, 1/k0),   X_h = X + dt/2 (U + (a0 - U) q) + g_eff dt/2 min(dt/4, 1/k0)
#   air at the half step from the gradient (the same eight samples, no second gather): a_h = a0 + J (X_h - X)
#   (J per cell width, the displacement in cell widths)
#   k_h, beta_h at (a_h - U_h); the exact exponential step of dt with a_h and k_h frozen (exponential_drag_step).
# The midpoint rule makes it second order; the predictor's r >= 1 - e^{-k0 dt/2} means that a predicted half-step
# slip never lags the exact one, so the step never carries an ember past its terminal speed (docs/embers.md:
# "What is guaranteed"). Where beta dt > STIFFNESS_LIMIT at the start or the half step, the step is split into
# substeps that each satisfy it (at most MAX_SUBSTEPS): the cost lands only on the stiff embers.


@nb.njit(inline="always", cache=True)
def _lerp8_slope(f, b, di, dj, dk, fx, fy, fz):
    """:func:`_lerp8`'s value (the same operations, so the same bits) and its derivatives with respect to the
    three fractions fx, fy, fz."""
    b1 = b + dk
    f000 = f[b]
    f100 = f[b + di]
    f010 = f[b + dj]
    f110 = f[b + dj + di]
    f001 = f[b1]
    f101 = f[b1 + di]
    f011 = f[b1 + dj]
    f111 = f[b1 + dj + di]
    x00 = f100 - f000
    x10 = f110 - f010
    x01 = f101 - f001
    x11 = f111 - f011
    c00 = fma(fx, x00, f000)
    c10 = fma(fx, x10, f010)
    c01 = fma(fx, x01, f001)
    c11 = fma(fx, x11, f011)
    y0 = c10 - c00
    y1 = c11 - c01
    c0 = fma(fy, y0, c00)
    c1 = fma(fy, y1, c01)
    d_fz = c1 - c0
    value = fma(fz, d_fz, c0)
    e0 = fma(fy, x10 - x00, x00)
    e1 = fma(fy, x11 - x01, x01)
    d_fx = fma(fz, e1 - e0, e0)
    d_fy = fma(fz, y1 - y0, y0)
    return value, d_fx, d_fy, d_fz


@nb.njit(inline="always", cache=True)
def _paper_air_slope(uf, vf, wf, dims, x, y, z, ox, oy, oz, inv_dx):
    """The air (m/s) of :func:`_paper_air` (the same bits) and its derivatives per cell width, d a_i / d g_j
    (m/s, row-major; g = (x - origin) / dx), those of the trilinear interpolant of the cell the point is in.

    Outside the samples the value is clamped (constant) while the derivative is the boundary cell's: the
    half-step air it predicts there extrapolates that cell linearly (embers outside the grid are culled or
    ride uniform air, whose derivatives are zero: an axis of one sample has step 0)."""
    gx = (x - ox) * inv_dx
    gy = (y - oy) * inv_dx
    gz = (z - oz) * inv_dx
    ixf, fxf = _axis(gx, dims[0])
    ixc, fxc = _axis(gx - 0.5, dims[1])
    iyf, fyf = _axis(gy, dims[2])
    iyc, fyc = _axis(gy - 0.5, dims[3])
    izf, fzf = _axis(gz, dims[4])
    izc, fzc = _axis(gz - 0.5, dims[5])
    u_i, u_j, v_i, v_j, w_i, w_j = dims[6], dims[7], dims[8], dims[9], dims[10], dims[11]
    step_xc, step_yc, step_zc = dims[12], dims[13], dims[14]
    bu = np.uint64(ixf * u_i + iyc * u_j + izc)
    bv = np.uint64(ixc * v_i + iyf * v_j + izc)
    bw = np.uint64(ixc * w_i + iyc * w_j + izf)
    ax, ux_x, ux_y, ux_z = _lerp8_slope(uf, bu, np.uint64(u_i * min(dims[0] - 1, 1)), np.uint64(u_j * step_yc),
                                        np.uint64(step_zc), fxf, fyc, fzc)
    ay, vy_x, vy_y, vy_z = _lerp8_slope(vf, bv, np.uint64(v_i * step_xc), np.uint64(v_j * min(dims[2] - 1, 1)),
                                        np.uint64(step_zc), fxc, fyf, fzc)
    az, wz_x, wz_y, wz_z = _lerp8_slope(wf, bw, np.uint64(w_i * step_xc), np.uint64(w_j * step_yc),
                                        np.uint64(min(dims[4] - 1, 1)), fxc, fyc, fzf)
    return ax, ay, az, ux_x, ux_y, ux_z, vy_x, vy_y, vy_z, wz_x, wz_y, wz_z


@nb.njit(inline="always", cache=True)
def _rate_and_slope(sx, sy, sz, d, reynolds_coefficient, per_d2, shape, hl_a, hl_b, hl_c, hl_d):
    """(1/tau, beta, Re) for the slip (sx, sy, sz) = u_a - U (m/s) of an ember of diameter d (m), with
    ``per_d2`` = rate_coefficient / d^2 (1/s): 1/tau = per_d2 G(Re) and beta = 1/tau d ln G / d ln Re (1/s),
    the rate at which 1/tau changes per unit of ln |slip|. Schiller-Naumann (shape 0): beta = per_d2 0.687
    (G - 1) below Re 1000, = 1/tau above (C_d constant); Haider-Levenspiel otherwise."""
    reynolds = reynolds_coefficient * math.sqrt(fma(sx, sx, fma(sy, sy, sz * sz))) * d
    if shape == SHAPE_SPHERE:
        if reynolds <= 1000.0:
            excess = 0.15 * schiller_naumann_power(reynolds)
            g_factor = 1.0 + excess
            g_slope = SCHILLER_NAUMANN_EXPONENT * excess
        else:
            g_factor = reynolds * NEWTON_DRAG_SLOPE
            g_slope = g_factor
    else:
        power = hl_a * reynolds ** hl_b
        quadratic = hl_c * reynolds * reynolds / (24.0 * (reynolds + hl_d))
        g_factor = 1.0 + power + quadratic
        g_slope = hl_b * power + quadratic * (reynolds + 2.0 * hl_d) / (reynolds + hl_d)
    return per_d2 * g_factor, per_d2 * g_slope, reynolds


@nb.njit(inline="always", cache=True)
def _half_step_air(x, y, z, ux, uy, uz, ax, ay, az, jxx, jxy, jxz, jyx, jyy, jyz, jzx, jzy, jzz, rate, g_eff, dt,
                   inv_dx):
    """The adaptive scheme's predictor: the half-step velocity U_h (m/s) and the air a_h (m/s) at the
    half-step position, from the air, its derivatives per cell width (:func:`_paper_air_slope`) and 1/tau at
    the step start (see the section comment)."""
    relax = min(0.5 * rate * dt, 1.0)
    drift = min(0.25 * rate * dt, 1.0)
    # min(dt/2, 1/rate) and min(dt/4, 1/rate), dividing only where the minimum is 1/rate (stiff embers).
    fall = 0.5 * dt if relax < 1.0 else 1.0 / rate
    sink = 0.25 * dt if drift < 1.0 else 1.0 / rate
    sx = ax - ux
    sy = ay - uy
    sz = az - uz
    half = 0.5 * dt * inv_dx  # the half-step displacement in cell widths
    mx = half * fma(sx, drift, ux)
    my = half * fma(g_eff, sink, fma(sy, drift, uy))
    mz = half * fma(sz, drift, uz)
    hax = fma(jxz, mz, fma(jxy, my, fma(jxx, mx, ax)))
    hay = fma(jyz, mz, fma(jyy, my, fma(jyx, mx, ay)))
    haz = fma(jzz, mz, fma(jzy, my, fma(jzx, mx, az)))
    return fma(sx, relax, ux), fma(g_eff, fall, fma(sy, relax, uy)), fma(sz, relax, uz), hax, hay, haz


@nb.njit(cache=True)
def adaptive_motion(uf, vf, wf, dims, ox, oy, oz, inv_dx, x, y, z, ux, uy, uz, d, dt, g_eff, reynolds_coefficient,
                    rate_coefficient, shape, hl_a, hl_b, hl_c, hl_d, tx, ty, tz):
    """The adaptive scheme over dt (s) for one ember, with substeps where it is stiff: returns the new position
    (m), velocity (m/s), the Reynolds number of the last midpoint and the number of substeps taken.

    (tx, ty, tz) m/s is added to the sampled air (the dispersion model's unresolved velocity, 0 otherwise).
    A pure function of its arguments, so an ember ends the same whether its step ran here or in the paper
    kernel's vector loops (which compute the unsplit case with the same operations)."""
    remaining = dt
    substeps = 0
    reynolds = 0.0
    trial = dt
    per_d2 = rate_coefficient / (d * d)
    while remaining > 0.0:
        (ax, ay, az, jxx, jxy, jxz, jyx, jyy, jyz, jzx, jzy, jzz) = _paper_air_slope(uf, vf, wf, dims, x, y, z, ox,
                                                                                     oy, oz, inv_dx)
        ax += tx
        ay += ty
        az += tz
        rate, slope, reynolds = _rate_and_slope(ax - ux, ay - uy, az - uz, d, reynolds_coefficient, per_d2, shape,
                                                hl_a, hl_b, hl_c, hl_d)
        h = min(remaining, trial)
        if substeps > 0 and slope * h > STIFFNESS_LIMIT:
            h = STIFFNESS_LIMIT / slope
        while True:
            hux, huy, huz, hax, hay, haz = _half_step_air(x, y, z, ux, uy, uz, ax, ay, az, jxx, jxy, jxz, jyx, jyy,
                                                          jyz, jzx, jzy, jzz, rate, g_eff, h, inv_dx)
            half_rate, half_slope, reynolds = _rate_and_slope(hax - hux, hay - huy, haz - huz, d,
                                                              reynolds_coefficient, per_d2, shape, hl_a, hl_b,
                                                              hl_c, hl_d)
            stiffest = max(slope, half_slope)
            if stiffest * h <= STIFFNESS_LIMIT or substeps >= MAX_SUBSTEPS:
                break
            h = min(0.5 * h, 0.9 * STIFFNESS_LIMIT / stiffest)
        if h >= remaining or remaining - h <= 1e-12 * dt:
            h = remaining
            remaining = 0.0
        else:
            remaining -= h
        x, y, z, ux, uy, uz = exponential_drag_step(x, y, z, ux, uy, uz, hax, hay, haz, g_eff, half_rate, h)
        substeps += 1
        trial = 2.0 * h  # the stiffness falls as the slip relaxes: try a longer substep next
    return x, y, z, ux, uy, uz, reynolds, substeps


# The step runs over blocks of PAPER_BLOCK slots in three loops each: the air samples of the block, then
# the drag rates 1/tau, then the integration. Split, the first two loops vectorise (gathers; the second has
# no calls: the square root, Re^0.687 by ``schiller_naumann_power``, a division) and each is short enough
# for the processor to overlap several embers' memory reads. Every ember takes the same operations in the
# vector and the scalar code, so results still do not depend on an ember's slot
# (``test_paper_kernel_is_independent_of_the_slot_order``). LLVM vectorises these loops only with the block
# buffer allocated in the loop body (views of a shared scratch might alias the ember arrays) and with the
# midpoint scheme in its own kernel.
PAPER_BLOCK = 128  # slots per block (a multiple of the vector width)


@nb.njit(inline="always", cache=True)
def _block_air(uf, vf, wf, dims, points, b0, n, ox, oy, oz, inv_dx, buf):
    """buf[0:3, :n] = the air (m/s) at points[b0:b0 + n, 0:3] (m)."""
    for k in range(n):
        p = b0 + k
        ax, ay, az = _paper_air(uf, vf, wf, dims, points[p, 0], points[p, 1], points[p, 2], ox, oy, oz, inv_dx)
        buf[0, k] = ax
        buf[1, k] = ay
        buf[2, k] = az


@nb.njit(inline="always", cache=True)
def _block_rate(velocities, b0, c, diameter, d0, n, buf, reynolds_coefficient, rate_coefficient):
    """buf[3, :n] = 1/tau (1/s) of embers of diameter[d0:d0 + n] moving at velocities[b0:b0 + n, c:c + 3] in
    the air buf[0:3]."""
    for k in range(n):
        p = b0 + k
        buf[3, k] = _paper_rate(buf[0, k], buf[1, k], buf[2, k], velocities[p, c], velocities[p, c + 1],
                                velocities[p, c + 2], diameter[d0 + k], reynolds_coefficient, rate_coefficient)


@nb.njit(inline="always", cache=True)
def _paper_constants(prm, dt):
    rho_a = prm[P_AIR_DENSITY]
    mu = prm[P_AIR_VISCOSITY]
    rho_p = prm[P_EMBER_DENSITY]
    g_eff = -GRAVITY * (1.0 - rho_a / rho_p)
    reynolds_coefficient = rho_a / mu  # Re = rho_a |du| d / mu
    rate_coefficient = 18.0 * mu * prm[P_DRAG_DENSITY_RATIO] / rho_p  # 1/tau = this G / d^2
    cooling_rate = prm[P_COOLING_RATE]
    return g_eff, reynolds_coefficient, rate_coefficient, cooling_rate, math.exp(-cooling_rate * dt)


@nb.njit(parallel=True, cache=True)
def _advance_paper_range(uf, vf, wf, dims, ox, oy, oz, dx, pos, vel, diameter, temperature, age, status, prm,
                         start, stop, dt, dt_each):
    """The paper model, first-order scheme, over slots start:stop (status != ALIVE skipped); returns how many
    died this step.

    The last loop is repeated in :func:`_advance_paper_midpoint_range`: as a shared inlined function, or with
    the midpoint's loops in this kernel, LLVM vectorises neither kernel's first two loops (13 % slower)."""
    per_ember = dt_each.shape[0] > 0
    inv_dx = 1.0 / dx
    g_eff, reynolds_coefficient, rate_coefficient, cooling_rate, shared_decay = _paper_constants(prm, dt)
    t_s = prm[P_SURROUNDING_TEMPERATURE]
    t_ext = prm[P_EXTINCTION_TEMPERATURE]
    cull = prm[P_DOMAIN_CULL] != 0.0
    cull_z = prm[P_DIMENSION] > 2.5
    lo_x, lo_y, lo_z = prm[P_DOMAIN_LO_X], prm[P_DOMAIN_LO_Y], prm[P_DOMAIN_LO_Z]
    hi_x, hi_y, hi_z = prm[P_DOMAIN_HI_X], prm[P_DOMAIN_HI_Y], prm[P_DOMAIN_HI_Z]
    blocks = (stop - start + PAPER_BLOCK - 1) // PAPER_BLOCK
    died = 0
    for block in nb.prange(blocks):
        b0 = start + np.int64(block) * PAPER_BLOCK  # prange's index is unsigned (docs/numerics.md)
        n = min(stop - b0, PAPER_BLOCK)
        buf = np.empty((4, PAPER_BLOCK))  # the air (3) and the drag rate at each slot of the block
        _block_air(uf, vf, wf, dims, pos, b0, n, ox, oy, oz, inv_dx, buf)
        _block_rate(vel, b0, 0, diameter, b0, n, buf, reynolds_coefficient, rate_coefficient)
        local = 0
        for k in range(n):
            p = b0 + k
            if status[p] != ALIVE:
                continue
            step = dt
            decay = shared_decay
            if per_ember:
                step = dt_each[p - start]
                decay = math.exp(-cooling_rate * step)
            nx, ny, nz, nux, nuy, nuz = exponential_drag_step(pos[p, 0], pos[p, 1], pos[p, 2], vel[p, 0],
                                                              vel[p, 1], vel[p, 2], buf[0, k], buf[1, k],
                                                              buf[2, k], g_eff, buf[3, k], step)
            pos[p, 0] = nx
            pos[p, 1] = ny
            pos[p, 2] = nz
            vel[p, 0] = nux
            vel[p, 1] = nuy
            vel[p, 2] = nuz
            t_p = fma(temperature[p] - t_s, decay, t_s)
            temperature[p] = t_p
            age[p] += step
            if t_p <= t_ext:
                status[p] = EXTINGUISHED
                local += 1
            elif cull & ((nx < lo_x) | (nx > hi_x) | (ny < lo_y) | (ny > hi_y)
                         | (cull_z & ((nz < lo_z) | (nz > hi_z)))):  # bitwise: with `or` nothing vectorises
                status[p] = LEFT_DOMAIN
                local += 1
        died += local
    return died


@nb.njit(parallel=True, cache=True)
def _advance_paper_midpoint_range(uf, vf, wf, dims, ox, oy, oz, dx, pos, vel, diameter, temperature, age, status,
                                  prm, start, stop, dt, dt_each):
    """As :func:`_advance_paper_range` with the second-order scheme: the step takes the air and the drag rate
    at the half step."""
    per_ember = dt_each.shape[0] > 0
    inv_dx = 1.0 / dx
    g_eff, reynolds_coefficient, rate_coefficient, cooling_rate, shared_decay = _paper_constants(prm, dt)
    t_s = prm[P_SURROUNDING_TEMPERATURE]
    t_ext = prm[P_EXTINCTION_TEMPERATURE]
    cull = prm[P_DOMAIN_CULL] != 0.0
    cull_z = prm[P_DIMENSION] > 2.5
    lo_x, lo_y, lo_z = prm[P_DOMAIN_LO_X], prm[P_DOMAIN_LO_Y], prm[P_DOMAIN_LO_Z]
    hi_x, hi_y, hi_z = prm[P_DOMAIN_HI_X], prm[P_DOMAIN_HI_Y], prm[P_DOMAIN_HI_Z]
    blocks = (stop - start + PAPER_BLOCK - 1) // PAPER_BLOCK
    died = 0
    for block in nb.prange(blocks):
        b0 = start + np.int64(block) * PAPER_BLOCK  # prange's index is unsigned (docs/numerics.md)
        n = min(stop - b0, PAPER_BLOCK)
        buf = np.empty((4, PAPER_BLOCK))  # the air (3) and the drag rate at each slot of the block
        _block_air(uf, vf, wf, dims, pos, b0, n, ox, oy, oz, inv_dx, buf)
        _block_rate(vel, b0, 0, diameter, b0, n, buf, reynolds_coefficient, rate_coefficient)
        half = np.empty((PAPER_BLOCK, 6))  # half-step position and velocity
        for k in range(n):
            p = b0 + k
            step = dt_each[p - start] if per_ember else dt
            (half[k, 0], half[k, 1], half[k, 2], half[k, 3], half[k, 4],
             half[k, 5]) = exponential_drag_step(pos[p, 0], pos[p, 1], pos[p, 2], vel[p, 0], vel[p, 1], vel[p, 2],
                                                 buf[0, k], buf[1, k], buf[2, k], g_eff, buf[3, k], 0.5 * step)
        _block_air(uf, vf, wf, dims, half, 0, n, ox, oy, oz, inv_dx, buf)
        _block_rate(half, 0, 3, diameter, b0, n, buf, reynolds_coefficient, rate_coefficient)
        local = 0
        for k in range(n):
            p = b0 + k
            if status[p] != ALIVE:
                continue
            step = dt
            decay = shared_decay
            if per_ember:
                step = dt_each[p - start]
                decay = math.exp(-cooling_rate * step)
            nx, ny, nz, nux, nuy, nuz = exponential_drag_step(pos[p, 0], pos[p, 1], pos[p, 2], vel[p, 0],
                                                              vel[p, 1], vel[p, 2], buf[0, k], buf[1, k],
                                                              buf[2, k], g_eff, buf[3, k], step)
            pos[p, 0] = nx
            pos[p, 1] = ny
            pos[p, 2] = nz
            vel[p, 0] = nux
            vel[p, 1] = nuy
            vel[p, 2] = nuz
            t_p = fma(temperature[p] - t_s, decay, t_s)
            temperature[p] = t_p
            age[p] += step
            if t_p <= t_ext:
                status[p] = EXTINGUISHED
                local += 1
            elif cull & ((nx < lo_x) | (nx > hi_x) | (ny < lo_y) | (ny > hi_y)
                         | (cull_z & ((nz < lo_z) | (nz > hi_z)))):  # bitwise: with `or` nothing vectorises
                status[p] = LEFT_DOMAIN
                local += 1
        died += local
    return died


@nb.njit(parallel=True, cache=True)
def _advance_paper_adaptive_range(uf, vf, wf, dims, ox, oy, oz, dx, pos, vel, diameter, temperature, age, status,
                                  prm, start, stop, dt, dt_each):
    """As :func:`_advance_paper_range` with the adaptive scheme: one gather of the air and its gradient, the
    predictor and the half-step drag rate in vectorised loops; embers that are stiff at this step
    (:data:`STIFFNESS_LIMIT`) take their substeps in :func:`adaptive_motion`, the same operations in scalar
    code. Returns how many died this step."""
    per_ember = dt_each.shape[0] > 0
    inv_dx = 1.0 / dx
    g_eff, reynolds_coefficient, rate_coefficient, cooling_rate, shared_decay = _paper_constants(prm, dt)
    t_s = prm[P_SURROUNDING_TEMPERATURE]
    t_ext = prm[P_EXTINCTION_TEMPERATURE]
    cull = prm[P_DOMAIN_CULL] != 0.0
    cull_z = prm[P_DIMENSION] > 2.5
    lo_x, lo_y, lo_z = prm[P_DOMAIN_LO_X], prm[P_DOMAIN_LO_Y], prm[P_DOMAIN_LO_Z]
    hi_x, hi_y, hi_z = prm[P_DOMAIN_HI_X], prm[P_DOMAIN_HI_Y], prm[P_DOMAIN_HI_Z]
    blocks = (stop - start + PAPER_BLOCK - 1) // PAPER_BLOCK
    died = 0
    for block in nb.prange(blocks):
        b0 = start + np.int64(block) * PAPER_BLOCK  # prange's index is unsigned (docs/numerics.md)
        n = min(stop - b0, PAPER_BLOCK)
        buf = np.empty((16, PAPER_BLOCK))  # air (3), its gradient (9), 1/tau, beta, rate_coefficient/d^2, stiff
        for k in range(n):
            p = b0 + k
            (buf[0, k], buf[1, k], buf[2, k], buf[3, k], buf[4, k], buf[5, k], buf[6, k], buf[7, k], buf[8, k],
             buf[9, k], buf[10, k], buf[11, k]) = _paper_air_slope(uf, vf, wf, dims, pos[p, 0], pos[p, 1],
                                                                    pos[p, 2], ox, oy, oz, inv_dx)
        for k in range(n):
            p = b0 + k
            d = diameter[p]
            per_d2 = rate_coefficient / (d * d)
            buf[14, k] = per_d2
            buf[12, k], buf[13, k], _ = _rate_and_slope(buf[0, k] - vel[p, 0], buf[1, k] - vel[p, 1],
                                                        buf[2, k] - vel[p, 2], d, reynolds_coefficient, per_d2,
                                                        SHAPE_SPHERE, 0.0, 0.0, 0.0, 0.0)
        for k in range(n):
            p = b0 + k
            step = dt_each[p - start] if per_ember else dt
            hux, huy, huz, hax, hay, haz = _half_step_air(
                pos[p, 0], pos[p, 1], pos[p, 2], vel[p, 0], vel[p, 1], vel[p, 2], buf[0, k], buf[1, k], buf[2, k],
                buf[3, k], buf[4, k], buf[5, k], buf[6, k], buf[7, k], buf[8, k], buf[9, k], buf[10, k], buf[11, k],
                buf[12, k], g_eff, step, inv_dx)
            half_rate, half_slope, _ = _rate_and_slope(hax - hux, hay - huy, haz - huz, diameter[p],
                                                       reynolds_coefficient, buf[14, k], SHAPE_SPHERE, 0.0, 0.0,
                                                       0.0, 0.0)
            buf[0, k] = hax
            buf[1, k] = hay
            buf[2, k] = haz
            buf[12, k] = half_rate
            buf[15, k] = max(buf[13, k], half_slope) * step > STIFFNESS_LIMIT
        local = 0
        stiff = 0
        for k in range(n):
            p = b0 + k
            if status[p] != ALIVE:
                continue
            step = dt
            decay = shared_decay
            if per_ember:
                step = dt_each[p - start]
                decay = math.exp(-cooling_rate * step)
            t_p = fma(temperature[p] - t_s, decay, t_s)
            temperature[p] = t_p
            age[p] += step
            if t_p <= t_ext:
                status[p] = EXTINGUISHED
                local += 1
            if buf[15, k] != 0.0:  # stiff: moved by the loop below; a call in this loop costs every ember
                buf[15, k] = 2.0  # (the registers it clobbers are spilled around it)
                stiff += 1
                continue
            nx, ny, nz, nux, nuy, nuz = exponential_drag_step(pos[p, 0], pos[p, 1], pos[p, 2], vel[p, 0],
                                                              vel[p, 1], vel[p, 2], buf[0, k], buf[1, k],
                                                              buf[2, k], g_eff, buf[12, k], step)
            pos[p, 0] = nx
            pos[p, 1] = ny
            pos[p, 2] = nz
            vel[p, 0] = nux
            vel[p, 1] = nuy
            vel[p, 2] = nuz
            if (status[p] == ALIVE) & cull & ((nx < lo_x) | (nx > hi_x) | (ny < lo_y) | (ny > hi_y)
                                              | (cull_z & ((nz < lo_z) | (nz > hi_z)))):
                status[p] = LEFT_DOMAIN
                local += 1
        if stiff:
            for k in range(n):
                p = b0 + k
                if buf[15, k] != 2.0:  # not stiff, or dead before this step
                    continue
                step = dt_each[p - start] if per_ember else dt
                nx, ny, nz, nux, nuy, nuz, _, _ = adaptive_motion(
                    uf, vf, wf, dims, ox, oy, oz, inv_dx, pos[p, 0], pos[p, 1], pos[p, 2], vel[p, 0], vel[p, 1],
                    vel[p, 2], diameter[p], step, g_eff, reynolds_coefficient, rate_coefficient, SHAPE_SPHERE, 0.0,
                    0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                pos[p, 0] = nx
                pos[p, 1] = ny
                pos[p, 2] = nz
                vel[p, 0] = nux
                vel[p, 1] = nuy
                vel[p, 2] = nuz
                if (status[p] == ALIVE) & cull & ((nx < lo_x) | (nx > hi_x) | (ny < lo_y) | (ny > hi_y)
                                                  | (cull_z & ((nz < lo_z) | (nz > hi_z)))):
                    status[p] = LEFT_DOMAIN
                    local += 1
        died += local
    return died


_DIMS_CACHE = {}


def _paper_dims(u, v, w):
    """The int64 layout vector of :func:`_paper_air` for C-contiguous u, v, w, or None when their shapes do
    not share axes as a MAC grid's (v, w: the same x samples; u, w: y; u, v: z) - then the general path."""
    shapes = (u.shape, v.shape, w.shape)
    if shapes not in _DIMS_CACHE:
        if len(_DIMS_CACHE) > 16:
            _DIMS_CACHE.clear()
        _DIMS_CACHE[shapes] = _paper_dims_of(u, v, w)
    return _DIMS_CACHE[shapes]


def _paper_dims_of(u, v, w):
    if not (v.shape[0] == w.shape[0] and u.shape[1] == w.shape[1] and u.shape[2] == v.shape[2]):
        return None
    return np.array([u.shape[0], v.shape[0], v.shape[1], u.shape[1], w.shape[2], u.shape[2],
                     u.shape[1] * u.shape[2], u.shape[2], v.shape[1] * v.shape[2], v.shape[2],
                     w.shape[1] * w.shape[2], w.shape[2],
                     min(v.shape[0] - 1, 1), min(u.shape[1] - 1, 1), min(u.shape[2] - 1, 1)], dtype=np.int64)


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


def is_paper_model(parameters, obstacle_kind):
    """True where :func:`advance_embers` can take the paper model's kernel (no optional physics on)."""
    prm = parameters
    return (int(prm[P_SHAPE]) == SHAPE_SPHERE and int(prm[P_COOLING]) == COOLING_PAPER and prm[P_BURNING] == 0.0
            and prm[P_GROUND] == 0.0 and obstacle_kind.shape[0] == 0 and prm[P_ROTATION] == 0.0
            and prm[P_DISPERSION] == 0.0)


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


_NO_TEMPERATURE = np.full((1, 1, 1), 0.0)
_NO_STEPS = np.zeros(0)
_NO_DIMS = np.zeros(15, dtype=np.int64)  # never read: only the adaptive scheme reads dims


def advance_embers(*, u, v, w, origin, dx, position, velocity, diameter, birth_diameter, temperature, age, spin,
                   turbulence, ids, status, contact, parameters, obstacle_kind, obstacle_data, step_index, dt,
                   start=0, stop=None, dt_each=None, air_temperature=None, general=False):
    """Advance the embers ``start:stop`` of the arrays in place (status != ALIVE are skipped).

    ``u, v, w`` staggered air velocity (m/s, see ``kernels.staggered``); ``position``/``velocity``/``spin``/
    ``turbulence`` (N, 3) float64 in m, m/s, rad/s, m/s; ``diameter``/``birth_diameter`` (N,) m (volume-
    equivalent sphere); ``temperature`` (N,) K; ``age`` (N,) s; ``ids`` (N,) uint64; ``status``/``contact``
    (N,) int8; ``parameters`` from :func:`pack_parameters`; obstacles from :func:`obstacle_arrays`. Arrays of
    options that are off are never touched: ``spin`` (no rotation), ``turbulence`` (no dispersion) and
    ``contact`` (no ground, no obstacles) may then be one-row placeholders, and ``birth_diameter`` may be
    ``diameter`` itself (no burning: the diameter never changes). ``dt`` (s) for all, or ``dt_each``
    (stop - start,) for per-ember steps (newborns). Returns the number of contacts. ``air_temperature`` a
    cell-centred K field (used by physical cooling when flagged).

    The paper model (:func:`is_paper_model`) runs its own branch-free kernel unless ``general`` is set.
    """
    if stop is None:
        stop = position.shape[0]
    if stop - start < PARALLEL_MIN:
        # A few embers: one thread. Waking a second one costs more than the work, and on a loaded machine
        # an omp launch can wait milliseconds for a descheduled thread (docs/numerics.md).
        threads = nb.get_num_threads()
        if threads > 1:
            nb.set_num_threads(1)
            try:
                return advance_embers(u=u, v=v, w=w, origin=origin, dx=dx, position=position, velocity=velocity,
                                      diameter=diameter, birth_diameter=birth_diameter, temperature=temperature,
                                      age=age, spin=spin, turbulence=turbulence, ids=ids, status=status,
                                      contact=contact, parameters=parameters, obstacle_kind=obstacle_kind,
                                      obstacle_data=obstacle_data, step_index=step_index, dt=dt, start=start,
                                      stop=stop, dt_each=dt_each, air_temperature=air_temperature,
                                      general=general)
            finally:
                nb.set_num_threads(threads)
    u, v, w = (np.ascontiguousarray(f, dtype=np.float64) for f in (u, v, w))
    dims = _paper_dims(u, v, w)
    if dims is None and int(parameters[P_SCHEME]) == SCHEME_ADAPTIVE:
        raise ValueError("the adaptive ember scheme needs staggered (MAC) air: u, v, w of shapes (nx + 1, ny, nz), "
                         f"(nx, ny + 1, nz), (nx, ny, nz + 1); got {u.shape}, {v.shape}, {w.shape}")
    if not general and is_paper_model(parameters, obstacle_kind):
        if dims is not None:
            steps = _NO_STEPS if dt_each is None else np.ascontiguousarray(dt_each, dtype=np.float64)
            step = float(dt) if dt_each is None else float(steps.max(initial=0.0))
            kernel = {SCHEME_EXPONENTIAL: _advance_paper_range, SCHEME_EXPONENTIAL_MIDPOINT:
                      _advance_paper_midpoint_range, SCHEME_ADAPTIVE: _advance_paper_adaptive_range}[
                          int(parameters[P_SCHEME])]
            kernel(u.reshape(-1), v.reshape(-1), w.reshape(-1), dims, float(origin[0]), float(origin[1]),
                   float(origin[2]), float(dx), position, velocity, diameter, temperature, age, status, parameters,
                   np.int64(start), np.int64(stop), step, steps)
            return 0
    field = _NO_TEMPERATURE if air_temperature is None else air_temperature
    args = (u, v, w, u.reshape(-1), v.reshape(-1), w.reshape(-1), _NO_DIMS if dims is None else dims, field,
            float(origin[0]), float(origin[1]), float(origin[2]), float(dx), position, velocity,
            diameter, birth_diameter, temperature, age, spin, turbulence, ids, status, contact, parameters,
            obstacle_kind, obstacle_data, np.int64(step_index), np.int64(start), np.int64(stop))
    if dt_each is None:
        return int(_advance_range(*args, float(dt), _NO_STEPS))
    dt_each = np.ascontiguousarray(dt_each, dtype=np.float64)
    return int(_advance_range(*args, float(dt_each.max(initial=0.0)), dt_each))


# --------------------------------------------------------------------------------------------------------------
# Parameters and shapes


def haider_levenspiel_coefficients(sphericity):
    """A, B, C, D of Haider & Levenspiel (1989), Powder Technol. 58:63-70, eq. (10), for sphericity psi."""
    psi = float(sphericity)
    a = math.exp(2.3288 - 6.4581 * psi + 2.4486 * psi ** 2)
    b = 0.0964 + 0.5565 * psi
    c = math.exp(4.905 - 13.8944 * psi + 18.4222 * psi ** 2 - 10.2599 * psi ** 3)
    d = math.exp(1.4681 + 12.2584 * psi - 20.7322 * psi ** 2 + 15.8855 * psi ** 3)
    return a, b, c, d


def shape_sphericity(shape, aspect_ratio):
    """Sphericity psi (area of the volume-equivalent sphere / the shape's area) of a sphere, a disk of
    thickness = aspect_ratio x diameter, or a cylinder of length = aspect_ratio x diameter."""
    if shape == "sphere":
        return 1.0
    diameter = 1.0
    length = aspect_ratio * diameter
    volume = math.pi * diameter ** 2 * length / 4.0
    area = 2.0 * math.pi * diameter ** 2 / 4.0 + math.pi * diameter * length
    return math.pi ** (1.0 / 3.0) * (6.0 * volume) ** (2.0 / 3.0) / area


def volume_equivalent_diameter(shape, diameter, aspect_ratio):
    """Diameter (m) of the sphere with the volume of a ``shape`` of ``diameter`` (m): d (1.5 aspect)^(1/3)."""
    if shape == "sphere":
        return float(diameter)
    return float(diameter) * (1.5 * aspect_ratio) ** (1.0 / 3.0)


def pack_parameters(*, air_density, air_viscosity, ember_density, drag_density, scheme="adaptive",
                    shape="sphere", aspect_ratio=1.0, cooling="paper", cooling_coefficient=1.5e-4,
                    cooling_reference_dt=1e-3, surrounding_temperature=300.0, extinction_temperature=1000.0,
                    heat_capacity=1100.0, emissivity=0.9, air_conductivity=0.03, prandtl=0.7,
                    convect_to_air=False, burning=False, burning_rate=1e-7,
                    schmidt=0.7, burnout_fraction=0.2, heat_of_combustion=3.0e7, heat_retained=0.3,
                    ground=False, ground_height=0.0, restitution=0.3, friction=0.4, rest_speed=0.05,
                    domain_bounds=None, rotation=False, dispersion=False, dispersion_velocity=0.0,
                    dispersion_time=0.1, dimension=3, seed=0):
    """The float64 parameter vector of :func:`advance_embers` from named SI values.

    ``drag_density`` is 'ember' (rho_p in the drag, as the paper writes eq. 1) or 'air' (rho_a, physics).
    ``cooling_coefficient`` k per ``cooling_reference_dt`` s is converted to the rate -ln(1 - k)/dt_ref (1/s).
    ``domain_bounds`` ((x0, y0, z0), (x1, y1, z1)) m or None (never culled).
    """
    prm = np.zeros(PARAMETER_COUNT, dtype=np.float64)
    prm[P_AIR_DENSITY] = air_density
    prm[P_AIR_VISCOSITY] = air_viscosity
    prm[P_EMBER_DENSITY] = ember_density
    if drag_density == "ember":
        prm[P_DRAG_DENSITY_RATIO] = ember_density / air_density
    elif drag_density == "air":
        prm[P_DRAG_DENSITY_RATIO] = 1.0
    else:
        raise ValueError(f"drag_density must be 'ember' or 'air', not {drag_density!r}")
    prm[P_SCHEME] = SCHEMES[scheme]
    if shape == "sphere":
        prm[P_SHAPE] = SHAPE_SPHERE
        prm[P_SPHERICITY] = 1.0
    elif shape in ("disk", "cylinder"):
        psi = shape_sphericity(shape, aspect_ratio)
        prm[P_SHAPE] = SHAPE_HAIDER_LEVENSPIEL
        prm[P_SPHERICITY] = psi
        prm[P_HL_A:P_HL_D + 1] = haider_levenspiel_coefficients(psi)
    else:
        raise ValueError(f"shape must be sphere, disk or cylinder, not {shape!r}")
    prm[P_COOLING] = {"paper": COOLING_PAPER, "physical": COOLING_PHYSICAL}[cooling]
    prm[P_COOLING_RATE] = -math.log1p(-cooling_coefficient) / cooling_reference_dt
    prm[P_SURROUNDING_TEMPERATURE] = surrounding_temperature
    prm[P_EXTINCTION_TEMPERATURE] = extinction_temperature
    prm[P_HEAT_CAPACITY] = heat_capacity
    prm[P_EMISSIVITY] = emissivity
    prm[P_AIR_CONDUCTIVITY] = air_conductivity
    prm[P_PRANDTL] = prandtl
    prm[P_CONVECT_TO_AIR] = 1.0 if convect_to_air else 0.0
    prm[P_BURNING] = 1.0 if burning else 0.0
    prm[P_BURNING_RATE] = burning_rate
    prm[P_SCHMIDT] = schmidt
    prm[P_BURNOUT_FRACTION] = burnout_fraction
    prm[P_HEAT_OF_COMBUSTION] = heat_of_combustion
    prm[P_HEAT_RETAINED] = heat_retained
    prm[P_GROUND] = 1.0 if ground else 0.0
    prm[P_GROUND_HEIGHT] = ground_height
    prm[P_RESTITUTION] = restitution
    prm[P_FRICTION] = friction
    prm[P_REST_SPEED] = rest_speed
    if domain_bounds is not None:
        prm[P_DOMAIN_CULL] = 1.0
        prm[P_DOMAIN_LO_X:P_DOMAIN_LO_Z + 1] = domain_bounds[0]
        prm[P_DOMAIN_HI_X:P_DOMAIN_HI_Z + 1] = domain_bounds[1]
    prm[P_ROTATION] = 1.0 if rotation else 0.0
    prm[P_DISPERSION] = 1.0 if dispersion and dispersion_velocity > 0.0 else 0.0
    prm[P_DISPERSION_VELOCITY] = dispersion_velocity
    prm[P_DISPERSION_TIME] = dispersion_time
    prm[P_DIMENSION] = dimension
    prm[P_SEED] = float(int(seed) % (1 << 52))  # exact in a float64
    return prm


def obstacle_arrays(obstacles):
    """(kind int64 (M,), data float64 (M, 6)) from shapes given as mappings or objects with ``shape``,
    ``center`` (m) and ``size`` (box full extents, m) / ``radius`` (m) / ``height`` (m, cylinder, base at
    ``center``). Data rows: box (cx, cy, cz, sx, sy, sz); sphere (cx, cy, cz, r); cylinder (cx, cy, cz, r, h)."""
    kinds = []
    rows = []
    for item in obstacles or ():
        get = item.get if isinstance(item, dict) else (lambda name, item=item: getattr(item, name, None))
        shape = get("shape")
        if shape not in OBSTACLE_SHAPES:
            raise ValueError(f"obstacle shape must be one of {', '.join(OBSTACLE_SHAPES)}, not {shape!r}")
        center = tuple(float(c) for c in get("center"))
        row = list(center) + [0.0, 0.0, 0.0]
        if shape == "box":
            row[3:6] = [float(s) for s in get("size")]
        elif shape == "sphere":
            row[3] = float(get("radius"))
        else:
            row[3] = float(get("radius"))
            row[4] = float(get("height"))
        kinds.append(OBSTACLE_SHAPES[shape])
        rows.append(row)
    return np.array(kinds, dtype=np.int64), np.array(rows, dtype=np.float64).reshape(len(rows), 6)


def drag_factor_values(reynolds, *, shape="sphere", aspect_ratio=1.0):
    """G(Re) = C_d Re / 24 for an array of Reynolds numbers (NumPy; for tests and documentation)."""
    reynolds = np.asarray(reynolds, dtype=np.float64)
    if shape == "sphere":
        return np.where(reynolds <= 1000.0, 1.0 + 0.15 * reynolds ** 0.687, 0.44 * reynolds / 24.0)
    a, b, c, d = haider_levenspiel_coefficients(shape_sphericity(shape, aspect_ratio))
    return 1.0 + a * reynolds ** b + c * reynolds ** 2 / (24.0 * (reynolds + d))
