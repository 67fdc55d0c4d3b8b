"""Blackbody emission colour of an ember from its temperature, in linear Rec.709/sRGB primaries.

Planck's law integrated against the CIE 1931 2-degree colour matching functions (the multi-lobe Gaussian
fit of Wyman, Sloan & Shirley 2013, "Simple Analytic Approximations to the CIE XYZ Color Matching
Functions", JCGT 2(2)), then XYZ -> linear sRGB (IEC 61966-2-1 matrix, D65 white). The colour is
normalised to its largest component = 1 (negative components from out-of-gamut chromaticities clipped to
0), the hue a shader multiplies by an intensity; the luminance itself is given separately in cd/m^2
(683 lm/W x the integral of B_lambda ybar), which rises about 50x from 1000 K to 1200 K. The fit puts the
1000 K chromaticity within 0.011 of the CIE tables (its far-red tail), 2000 K within 0.003.
"""
import numpy as np

from ember_bake.kernels import libm

_WAVELENGTHS_NM = np.arange(360.0, 831.0, 1.0)
_XYZ_TO_LINEAR_SRGB = np.array([[3.2404542, -1.5371385, -0.4985314],
                                [-0.9692660, 1.8760108, 0.0415560],
                                [0.0556434, -0.2040259, 1.0572252]])
_TABLE_MIN_K = 300.0
_TABLE_MAX_K = 6000.0
_TABLE_STEP_K = 5.0
_table = None


def _lobe(wavelength, mean, sigma_below, sigma_above):
    sigma = np.where(wavelength < mean, sigma_below, sigma_above)
    return libm.exp(-0.5 * ((wavelength - mean) / sigma) ** 2)


def cie_matching_functions(wavelength_nm):
    """xbar, ybar, zbar at wavelengths (nm) (Wyman, Sloan & Shirley 2013, multi-lobe fit)."""
    lam = np.asarray(wavelength_nm, dtype=np.float64)
    xbar = (1.056 * _lobe(lam, 599.8, 37.9, 31.0) + 0.362 * _lobe(lam, 442.0, 16.0, 26.7)
            - 0.065 * _lobe(lam, 501.1, 20.4, 26.2))
    ybar = 0.821 * _lobe(lam, 568.8, 46.9, 40.5) + 0.286 * _lobe(lam, 530.9, 16.3, 31.1)
    zbar = 1.217 * _lobe(lam, 437.0, 11.8, 36.0) + 0.681 * _lobe(lam, 459.0, 26.0, 13.8)
    return xbar, ybar, zbar


def planck_radiance(wavelength_m, temperature):
    """Spectral radiance B_lambda (W / (m^2 sr m)) of a blackbody at ``temperature`` K."""
    h = 6.62607015e-34
    c = 2.99792458e8
    k = 1.380649e-23
    lam = np.asarray(wavelength_m, dtype=np.float64)
    t = np.asarray(temperature, dtype=np.float64)
    fifth = lam * lam * lam * lam * lam  # not lam ** 5: NumPy's power is CPU-dispatched (kernels/libm.py)
    return 2.0 * h * c * c / fifth / libm.expm1(h * c / (lam * k * t))


def blackbody_xyz(temperature):
    """CIE XYZ (W / (m^2 sr), unweighted by 683) of blackbodies at ``temperature`` K, shape (..., 3)."""
    t = np.asarray(temperature, dtype=np.float64)[..., None]
    lam = _WAVELENGTHS_NM * 1e-9
    radiance = planck_radiance(lam, t)  # (..., L)
    xbar, ybar, zbar = cie_matching_functions(_WAVELENGTHS_NM)
    step = 1e-9
    return np.stack([(radiance * xbar).sum(-1), (radiance * ybar).sum(-1), (radiance * zbar).sum(-1)], -1) * step


def _build_table():
    temperatures = np.arange(_TABLE_MIN_K, _TABLE_MAX_K + 0.5 * _TABLE_STEP_K, _TABLE_STEP_K)
    xyz = blackbody_xyz(temperatures)
    rgb = xyz @ _XYZ_TO_LINEAR_SRGB.T
    luminance = xyz[:, 1]
    rgb = np.maximum(rgb, 0.0)
    rgb = rgb / rgb.max(axis=1, keepdims=True)
    return temperatures, rgb, 683.0 * luminance


def emission(temperature):
    """(colour (N, 3) linear sRGB with max component 1, luminance (N,) cd/m^2) of blackbodies at ``temperature`` K.

    Interpolated in a 5 K table over 300..6000 K (temperatures outside are clamped to its ends).
    """
    global _table
    if _table is None:
        _table = _build_table()
    temperatures, rgb, luminance = _table
    t = np.clip(np.asarray(temperature, dtype=np.float64), temperatures[0], temperatures[-1])
    colour = np.stack([np.interp(t, temperatures, rgb[:, c]) for c in range(3)], axis=-1)
    # Luminance varies by orders of magnitude across the table: interpolate its logarithm.
    lum = libm.exp(np.interp(t, temperatures, libm.log(np.maximum(luminance, 1e-300))))
    return colour, lum
