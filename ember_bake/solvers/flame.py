"""The SPH flame: burning-gas particles emitted from the fuel, reacting, buoyant, coupled to the air grid.

After Mabuchi, Fujishiro & Ohno 2011 (an SPH gas whose simple reaction releases heat, buoyancy as the external
force) with the grid coupling of Fujisawa et al. 2020 in spirit; neither paper's constants are public, so the
model, its equations and every constant are documented in ``docs/flame.md``. Kernels: ``kernels/sph.py``
(sums), ``kernels/neighbours.py`` (cell grid), ``kernels/flame_reaction.py``, ``kernels/flame_coupling.py``,
``kernels/flame_step.py`` (the per-particle updates, fused); the exchange with the air: ``solvers/coupling.py``.

One substep of length dt (``step(dt)`` cuts dt into substeps no longer than :meth:`FlameSolver.stable_dt`):

1. sort the particles by cell (counting sort) and sample the air at them;
2. SPH density, pressure p = c_s^2 max(rho - rho_rest(T), 0), pair forces and heat diffusion;
3. buoyancy a_y += b g (T - T_air) / T; kick v += dt a, T += dt dT/dt;
4. reaction (exact exponential fuel decay), heat into the particle; ``reaction: oxygen_limited`` caps it by
   the air cells' oxygen;
5. drag / heat exchange with the air (implicit relaxations), their impulse and heat written into the grid;
6. with ``dispersion``, the random walk of the air's unresolved eddies; drift x += dt v (reflected at the
   floor); age += dt; remove burnt-and-cooled, too old or escaped particles (their sensible heat goes into the
   grid);
7. emit the particles born in [t, t + dt), each advanced from its birth time along its emission velocity
   (``solvers/flame_emission.py``).
"""
from __future__ import annotations

import math

import numpy as np

from ember_bake.constants import AIR_OXYGEN_MASS_FRACTION, GRAVITY
from ember_bake.errors import SceneError
from ember_bake.kernels import libm
from ember_bake.kernels.flame_reaction import limit_by_oxygen, react
from ember_bake.kernels.flame_step import disperse, drift, kick, max_speed_squared, permute_particles, removal_mask
from ember_bake.kernels.neighbours import build_cell_grid
from ember_bake.kernels.sph import PARALLEL_MIN, SUPPORT, pressure_from_density, sph_density, sph_forces
from ember_bake.kernels.threads import threads_for
from ember_bake.scene.curves import is_curve, peak, value_at
from ember_bake.scene.sections.flame_sph import emitted_fuel_fraction
from ember_bake.solvers import coupling
from ember_bake.solvers.air_interface import check_air
from ember_bake.solvers.flame_emission import PARTICLE_ARRAYS, FlameEmission
from ember_bake.solvers.flame_sources import (
    FuelSource,
    bed_diameter,
    characteristic_diameter,
    surface_area,
)

DISPERSION_STREAM = 0x44495350  # "DISP": xor-ed into the seed of the particles' random walk
SEARCH_REACH = 2  # neighbour cells of half the support radius (kernels/neighbours.py)

HEAT_TRANSFERS = ("direct", "exchange")
REACTIONS = ("premixed", "oxygen_limited")
MIXING_LENGTHS = ("fire", "bed")


def visible_flame_scale(reaction: str, stoichiometric_ratio: float) -> float:
    """How many times a particle's own volume its visible flame fills: 1 for the premixed gas (it is the burning
    mixture); 1 + s for the non-premixed volatiles (``reaction: oxygen_limited``), which burn with s times their
    mass of air: the flame is that mixture, the premixed particle's volume (docs/flame.md, "The flame grid")."""
    return 1.0 + float(stoichiometric_ratio) if reaction == "oxygen_limited" else 1.0


