"""Counter-based random numbers: a value that depends only on its integer arguments (seed, a particle's id, a
step counter, a component), so that noise is the same on any thread count, in any particle order and after a
resume, with no generator state to save. Used by the embers' dispersion (``kernels/ember_general.py``) and the
SPH flame's (``kernels/flame_step.disperse``).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np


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
