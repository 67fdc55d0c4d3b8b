"""Drag on an ember and the exact exponential step: Schiller-Naumann's G(Re) = C_d Re / 24 with a fast,
platform-independent Re^0.687, Haider-Levenspiel shapes, and phi-functions for the step of
dU/dt = (u_a - U)/tau + g_eff with tau and u_a frozen. Pure scalar functions; see ``kernels/embers.py``'s
docstring for the equations and docs/embers.md for their derivation."""
import decimal
import math

import numba as nb
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from ember_bake.kernels.libm import fma

SHAPE_SPHERE = 0  # Schiller-Naumann, as the paper
SHAPE_HAIDER_LEVENSPIEL = 1  # disk / cylinder through their sphericity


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



def drag_factor_values(reynolds, *, shape="sphere", aspect_ratio=1.0):
    """G(Re) = C_d Re / 24 for an array of Reynolds numbers (NumPy; for tests and documentation)."""
    reynolds = np.asarray(reynolds, dtype=np.float64)
    if shape == "sphere":
        return np.where(reynolds <= 1000.0, 1.0 + 0.15 * reynolds ** 0.687, 0.44 * reynolds / 24.0)
    a, b, c, d = haider_levenspiel_coefficients(shape_sphericity(shape, aspect_ratio))
    return 1.0 + a * reynolds ** b + c * reynolds ** 2 / (24.0 * (reynolds + d))