class FlameSolver(FlameEmission):
    """SPH burning gas. Every argument is keyword-only and SI; ``docs/flame.md`` states the equations.

    ``air``: the grid it exchanges with (the minimal interface of ``solvers/coupling.py``), or None for still
    air at ``ambient_temperature`` that takes no feedback (also the case for ``UniformAir``: a reservoir).
    ``floor`` (m): particles reflect at y = floor (default: the air grid's bottom, none without a grid).
    ``particle_spacing`` defaults to 0.01 m in 2D and 0.02 m in 3D, ``smoothing_ratio`` to 1.3 in 2D and 1.1
    in 3D (about 21 and 45 neighbours), as the scene keys do.
    """

    def __init__(self, *, dimension: int = 3, sources=(), seed: int = 0, air=None, floor: float | None = None,
                 ambient_temperature: float = 300.0, particle_spacing: float | None = None,
                 smoothing_ratio: float | None = None,
                 gas_density: float = 1.2, thermal_expansion: bool = True, sound_speed: float = 8.0,
                 viscosity: float = 1e-4, artificial_viscosity: float = 0.1, thermal_diffusivity: float = 2e-4,
                 specific_heat: float = 1200.0, heat_of_combustion: float = 1.5e7,
                 stoichiometric_ratio: float = 5.7, ignition_temperature: float = 600.0,
                 emission_temperature: float | None = None, pre_exponential: float = 200.0,
                 mixing_time_factor: float = 1.0,
                 activation_temperature: float = 1000.0, radiative_fraction: float = 0.3,
                 buoyancy: float = 1.0, drag_time: float = 0.05, heat_exchange_time: float = 0.2,
                 burnt_fraction: float = 0.02, removal_excess_temperature: float = 30.0, max_age: float = 3.0,
                 max_substeps: int = 64, heat_transfer: str = "direct", scene_time_offset: float = 0.0,
                 reaction: str = "premixed", dispersion: bool = False, mixing_length: str = "fire"):
        if dimension not in (2, 3):
            raise SceneError(f"flame: dimension {dimension} is not 2 or 3")
        if particle_spacing is None:
            particle_spacing = 0.01 if dimension == 2 else 0.02
        if smoothing_ratio is None:
            smoothing_ratio = 1.3 if dimension == 2 else 1.1
        positive = dict(particle_spacing=particle_spacing, smoothing_ratio=smoothing_ratio, gas_density=gas_density,
                        sound_speed=sound_speed, specific_heat=specific_heat, heat_of_combustion=heat_of_combustion,
                        ambient_temperature=ambient_temperature, ignition_temperature=ignition_temperature,
                        max_age=max_age)
        for name, value in positive.items():
            if not (value > 0.0 and math.isfinite(value)):
                raise SceneError(f"flame.{name} must be a positive number, not {value!r}")
        if not 0.0 <= radiative_fraction < 1.0:
            raise SceneError(f"flame.radiative_fraction must be in [0, 1), not {radiative_fraction!r}")
        if max_substeps < 1:
            raise SceneError(f"flame.max_substeps must be at least 1, not {max_substeps!r}")
        self.dimension = int(dimension)
        self.seed = int(seed)
        if air is not None:
            check_air(air)
        self.air = air
        from ember_bake.solvers.uniform_air import UniformAir

        self.feedback = air is not None and not isinstance(air, UniformAir)
        if floor is None and self.feedback:
            floor = float(coupling.air_bounds(air)[0][1])
        self.floor = floor
        self.ambient_temperature = float(ambient_temperature)
        self.particle_spacing = float(particle_spacing)
        self.smoothing_length = float(smoothing_ratio) * self.particle_spacing
        self.gas_density = float(gas_density)
        self.thermal_expansion = bool(thermal_expansion)
        self.sound_speed = float(sound_speed)
        self.viscosity = float(viscosity)
        self.artificial_viscosity = float(artificial_viscosity)
        self.thermal_diffusivity = float(thermal_diffusivity)
        self.specific_heat = float(specific_heat)
        self.heat_of_combustion = float(heat_of_combustion)
        self.stoichiometric_ratio = float(stoichiometric_ratio)
        self.ignition_temperature = float(ignition_temperature)
        self.pre_exponential = float(pre_exponential)
        self.mixing_time_factor = float(mixing_time_factor)
        if not (self.mixing_time_factor >= 0.0 and math.isfinite(self.mixing_time_factor)):
            raise SceneError(f"flame.mixing_time_factor must be >= 0, not {mixing_time_factor!r}")
        self.activation_temperature = float(activation_temperature)
        self.radiative_fraction = float(radiative_fraction)
        self.buoyancy = float(buoyancy)
        self.drag_time = float(drag_time)
        self.heat_exchange_time = float(heat_exchange_time)
        if heat_transfer not in HEAT_TRANSFERS:
            raise SceneError(f"flame.heat_transfer must be one of {', '.join(HEAT_TRANSFERS)}, not {heat_transfer!r}")
        # direct: the grid holds the gas's heat and the particles carry fuel at the air's temperature (docs/flame.md)
        self.heat_transfer = heat_transfer
        self._direct = heat_transfer == "direct"
        if reaction not in REACTIONS:
            raise SceneError(f"flame.reaction must be one of {', '.join(REACTIONS)}, not {reaction!r}")
        # oxygen_limited: the fuel burns with the oxygen of the air cells it is in (docs/flame.md, Reaction)
        self.reaction = reaction
        self._oxygen_limited = reaction == "oxygen_limited"
        if self._oxygen_limited and not (self._direct and self.feedback
                                         and getattr(air, "burnt_air", None) is not None):
            raise SceneError("flame.reaction: 'oxygen_limited' needs heat_transfer: direct and an air grid that "
                             "carries its burnt fraction (air.model: grid)")
        self.oxygen_per_fuel = AIR_OXYGEN_MASS_FRACTION * self.stoichiometric_ratio  # kg O2 per kg fuel
        self.dispersion = bool(dispersion)
        if self.dispersion and not (self.feedback and callable(getattr(air, "heat_diffusivity", None))):
            raise SceneError("flame.dispersion needs an air grid (air.model: grid): the particles walk with its "
                             "heat diffusivity")
        self.burnt_fraction = float(burnt_fraction)
        self.removal_excess_temperature = float(removal_excess_temperature)
        self.max_age = float(max_age)
        self.max_substeps = int(max_substeps)

        # derived constants (docs/flame.md, "Emission" and "Reaction")
        # Y0: premixed stoichiometric; oxygen_limited: the gas is the wood's volatiles alone, its air the grid's
        self.initial_fuel = emitted_fuel_fraction(self.reaction, self.stoichiometric_ratio)
        self.emission_temperature = float(emission_temperature if emission_temperature is not None
                                          else self.ignition_temperature)
        self.emission_density = self.rest_density(self.emission_temperature)
        self.particle_mass = self.emission_density * self.particle_spacing ** self.dimension
        # The gas leaves the bed already at T_e: that sensible heat, c_p (T_e - T_amb) / Y0 per kg of fuel, came
        # from the fire (it gasified and preheated the fuel), so the reaction releases the rest into the gas and
        # the air receives (1 - chi_r) Q in all, not (1 - chi_r) Q plus the emitted gas's heat (docs/flame.md).
        # (If T_e is so high that the emitted gas holds more than that, the reaction adds nothing more.)
        convective_per_fuel = (1.0 - self.radiative_fraction) * self.heat_of_combustion
        self.preheat_per_fuel = min(convective_per_fuel, self.specific_heat * max(
            self.emission_temperature - self.ambient_temperature, 0.0) / self.initial_fuel)
        self.heating_per_fuel = (convective_per_fuel - self.preheat_per_fuel) / self.specific_heat
        # Gas emitted at or above T_ign is born lit (the burning bed lit it): its fuel starts a hair (1e-12
        # relative) below Y0, which is how the reaction kernel tells a lit particle from an unlit one.
        self._birth_fuel = self.initial_fuel * (1.0 - 1e-12 if self.emission_temperature >= self.ignition_temperature
                                                else 1.0)
        self.adiabatic_temperature = self.emission_temperature + self.heating_per_fuel * self.initial_fuel

        self.sources = tuple(sources)
        # scene time (s) = this clock + scene_time_offset: where a keyed heat release rate is read
        self.scene_time_offset = float(scene_time_offset)
        self._keyed = any(is_curve(s.heat_release_rate) for s in self.sources)
        # mixing time tau_mix = C sqrt(D*/g) of the whole fire (docs/flame.md, "Reaction"); a keyed fire's follows
        # its heat release rate from substep to substep (_set_mixing_time), its flame intensity scale is its peak's.
        # mixing_length "bed": tau_mix = C sqrt(D/g) of the fuel bed's diameter D, whatever the fire's Q.
        if mixing_length not in MIXING_LENGTHS:
            raise SceneError(f"flame.mixing_length must be one of {', '.join(MIXING_LENGTHS)}, not {mixing_length!r}")
        self.mixing_length = mixing_length
        if mixing_length == "bed":
            self.mixing_scale = bed_diameter(self.sources, self.dimension)  # L (m) of tau_mix = C sqrt(L / g)
            self._keyed = False  # nothing of tau_mix follows Q
        else:
            self.mixing_scale = characteristic_diameter(sum(max(peak(s.heat_release_rate), 0.0)
                                                            for s in self.sources),
                                                        self.dimension, self.ambient_temperature)
        self.mixing_time = self.mixing_time_factor * math.sqrt(self.mixing_scale / GRAVITY)
        k_ad = self.pre_exponential * math.exp(-self.activation_temperature / self.adiabatic_temperature)
        self.reference_rate = self.initial_fuel * k_ad / (1.0 + k_ad * self.mixing_time)
        self._rates = []  # particles per second per source (a keyed source: per second per W, times Q(t))
        self._speeds = []  # emission speed (m/s) per source (keyed: m/s per W)
        for index, source in enumerate(self.sources):
            keyed = is_curve(source.heat_release_rate)
            if not keyed and source.heat_release_rate <= 0.0:
                self._rates.append(0.0)
                self._speeds.append(0.0)
                continue
            area = surface_area(source, self.dimension)
            if area <= 0.0:
                raise SceneError(f"flame.sources[{index}]: the {source.shape} has no emitting surface "
                                 f"(check its size/radius/height)")
            power = 1.0 if keyed else source.heat_release_rate
            mixture_rate = power / self.heat_of_combustion / self.initial_fuel  # kg/s
            self._rates.append(mixture_rate / self.particle_mass)
            self._speeds.append(mixture_rate / (self.emission_density * area))
        self._blocks: dict = {}
        self._table_width = 32 if self.dimension == 3 else 16
        self._table = None  # the neighbour table's memory, reused from substep to substep
        self._oxygen_work = None  # a cell grid for limit_by_oxygen, reused
        self._diffusivity = None  # the air's heat diffusivity per cell, for the random walk, reused
        self.substep_index = 0  # substeps taken: the random walk's counter (kernels/noise.py)

        self.time = 0.0
        self.next_id = 0
        self._max_acceleration = self.buoyancy * GRAVITY
        self.positions = np.zeros((0, 3))
        self.velocities = np.zeros((0, 3))
        self.mass = np.zeros(0)
        self.temperature = np.zeros(0)
        self.fuel = np.zeros(0)
        self.age = np.zeros(0)
        self.ids = np.zeros(0, dtype=np.uint64)
        self.flame = np.zeros(0)
        self.density = np.zeros(0)
        # heat ledger (J; 2D J/m), cumulative since time 0: emitted + released - radiated
        #   = on particles + to grid + lost (to an air that takes no feedback)
        self.heat_emitted = 0.0
        self.heat_released = 0.0
        self.heat_radiated = 0.0
        self.heat_to_fuel = 0.0  # the part of the released heat that preheated the emitted gas (heat_emitted)
        self.heat_to_grid = 0.0
        self.heat_lost = 0.0
        self.momentum_to_grid = np.zeros(3)
        self._stats = self._fresh_stats()

    # ------------------------------------------------------------------------------------------------ from a scene
    @classmethod
    def from_scene(cls, scene, air=None, **_neighbours) -> "FlameSolver":
        """The flame of a resolved scene (``scene.flame.model == 'sph'``), coupled to ``air``."""
        f = scene.flame
        sources = tuple(FuelSource(shape=s.shape, center=tuple(s.center), size=tuple(s.size), radius=s.radius,
                                   height=s.height, heat_release_rate=s.heat_release_rate, emission=s.emission)
                        for s in f.sources)
        return cls(dimension=scene.dimension, sources=sources, seed=scene.seed, air=air,
                   ambient_temperature=scene.domain.ambient_temperature,
                   particle_spacing=f.particle_spacing, smoothing_ratio=f.smoothing_ratio,
                   gas_density=f.gas_density, thermal_expansion=f.thermal_expansion, sound_speed=f.sound_speed,
                   viscosity=f.viscosity, artificial_viscosity=f.artificial_viscosity,
                   thermal_diffusivity=f.thermal_diffusivity, specific_heat=f.specific_heat,
                   heat_of_combustion=f.heat_of_combustion, stoichiometric_ratio=f.stoichiometric_ratio,
                   ignition_temperature=f.ignition_temperature, emission_temperature=f.emission_temperature,
                   pre_exponential=f.pre_exponential, mixing_time_factor=f.mixing_time_factor,
                   activation_temperature=f.activation_temperature,
                   radiative_fraction=f.radiative_fraction, buoyancy=f.buoyancy, drag_time=f.drag_time,
                   heat_exchange_time=f.heat_exchange_time, burnt_fraction=f.burnt_fraction,
                   removal_excess_temperature=f.removal_excess_temperature, max_age=f.max_age,
                   max_substeps=f.max_substeps, heat_transfer=f.heat_transfer,
                   scene_time_offset=-float(getattr(scene, "preroll_time", 0.0)), reaction=f.reaction,
                   dispersion=f.dispersion, mixing_length=f.mixing_length)

    # ------------------------------------------------------------------------------------------------- properties
    def rest_density(self, temperature):
        """Rest density (kg/m^3) of the gas at ``temperature`` K: rho_gas T_amb / T (ideal gas, one pressure)."""
        if not self.thermal_expansion:
            return self.gas_density if np.isscalar(temperature) else np.full_like(temperature, self.gas_density)
        return self.gas_density * self.ambient_temperature / np.maximum(temperature, 1.0)

    @property
    def count(self) -> int:
        return int(self.positions.shape[0])

    def heat_on_particles(self) -> float:
        """Sensible heat sum m c_p (T - T_amb) of the particles (J; 2D J/m); 0 with ``heat_transfer: direct``,
        where their temperature is the air's and the grid holds the heat."""
        if self._direct:
            return 0.0
        return float(np.sum(self.mass * self.specific_heat * (self.temperature - self.ambient_temperature)))

    def heat_balance(self) -> float:
        """emitted + released - radiated - to fuel - on particles - to grid - lost (J): zero to round-off."""
        return (self.heat_emitted + self.heat_released - self.heat_radiated - self.heat_to_fuel
                - self.heat_on_particles()
                - self.heat_to_grid - self.heat_lost)

    def reaction_rates(self) -> np.ndarray:
        """Burning rate k (1/s) of each particle now: k_chem / (1 + k_chem tau_mix) once lit (reached T_ign)."""
        t = np.maximum(self.temperature, 1.0)
        k = self.pre_exponential * libm.exp(-self.activation_temperature / t)
        k = k / (1.0 + k * self.mixing_time)
        lit = (self.temperature >= self.ignition_temperature) | (self.fuel < self.initial_fuel)
        return np.where(lit & (self.fuel > 0.0), k, 0.0)

    def heat_release_rates(self) -> np.ndarray:
        """Heat each particle releases now (W; 2D W/m): m dH_c k Y (radiated part included)."""
        return self.mass * self.heat_of_combustion * self.reaction_rates() * self.fuel

    def _now_factors(self) -> list[float]:
        """Per source: 1, or a keyed source's heat release rate now (W; its rates are per W)."""
        return [float(value_at(s.heat_release_rate, self.time + self.scene_time_offset))
                if is_curve(s.heat_release_rate) else 1.0 for s in self.sources]

    def emission_rates(self) -> list[float]:
        """Particles per second emitted by each source (a keyed source: at its heat release rate now)."""
        return [rate * factor for rate, factor in zip(self._rates, self._now_factors())]

    def emission_speeds(self) -> list[float]:
        """Emission speed (m/s) along the surface normal of each source (keyed: now)."""
        return [speed * factor for speed, factor in zip(self._speeds, self._now_factors())]

    # --------------------------------------------------------------------------------------------------- stepping
    def stable_dt(self) -> float:
        """The longest stable substep (s): acoustic CFL, viscous, diffusive, force and reaction bounds."""
        h = self.smoothing_length
        vmax = math.sqrt(max_speed_squared(np.ascontiguousarray(self.velocities)))
        bounds = [0.3 * h / (self.sound_speed * (1.0 + 0.6 * self.artificial_viscosity) + vmax)]
        if self.viscosity > 0.0:
            bounds.append(0.125 * h * h / self.viscosity)
        if self.thermal_diffusivity > 0.0:
            bounds.append(0.125 * h * h / self.thermal_diffusivity)
        if self._max_acceleration > 0.0:
            bounds.append(0.25 * math.sqrt(h / self._max_acceleration))
        if self.pre_exponential > 0.0:
            bounds.append(0.25 / self.pre_exponential)
        return min(bounds)

    def max_dt(self) -> float:
        """Longest step (s) the caller should take: at most ``max_substeps`` stable substeps, and no longer than
        the fastest particle takes to cross one cell of the air grid (it exchanges heat and momentum with the
        grid every substep, so within that the flame's own substeps, not the air's, resolve it)."""
        bound = self.max_substeps * self.stable_dt()
        if self.feedback and self.count:
            dx = self.air.dx
            vmax = math.sqrt(max_speed_squared(np.ascontiguousarray(self.velocities)))
            if vmax > 0.0:
                bound = min(bound, float(dx) / vmax)
        return bound

    def step(self, dt: float) -> None:
        """Advance by ``dt`` (s), in as many substeps of at most :meth:`stable_dt` as needed."""
        if not dt > 0.0:
            return
        start = self.time
        end = start + dt
        t = start
        while True:
            h = self.stable_dt()
            if t + h >= end - 1e-9 * dt:
                self._substep(t, end)
                break
            self._substep(t, t + h)
            t += h
        self.time = end

    def _set_mixing_time(self, time_s: float) -> None:
        """A keyed fire's tau_mix = C sqrt(D*(Q)/g) at its total heat release rate at solver time ``time_s``."""
        total = sum(max(float(value_at(s.heat_release_rate, time_s + self.scene_time_offset)), 0.0)
                    for s in self.sources)
        diameter = characteristic_diameter(total, self.dimension, self.ambient_temperature) if total > 0.0 else 0.0
        self.mixing_time = self.mixing_time_factor * math.sqrt(diameter / GRAVITY)

    def _substep(self, t0: float, t1: float) -> None:
        dt = t1 - t0
        self._stats["substeps"] += 1
        self.substep_index += 1
        if self._keyed:
            self._set_mixing_time(0.5 * (t0 + t1))
        if self.count:
            self._advance(dt)
        self._emit(t0, t1)

    def _advance(self, dt: float) -> None:
        d = self.dimension
        h = self.smoothing_length
        grid = build_cell_grid(positions=self.positions, radius=SUPPORT * h, dimension=d, reach=SEARCH_REACH)
        self._sort(grid.order)
        n = self.count
        if self.air is not None:
            air_velocity, air_temperature = coupling.sample_air(air=self.air, positions=self.positions)
        else:
            air_velocity = np.zeros((n, 3))
            air_temperature = np.full(n, self.ambient_temperature)

        if self._direct:  # the parcel is the air it is in: its temperature is the grid's (docs/flame.md)
            self.temperature[:] = air_temperature
        self.density, neighbours = sph_density(positions=self.positions, mass=self.mass, grid=grid, h=h,
                                               dimension=d, width=self._table_width, table=self._table)
        self._table_width = neighbours.table.shape[1]
        if self._table is None or self._table.shape[1] != self._table_width or self._table.shape[0] < n:
            # keep the table's memory for the next substeps, with room for some more particles
            self._table = np.empty((n + n // 4 + 64, self._table_width), dtype=np.int32)
        pressure = pressure_from_density(density=self.density, rest_density=self.rest_density(self.temperature),
                                         sound_speed=self.sound_speed)
        acceleration, heating = sph_forces(
            positions=self.positions, velocities=self.velocities, mass=self.mass, density=self.density,
            pressure=pressure, temperature=self.temperature, neighbours=neighbours, h=h, dimension=d,
            viscosity=self.viscosity, artificial_viscosity=self.artificial_viscosity, sound_speed=self.sound_speed,
            diffusivity=self.thermal_diffusivity)
        # buoyancy a_y += b g (T - T_air) / T, then v += dt a, T += dt dT/dt
        self._max_acceleration = math.sqrt(kick(acceleration, heating, self.temperature, air_temperature,
                                                self.velocities, self.buoyancy * GRAVITY, dt))

        burnt = np.empty(n)
        react(self.temperature, self.fuel, dt, self.pre_exponential, self.activation_temperature,
              self.ignition_temperature, self.heating_per_fuel, self.reference_rate, self.flame, burnt,
              self.mixing_time, self.initial_fuel)
        if self._oxygen_limited:
            self._limit_by_oxygen(burnt, dt)
        burnt_mass = float(np.sum(self.mass * burnt))
        released = burnt_mass * self.heat_of_combustion
        self.heat_released += released
        self.heat_radiated += self.radiative_fraction * released
        if not self._direct:
            self.heat_to_fuel += burnt_mass * self.preheat_per_fuel

        impulse, heat = coupling.exchange(
            air=self.air, positions=self.positions, velocities=self.velocities, mass=self.mass,
            temperature=self.temperature, air_velocity=air_velocity, air_temperature=air_temperature, dt=dt,
            drag_time=self.drag_time, heat_time=0.0 if self._direct else self.heat_exchange_time,
            specific_heat=self.specific_heat, dimension=d, feedback=self.feedback)
        if self._direct:  # the convective part of what burnt, into the cells where it burnt
            heat = self.mass * burnt * ((1.0 - self.radiative_fraction) * self.heat_of_combustion)
            if self.feedback:
                coupling.deposit_heat(air=self.air, positions=self.positions, energy=heat, dimension=d)
        exchanged = float(heat.sum())
        if self.feedback:
            self.heat_to_grid += exchanged
            self._stats["heat_to_air_J"] += exchanged
            self.momentum_to_grid -= impulse.sum(axis=0)
        else:
            self.heat_lost += exchanged
        self._stats["heat_exchanged"] += exchanged

        if self.dispersion:  # the unresolved eddies mix the fuel as they mix the air's heat (docs/flame.md)
            self._disperse(dt)
        # x += dt v (reflected at the floor), age += dt
        drift(self.positions, self.velocities, self.age, dt, 0.0 if self.floor is None else float(self.floor),
              self.floor is not None)
        self._remove(air_temperature)

    def _disperse(self, dt: float) -> None:
        """The random walk of the air's unresolved eddies (kernels/flame_step.disperse) with its heat
        diffusivity kappa + nu_t / Pr_t."""
        air = self.air
        if self._diffusivity is None or self._diffusivity.shape != air.temperature.shape:
            self._diffusivity = np.empty(air.temperature.shape)
        air.heat_diffusivity(self._diffusivity)
        o = air.origin
        disperse(self.positions, self.ids, self._diffusivity, self.seed ^ DISPERSION_STREAM, self.substep_index,
                 dt, float(o[0]), float(o[1]), float(o[2]), float(air.dx), self.dimension)

    def _limit_by_oxygen(self, burnt, dt: float) -> None:
        """Cap ``burnt`` (in place) by the oxygen of the air's cells (kernels/flame_reaction.limit_by_oxygen),
        which loses it: over dt a cell gives at most 1 - exp(-dt / tau_mix) of its oxygen."""
        air = self.air
        if self._oxygen_work is None or self._oxygen_work.shape != air.temperature.shape:
            self._oxygen_work = np.empty(air.temperature.shape)
        share = -math.expm1(-dt / self.mixing_time) if self.mixing_time > 0.0 else 1.0
        o = air.origin
        self._stats["oxygen_limited_share"] = 1.0 - limit_by_oxygen(
            self.positions, self.mass, burnt, self.fuel, self.temperature, self.flame, self.heating_per_fuel,
            air.burnt_air, air.temperature, float(o[0]), float(o[1]), float(o[2]), float(air.dx),
            float(air.air_density) * float(air.dx) ** self.dimension, self.ambient_temperature,
            air.density_model == "low_mach", self.oxygen_per_fuel, AIR_OXYGEN_MASS_FRACTION, share,
            self._oxygen_work)

    def _sort(self, order) -> None:
        """Permute every particle array into ``order`` (new arrays: the old ones may be shared by callers)."""
        n = order.shape[0]
        out = {name: np.empty_like(getattr(self, name), shape=(n,) + getattr(self, name).shape[1:])
               for name in PARTICLE_ARRAYS}
        arrays = [np.ascontiguousarray(getattr(self, name)) for name in PARTICLE_ARRAYS]
        with threads_for(n, PARALLEL_MIN):
            permute_particles(order, *arrays, *(out[name] for name in PARTICLE_ARRAYS))
        for name in PARTICLE_ARRAYS:
            setattr(self, name, out[name])

    def _remove(self, air_temperature) -> None:
        # burnt and cooled, too old, or (with a feedback grid) outside the grid
        if self.feedback:
            lower, upper = coupling.air_bounds(self.air)
            axes = self.dimension
        else:
            lower = upper = np.zeros(3)
            axes = 0
        gone = np.empty(self.count, dtype=np.bool_)
        if not removal_mask(self.fuel, self.temperature, air_temperature, self.age, self.positions,
                            self.burnt_fraction * self.initial_fuel, self.removal_excess_temperature, self.max_age,
                            np.ascontiguousarray(lower, dtype=np.float64),
                            np.ascontiguousarray(upper, dtype=np.float64), axes, gone):
            return
        energy = self.mass[gone] * self.specific_heat * (self.temperature[gone] - self.ambient_temperature)
        if self._direct:  # the particles hold no heat of their own
            energy = np.zeros_like(energy)
        if self.feedback:
            coupling.deposit_heat(air=self.air, positions=self.positions[gone], energy=energy,
                                  dimension=self.dimension)
            self.heat_to_grid += float(energy.sum())
            self._stats["heat_to_air_J"] += float(energy.sum())
        else:
            self.heat_lost += float(energy.sum())
        keep = ~gone
        for name in PARTICLE_ARRAYS:
            setattr(self, name, getattr(self, name)[keep])
        self._stats["removed"] += int(gone.sum())

    # ----------------------------------------------------------------------------------------- outputs and state
    def points(self) -> dict:
        """The particles for a point cache: ``P`` (N, 3) m, ``ids`` uint64, ``velocities`` (N, 3) m/s,
        ``widths`` (diameter of the particle's volume, m), ``temperature`` K, ``fuel`` (mass fraction),
        ``flame`` (0..1), ``age`` s, ``density`` kg/m^3 (2D kg/m^2)."""
        volume = self.mass / np.maximum(self.density, 1e-12)
        return {"P": self.positions.copy(), "ids": self.ids.copy(), "velocities": self.velocities.copy(),
                "widths": libm.power(volume, 1.0 / self.dimension), "temperature": self.temperature.copy(),
                "fuel": self.fuel.copy(), "flame": self.flame.copy(), "age": self.age.copy(),
                "density": self.density.copy()}

    def output_fields(self, names) -> dict:
        """Cell-centred ``flame`` (0..1) and ``fuel`` (mass fraction) on the air grid, for those of ``names``
        asked; empty without a feedback grid."""
        wanted = [n for n in names if n in ("flame", "fuel")]
        if not wanted or not self.feedback:
            return {}
        volume = self.mass / np.maximum(self.density, 1e-12)
        fields = coupling.splat_fields(air=self.air, positions=self.positions, volume=volume, flame=self.flame,
                                       fuel=self.fuel, smoothing_length=self.smoothing_length,
                                       dimension=self.dimension,
                                       flame_scale=visible_flame_scale(self.reaction, self.stoichiometric_ratio))
        return {n: fields[n] for n in wanted}

    def state(self) -> dict:
        state = {name: getattr(self, name).copy() for name in PARTICLE_ARRAYS}
        state.update(time=self.time, next_id=self.next_id, max_acceleration=self._max_acceleration,
                     heat_emitted=self.heat_emitted, heat_released=self.heat_released,
                     heat_radiated=self.heat_radiated, heat_to_fuel=self.heat_to_fuel, heat_to_grid=self.heat_to_grid,
                     heat_lost=self.heat_lost, substep_index=self.substep_index,
                     momentum_to_grid=self.momentum_to_grid.copy())
        return state

    def load_state(self, state: dict) -> None:
        for name in PARTICLE_ARRAYS:
            dtype = np.uint64 if name == "ids" else np.float64
            setattr(self, name, np.array(state[name], dtype=dtype))
        self.time = float(state["time"])
        self.next_id = int(state["next_id"])
        self._max_acceleration = float(state["max_acceleration"])
        for name in ("heat_emitted", "heat_released", "heat_radiated", "heat_to_fuel", "heat_to_grid", "heat_lost"):
            setattr(self, name, float(state.get(name, 0.0)))
        self.momentum_to_grid = np.array(state["momentum_to_grid"], dtype=np.float64)
        self.substep_index = int(state.get("substep_index", 0))
        self._blocks = {}

    @staticmethod
    def _fresh_stats() -> dict:
        return {"substeps": 0, "emitted": 0, "removed": 0, "heat_exchanged": 0.0, "heat_to_air_J": 0.0}

    def stats(self) -> dict:
        """Diagnostics since the last call: substeps, particles emitted/removed, heat exchanged (J), heat the air
        grid received (``heat_to_air_J``: the exchange and removed particles' heat, J; 2D J/m), and the
        current particle count, hottest temperature (K), fastest speed (m/s), burning particles."""
        out = {k: float(v) for k, v in self._stats.items()}
        out["particles"] = float(self.count)
        out["max_temperature"] = float(self.temperature.max()) if self.count else self.ambient_temperature
        out["max_speed"] = float(np.sqrt(np.max(np.sum(self.velocities ** 2, axis=1)))) if self.count else 0.0
        out["burning"] = float(np.count_nonzero(self.flame > 0.0))
        self._stats = self._fresh_stats()
        return out
