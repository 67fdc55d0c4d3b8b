"""The SPH flame's emission: which gas particles the fuel sources give off in a step, where and how fast
(docs/flame.md, Emission). A base class of :class:`ember_bake.solvers.flame.FlameSolver`, whose sources, rates
and particle arrays it reads and appends to.

Emission is drawn per block of ``EMISSION_BLOCK`` seconds of continuous time from
``SeedSequence([seed, FLAME_STREAM, block])``: the same particles are born whatever the steps are.
"""
from __future__ import annotations

import math

import numpy as np

from ember_bake.scene.curves import is_curve
from ember_bake.solvers.flame_sources import sample_surface

FLAME_STREAM = 0x464C414D  # "FLAM": the flame's random stream
EMISSION_BLOCK = 0.05  # s of continuous time per emission draw
PARTICLE_ARRAYS = ("positions", "velocities", "mass", "temperature", "fuel", "age", "ids", "flame", "density")


class FlameEmission:
    """Births of the flame's gas particles (see the module docstring)."""

    def _block(self, block: int):
        """Births of one emission block: birth times (s), positions (m), velocities (m/s), both (n, 3)."""
        cached = self._blocks.get(block)
        if cached is not None:
            return cached
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, FLAME_STREAM, block]))
        times, points, velocities = [], [], []
        for source, rate, speed in zip(self.sources, self._rates, self._speeds):
            if is_curve(source.heat_release_rate):
                block_times, block_speeds = self._keyed_births(source.heat_release_rate, rate, speed, block, rng)
                if block_times.size == 0:
                    continue
                times.append(block_times)
                p, nrm = sample_surface(source, block_times.size, rng, self.dimension)
                points.append(p)
                velocities.append(nrm * block_speeds[:, None])
                continue
            count = (int(math.floor(rate * (block + 1) * EMISSION_BLOCK))
                     - int(math.floor(rate * block * EMISSION_BLOCK)))
            if count <= 0:
                continue
            # stratified birth times: one per 1/count of the block, jittered
            times.append((block + (np.arange(count) + rng.random(count)) / count) * EMISSION_BLOCK)
            p, nrm = sample_surface(source, count, rng, self.dimension)
            points.append(p)
            velocities.append(nrm * speed)
        if times:
            births = (np.concatenate(times), np.concatenate(points), np.concatenate(velocities))
        else:
            births = (np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))
        for old in [b for b in self._blocks if b < block - 1]:
            del self._blocks[old]
        self._blocks[block] = births
        return births

    def _keyed_births(self, curve, per_joule, speed_per_watt, block, rng):
        """Birth times (solver time, s) and emission speeds (m/s) of a keyed source in emission block ``block``:
        the count follows the particles its energy makes since the clock's start, N(t) = per_joule integral Q,
        so every block emits floor(N(end)) - floor(N(start)) and none is lost between blocks; the k-th particle
        is born where N reaches k + a jitter (stratified in N as a constant source's are in time)."""
        offset = self.scene_time_offset
        start, end = block * EMISSION_BLOCK, (block + 1) * EMISSION_BLOCK
        before = per_joule * curve.integral(offset, start + offset)
        within = per_joule * curve.integral(start + offset, end + offset)
        first, last = int(math.floor(before)), int(math.floor(before + within))
        count = last - first
        if count <= 0 or within <= 0.0:
            return np.zeros(0), np.zeros(0)
        amounts = np.clip(first + np.arange(count) + rng.random(count) - before, 0.0, within)
        scene_times = curve.inverse_integral(start + offset, end + offset, np.sort(amounts) / per_joule)
        power = curve._evaluate(scene_times)[:, 0]
        return scene_times - offset, speed_per_watt * np.maximum(power, 0.0)

    def _emit(self, t0: float, t1: float) -> None:
        if not self.sources:
            return
        first = int(math.floor(t0 / EMISSION_BLOCK))
        last = int(math.floor(t1 / EMISSION_BLOCK))
        new_t, new_p, new_v = [], [], []
        for block in range(first, last + 1):
            times, points, velocities = self._block(block)
            sel = (times >= t0) & (times < t1)
            if sel.any():
                new_t.append(times[sel])
                new_p.append(points[sel])
                new_v.append(velocities[sel])
        if not new_t:
            return
        birth = np.concatenate(new_t)
        velocities = np.concatenate(new_v)
        age = t1 - birth
        positions = np.concatenate(new_p) + velocities * age[:, None]
        k = birth.size
        ids = np.arange(self.next_id, self.next_id + k, dtype=np.uint64)
        self.next_id += k
        temperature = np.full(k, self.emission_temperature)
        mass = np.full(k, self.particle_mass)
        if not self._direct:
            self.heat_emitted += float(np.sum(mass * self.specific_heat * (temperature - self.ambient_temperature)))
        add = dict(positions=positions, velocities=velocities, mass=mass, temperature=temperature,
                   fuel=np.full(k, self._birth_fuel), age=age, ids=ids, flame=np.zeros(k),
                   density=np.full(k, self.emission_density))
        for name in PARTICLE_ARRAYS:
            setattr(self, name, np.concatenate([getattr(self, name), add[name]]))
        self._stats["emitted"] += k
