"""The air: a MAC-grid solver for hot air and smoke, Boussinesq or low Mach (issues 3, 16; docs/air.md).

``density_model``: ``boussinesq`` (incompressible, the density rho_amb everywhere but in the buoyancy) or
``low_mach`` (constant background pressure, ``rho = rho_amb T_amb / T``: heat expands the gas, ``div u = D``, and
is taken at the local density; FDS's formulation, McGrattan et al., FDS Technical Reference Guide, vol. 1).

One step (``AirSolver.step(dt)``), every field on the grid of ``ember_bake.kernels.staggered``:

1. advect temperature, smoke and velocity with the old velocity (a registered scheme, ``advection``);
2. release the heat sources: a source of heat release rate Q (W; W per metre of depth in 2D) raises its
   cells by ``dT = Q dt w_c / (rho c_p V_cell)`` (``w_c`` its share of the source, ``V_cell = dx^3``, in 2D
   ``dx^2 * 1 m``), capped at the source temperature: the air receives exactly ``Q dt`` J unless the cap cuts
   it (the cut is reported as ``heat_capped_J``); low Mach: ``T <- T exp(Q dt w_c / (rho_amb c_p T_amb V_cell))``,
   the same energy at the cell's density;
3. cool toward ambient, ``T <- T_amb + (T - T_amb) exp(-cooling_rate dt)``; implicit thermal diffusion
   (``kappa + nu_t / Pr_t``) and smoke diffusion (``nu_t / Sc_t``); low Mach: the expansion ``ln(T / T_before)``
   of steps 2-3 (and of heat added since the last step) is summed per cell, and smoke diluted by it;
4. forces: buoyancy ``dv/dt = alpha g (T - T_amb) / T_amb - smoke_weight g S / rho_air`` (Boussinesq,
   ``alpha = 1`` for an ideal gas; low Mach: the face density's harmonic-mean temperature, and the baroclinic
   term ``p grad(1/rho)`` of the last pressure), vorticity confinement ``epsilon dx (N x omega)``; implicit
   viscosity ``div((nu + nu_t) grad u)``;
5. boundary conditions (walls, inflow, obstacles), a speed clamp, then the pressure projection (MGPCG) to
   ``pressure_tolerance``: ``div u = 0`` (Boussinesq) or ``div u = D = expansion / dt`` (low Mach).

The eddy viscosity ``nu_t`` of a closure (``turbulence_model`` smagorinsky, deardorff or plume,
``ember_bake.kernels.turbulence``) is computed per cell from the flow at the start of each step; with
``constant`` it is absent and ``viscosity``/``thermal_diffusivity`` are the whole coefficients.

Heat from elsewhere enters through :meth:`AirSolver.add_heat` with energies in J per cell (the SPH flame's does
under low Mach; under Boussinesq ``solvers/coupling.py`` scatters it straight into the temperature, the same
law).
"""
from __future__ import annotations

import logging
import math

import numpy as np

from ember_bake.constants import AIR_HEAT_CAPACITY, GRAVITY, ideal_gas_air_density
from ember_bake.errors import SceneError, SimulationError
from ember_bake.kernels import air_boundaries, air_forces, air_heat, reductions, turbulence
from ember_bake.kernels.advect import ADVECTION_SCHEMES, advect_cells, conservative_cells
from ember_bake.kernels.multigrid import build_hierarchy
from ember_bake.kernels.pressure import gradient_corrected
from ember_bake.kernels.source_flicker import flicker_fractions
from ember_bake.kernels.staggered import (
    CELL,
    INFLOW,
    U_FACE,
    V_FACE,
    W_FACE,
    face_shapes,
)
from ember_bake.scene.curves import is_curve
from ember_bake.solvers.air_reports import AirReports
from ember_bake.solvers.air_setup import (
    SIDES,
    check_inflow_balance,
    compile_source,
    filter_ghosts,
    non_negative,
    positive,
    scene_arguments,
    side_kinds,
    solid_cells,
    source_expansion_speed,
    vec3,
)
from ember_bake.solvers.air_transport import AirTransport

log = logging.getLogger("ember_bake.air")

MIN_TEMPERATURE = 1.0  # K: the floor of the temperature clamp
# K above ambient where the `flame` output of the prescribed sources starts. A real fire's time-mean centreline
# is about 500 K above ambient at its mean flame height (Heskestad); the grid's near field is cooler, and 300 K
# puts the flame's tip of configs/campfire3d.yaml (production) at 0.6 m, Heskestad's mean flame height for 50 kW
# over 0.5 m (0.61 m); 500 K would end it at 0.25 m, 10 cm above the pile (docs/cache-format.md, `flame`).
FLAME_TEMPERATURE_RISE = 300.0


DENSITY_MODELS = ("boussinesq", "low_mach")
SCALAR_ADVECTION = ("conservative", "lagrangian")
"""How temperature and smoke are advected: in flux form (``advect.conservative_cells``: heat and smoke kept),
or by the velocity's own ``advection`` scheme (semi-Lagrangian or MacCormack: not conservative; the default of
a directly constructed solver, and of every scene before 2026-12-24)."""


class AirSolverError(SimulationError):
    """The air simulation produced non-finite values (the step is rejected; nothing is written)."""


def _view(buffer, shape):
    n = int(np.prod(shape))
    return buffer[:n].reshape(shape)


class AirSolver(AirTransport, AirReports):
    """Hot air on a MAC grid (SI units). Public arrays: ``u, v, w`` (m/s, faces), ``temperature`` (K, cells),
    ``smoke`` (kg/m^3, cells, or None), ``origin`` (m), ``dx`` (m), ``cells`` (nx, ny, nz), ``time`` (s).

    Keyword arguments (all SI):

    cells, dx, origin
        The grid: cells (nx, ny, nz) (nz = 1 is 2D), cube edge (m), lower corner (m).
    ambient_temperature
        K; the initial and far-field temperature and the Boussinesq reference.
    advection
        A name in ``ember_bake.kernels.advect.ADVECTION_SCHEMES`` (``semi_lagrangian``, ``maccormack``).
    boundaries
        ``{side: kind}`` for sides x_min..z_max, kinds wall/slip/open/inflow (z sides are ignored in 2D).
        Default: a ground wall at y_min, open elsewhere.
    wind
        m/s (3 values): the velocity of ``inflow`` sides.
    wall_velocity
        ``{side: (vx, vy, vz)}`` m/s: tangential velocity of a moving ``wall`` (a lid), seen by viscosity.
    pressure_tolerance, pressure_max_iterations
        Projection stops when max |residual| <= tolerance * max |initial divergence| (relative, max-norm).
    cfl
        Cells an air parcel may cross per step; :meth:`max_dt` uses it.
    buoyancy
        Boussinesq alpha (1 = ideal gas). ``gravity`` m/s^2.
    smoke, smoke_weight, smoke_yield
        Carry a smoke density (kg/m^3 of soot); its weight counts ``smoke_weight`` times in buoyancy; a
        source emits ``smoke_yield`` kg per J released (1e-9 kg/J ~ 15 g soot per kg of wood).
    burnt_air
        Carry the burnt fraction of the air (0..1: the share of its oxygen a non-premixed flame has used,
        ``flame.reaction: oxygen_limited``, docs/flame.md); it is advected and mixes as heat does.
    viscosity, thermal_diffusivity
        m^2/s, implicit (stable at any value): the molecular part, or with ``turbulence_model='constant'`` the
        whole (a hand-set eddy value); 0 skips them there.
    turbulence_model, turbulence_coefficient, turbulent_prandtl, turbulent_schmidt
        The eddy viscosity: ``constant`` (none; the default here, so direct constructions keep their
        numbers; scenes default to ``deardorff``), the LES closures ``smagorinsky`` or ``deardorff``, or the
        plume's own eddies ``plume`` (``turbulence.plume_viscosity``); its constant (None:
        ``turbulence.COEFFICIENTS``); Pr_t (None: ``turbulence.PRANDTL_NUMBERS``) and Sc_t (FDS: 0.5): heat
        diffuses with ``kappa + nu_t / Pr_t``, smoke with ``nu_t / Sc_t``, momentum with ``nu + nu_t``.
    cooling_rate
        1/s, relaxation of the temperature toward ambient.
    vorticity_confinement
        Dimensionless epsilon of Fedkiw et al. (2001); 0 is off.
    obstacles
        Items with ``shape`` (box/sphere/cylinder), ``center``, ``size``/``radius``/``height`` (m): cells at
        least half inside are solid.
    sources
        Items with ``shape``, ``center``, ``size``/``radius``/``height``, ``heat_release_rate`` (W; W/m in
        2D), ``temperature`` (cap, K): prescribed heat sources.
    radiative_fraction
        chi_r: the share of the sources' heat release rate radiated away (counted as ``heat_radiated_J``); the
        air receives (1 - chi_r) Q, the convective heat release rate fire plumes are correlated with.
    max_speed, max_temperature
        Clamps (m/s, K) that keep extreme scenes finite; clamping is counted in :meth:`stats` and logged.
    air_density, heat_capacity
        kg/m^3 (default: ideal gas at 1 atm and the ambient temperature), J/(kg K).
    density_model
        ``boussinesq`` (default) or ``low_mach`` (see the module docstring and docs/air.md).
    seed
        Integer seed of the sources' ``flicker`` noise (the scene's ``scene.seed``).
    heat_reference_temperature
        K at which the ``heat`` output reaches 1 (default: the hottest source, else ambient + 1000 K).
    flame_temperature
        K from which hot gas counts in the ``flame`` output (0 there, 1 at ``heat_reference_temperature``);
        default ambient + :data:`FLAME_TEMPERATURE_RISE`.
    """

    def __init__(self, *, cells, dx, origin=(0.0, 0.0, 0.0), ambient_temperature=300.0,
                 advection="maccormack", boundaries=None, wind=(0.0, 0.0, 0.0), wall_velocity=None,
                 pressure_tolerance=1e-4, pressure_max_iterations=200, cfl=1.0, buoyancy=1.0,
                 gravity=GRAVITY, smoke=False, smoke_weight=1.0, smoke_yield=1e-9, viscosity=0.0,
                 thermal_diffusivity=0.0, cooling_rate=0.0, vorticity_confinement=0.0, obstacles=(),
                 sources=(), max_speed=100.0, max_temperature=4000.0, air_density=None,
                 heat_capacity=AIR_HEAT_CAPACITY, heat_reference_temperature=None, flame_temperature=None,
                 multigrid_smoothing=None, second_order_pressure=True, density_model="boussinesq", seed=0,
                 turbulence_model="constant", turbulence_coefficient=None, turbulent_prandtl=None,
                 turbulent_schmidt=turbulence.SCHMIDT, radiative_fraction=0.0, scene_time_offset=0.0,
                 scalar_advection="lagrangian", burnt_air=False):
        try:
            cells = tuple(int(c) for c in cells)
        except (TypeError, ValueError):
            raise SceneError(f"air: cells must be 3 integers, got {cells!r}") from None
        if len(cells) != 3 or min(cells) < 1:
            raise SceneError(f"air: cells must be 3 positive integers, got {cells!r}")
        if min(cells[0], cells[1]) < 2:
            raise SceneError(f"air: a grid needs at least 2 cells along x and y, got {cells}")
        self.cells = cells
        self.seed = int(seed)  # the sources' flicker noise (kernels/source_flicker.py)
        self.dimension = 2 if cells[2] == 1 else 3
        self.dx = float(dx)
        if not (self.dx > 0.0 and math.isfinite(self.dx)):
            raise SceneError(f"air: dx must be a positive length in m, got {dx!r}")
        self.origin = vec3(origin, "origin")
        self.ambient_temperature = positive(ambient_temperature, "ambient_temperature", "K")
        if advection not in ADVECTION_SCHEMES:
            raise SceneError(f"air.advection: {advection!r} is not a scheme; known: {', '.join(ADVECTION_SCHEMES)}")
        self.advection = advection
        if scalar_advection not in SCALAR_ADVECTION:
            raise SceneError(f"air.scalar_advection: {scalar_advection!r} is not one of {', '.join(SCALAR_ADVECTION)}")
        self.scalar_advection = scalar_advection
        if density_model not in DENSITY_MODELS:
            raise SceneError(f"air.density_model: {density_model!r} is not one of {', '.join(DENSITY_MODELS)}")
        self.density_model = density_model
        self.low_mach = density_model == "low_mach"
        self.boundaries, self.sides = side_kinds(boundaries, self.dimension)
        # scene time (s) = this solver's clock + scene_time_offset (minus the pre-roll): where keyed values are read
        self.scene_time_offset = float(scene_time_offset)
        self._wind_curve = wind if is_curve(wind) else None
        self.wind = vec3(self._wind_curve.at(self.scene_time_offset) if self._wind_curve else wind, "wind")
        self.wall_velocity = np.zeros((6, 3))
        for side, value in (wall_velocity or {}).items():
            if side not in SIDES:
                raise SceneError(f"air.wall_velocity: unknown side {side!r}; sides: {', '.join(SIDES)}")
            self.wall_velocity[SIDES.index(side)] = vec3(value, f"wall_velocity.{side}")
        self.pressure_tolerance = positive(pressure_tolerance, "pressure_tolerance", "")
        self.pressure_max_iterations = int(pressure_max_iterations)
        if self.pressure_max_iterations < 1:
            raise SceneError("air.pressure_max_iterations must be at least 1")
        self.cfl = positive(cfl, "cfl", "")
        self.buoyancy = float(buoyancy)
        self.gravity = float(gravity)
        self.smoke_weight = float(smoke_weight)
        self.smoke_yield = non_negative(smoke_yield, "smoke_yield", "kg/J")
        self.viscosity = non_negative(viscosity, "viscosity", "m^2/s")
        self.thermal_diffusivity = non_negative(thermal_diffusivity, "thermal_diffusivity", "m^2/s")
        self.cooling_rate = non_negative(cooling_rate, "cooling_rate", "1/s")
        self._set_turbulence(turbulence_model, turbulence_coefficient, turbulent_prandtl, turbulent_schmidt)
        self.vorticity_confinement = non_negative(vorticity_confinement, "vorticity_confinement", "")
        self.max_speed = positive(max_speed, "max_speed", "m/s")
        self.max_temperature = positive(max_temperature, "max_temperature", "K")
        self.air_density = (ideal_gas_air_density(self.ambient_temperature) if air_density is None
                            else positive(air_density, "air_density", "kg/m^3"))
        self.heat_capacity = positive(heat_capacity, "heat_capacity", "J/(kg K)")
        # Jacobi sweeps before and after each coarse correction: 3 in 3D (fewer CG iterations, 25 % less
        # projection time at 128^3, docs/air.md Performance), 2 in 2D (measured there first)
        self.multigrid_smoothing = int(multigrid_smoothing if multigrid_smoothing is not None
                                       else (3 if self.dimension == 3 else 2))
        self.second_order_pressure = bool(second_order_pressure)
        self.cell_volume = self.dx ** 3 if self.dimension == 3 else self.dx ** 2  # 2D: per metre of depth
        self.kelvin_per_joule = 1.0 / (self.air_density * self.heat_capacity * self.cell_volume)
        # low Mach: heat raises ln T, not T, linearly (air_heat._heated); 0 selects the Boussinesq law
        self._heat_reference_temperature = self.ambient_temperature if self.low_mach else 0.0

        nx, ny, nz = cells
        u_shape, v_shape, w_shape = face_shapes(cells)
        if self.dimension == 2:
            w_shape = (nx, ny, 2)
        self.u = np.zeros(u_shape)
        self.v = np.zeros(v_shape)
        self.w = np.zeros(w_shape)
        self.temperature = np.full(cells, self.ambient_temperature)
        self.smoke = np.zeros(cells) if smoke else None
        # the mass fraction of the air whose oxygen a non-premixed flame has used (0 fresh, 1 none left)
        self.burnt_air = np.zeros(cells) if burnt_air else None
        self._potential = np.zeros(cells)  # x = p dt / (rho dx), m/s: the projection's unknown
        self._potential_dt = 0.0
        # low Mach: ln(T / T_before) of the non-advective heating since the last projection (dimensionless), and
        # the whole pressure impulse (p/rho) dt / dx of the last step (m/s: its half removed before advection
        # plus the projection's, see _project) for the baroclinic term
        self._expansion = np.zeros(cells) if self.low_mach else None
        self._impulse = np.zeros(cells) if self.low_mach else None
        size = max(int(np.prod(s)) for s in (u_shape, v_shape, w_shape, cells))
        self._scratch = [np.zeros(size) for _ in range(5)]

        self.obstacles = tuple(obstacles)
        self.solid = solid_cells(self.obstacles, cells, self.origin, self.dx)
        # the share of a source's heat release radiated away: it leaves the domain and never heats the air
        self.radiative_fraction = float(radiative_fraction)
        if not 0.0 <= self.radiative_fraction < 1.0:
            raise SceneError(f"flame.radiative_fraction must be in [0, 1), got {radiative_fraction!r}")
        self.sources = []
        for index, item in enumerate(sources):
            self.sources.append(compile_source(index, item, cells=cells, origin=self.origin, dx=self.dx,
                                               solid=self.solid, dimension=self.dimension,
                                               max_temperature=self.max_temperature,
                                               radiative_fraction=self.radiative_fraction, seed=self.seed))
        caps = [s["temperature"] for s in self.sources]
        self.heat_reference_temperature = float(
            heat_reference_temperature if heat_reference_temperature is not None
            else (max(caps) if caps else self.ambient_temperature + 1000.0))
        if self.heat_reference_temperature <= self.ambient_temperature:
            raise SceneError("air: heat_reference_temperature must be above the ambient temperature")
        self.flame_temperature = (self.ambient_temperature + FLAME_TEMPERATURE_RISE if flame_temperature is None
                                  else positive(flame_temperature, "flame_temperature", "K"))
        check_inflow_balance(self.sides, cells, self._wind_curve.values if self._wind_curve else (self.wind,),
                             self.dimension)
        self._expansion_speed = (source_expansion_speed(
            self.sources, cell_volume=self.cell_volume, dx=self.dx, dimension=self.dimension,
            air_density=self.air_density, heat_capacity=self.heat_capacity,
            ambient_temperature=self.ambient_temperature, max_speed=self.max_speed) if self.low_mach else 0.0)

        self._hierarchy = build_hierarchy(solid=self.solid, sides=self.sides, dtype=np.float32)
        if self.low_mach and self._hierarchy.singular:
            log.warning("air.density_model low_mach in a domain with no open side: the gas cannot expand, so each "
                        "step removes the mean expansion (a uniform compression, FDS's dp0/dt term) but holds the "
                        "background pressure; heat is not conserved there (docs/air.md)")
        self._face_active = None
        if self.viscosity > 0.0 or self.les:
            shapes = (u_shape, v_shape, w_shape)
            self._face_active = [air_boundaries.face_active_mask(solid=self.solid, axis=a, sides=self.sides,
                                                          shape=shapes[a]) for a in range(self.dimension)]
        self._fluid = (1 - self.solid).astype(np.uint8) if (self.thermal_diffusivity > 0.0 or self.les) else None
        # nu_t (m^2/s, cells), recomputed at the start of every step; None without an LES closure
        self.eddy_viscosity = np.zeros(cells) if self.les else None
        # the diffusion's link factors along x, y, z (float32, any field's size), with an LES closure only
        self._link_work = [np.zeros(size, np.float32) for _ in range(3)] if self.les else []
        self._filter_ghost_kind, self._filter_ghost_velocity = filter_ghosts(self.sides, self.wall_velocity, self.wind)
        self.time = 0.0
        self.step_count = 0
        self._reset_stats()
        self._warned = set()
        self._offered_dt = None  # s: what max_dt() last said, which the next step() is checked against
        self._enforce_all(count=False)

    # ------------------------------------------------------------------------------------------ set-up

    def _set_turbulence(self, model, coefficient, prandtl, schmidt):
        known = ("constant",) + tuple(turbulence.COEFFICIENTS)
        if model not in known:
            raise SceneError(f"air.turbulence.model: {model!r} is not a model; known: {', '.join(known)}")
        self.turbulence_model = model
        self.les = model != "constant"
        if coefficient is not None and not self.les:
            raise SceneError("air.turbulence.coefficient: the constant model has no coefficient")
        self.turbulence_coefficient = (turbulence.COEFFICIENTS[model] if coefficient is None and self.les
                                       else (None if coefficient is None
                                             else non_negative(coefficient, "turbulence.coefficient", "")))
        if prandtl is None:
            prandtl = turbulence.PRANDTL_NUMBERS.get(model, turbulence.PRANDTL)
        self.turbulent_prandtl = positive(prandtl, "turbulence.prandtl", "")
        self.turbulent_schmidt = positive(schmidt, "turbulence.schmidt", "")

    @classmethod
    def from_scene(cls, scene, **_neighbours) -> "AirSolver":
        """The solver a resolved scene asks for (``scene.air.model == 'grid'``); prescribed heat sources are
        ``scene.flame.sources`` when ``scene.flame.model == 'none'``."""
        return cls(**scene_arguments(scene))

    # -------------------------------------------------------------------------------------------- step

    def _cell_work(self, count):
        return [_view(b, self.cells) for b in self._scratch[:count]]

    def _enforce_all(self, count=True):
        clamped = 0
        for axis, component in enumerate((self.u, self.v, self.w)[: self.dimension]):
            clamped += air_boundaries.enforce_face_velocity(component=component, axis=axis, solid=self.solid,
                                                     sides=self.sides, wind=self.wind, max_speed=self.max_speed)
        if count:
            self._acc["speed_clamped"] += clamped
            if clamped:
                self._warn_once("speed", f"air speed clamped to max_speed = {self.max_speed:g} m/s "
                                         f"({clamped} faces at t = {self.time:.4g} s)")

    def _warn_once(self, key, message):
        if key not in self._warned:
            self._warned.add(key)
            log.warning("%s (reported once; see stats())", message)
        else:
            log.debug(message)

    def step(self, dt: float) -> None:
        """Advance the air by ``dt`` seconds (see the module docstring for the order of the parts)."""
        dt = float(dt)
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"AirSolver.step: dt must be a positive finite time in s, got {dt!r}")
        # the limit the stepper was given: a flame coupled into the air between max_dt() and step() speeds the
        # faces up within the same step, which is its part of this step, not a broken limit
        limit = self._offered_dt if self._offered_dt is not None else self.max_dt()
        self._offered_dt = None
        if dt > limit * (1.0 + 1e-9):
            self._acc["cfl_exceeded"] += 1
            self._warn_once("cfl", f"air step dt = {dt:.3g} s exceeds the CFL limit {limit:.3g} s "
                                   f"(x{dt / limit:.3g}); the schemes stay stable but lose accuracy")
        if self._wind_curve is not None:  # a keyed wind: the inflow sides blow at its value mid-step
            self.wind = self._wind_curve.at(self.time + self.scene_time_offset + 0.5 * dt)
            self._filter_ghost_kind, self._filter_ghost_velocity = filter_ghosts(self.sides, self.wall_velocity,
                                                                                 self.wind)
        scheme = ADVECTION_SCHEMES[self.advection]
        s = self._scratch
        u, v, w = self.u, self.v, self.w
        common = dict(u=u, v=v, w=w, origin=self.origin, dx=self.dx, dt=dt)
        clamped = 0
        # 0. the eddy viscosity of the resolved flow at the start of the step
        if self.les:
            self._compute_eddy_viscosity()
        # 1. advection (scalars first, velocity last, all with the old velocity); low Mach carries rho / rho_amb
        # = T_amb / T, the variable the gas mixes linearly in (air_heat.transform_temperature)
        if self.low_mach:
            air_heat.transform_temperature(field=self.temperature, kind=air_heat.DENSITY_RATIO,
                                          t_ambient=self.ambient_temperature)
        if self.scalar_advection == "conservative":  # flux form: the heat and the smoke are kept (advect.py)
            fields = (self.temperature,) + tuple(f for f in (self.smoke, self.burnt_air) if f is not None)
            outs = [_view(s[1], self.cells), _view(s[2], self.cells), _view(s[3], self.cells)][: len(fields)]
            # the air entering through a side is ambient: T_amb (Boussinesq), rho / rho_amb = 1 (low Mach), no
            # smoke, none of it burnt
            inflow = (1.0 if self.low_mach else self.ambient_temperature, 0.0, 0.0)
            self._acc["scalar_substeps"] += conservative_cells(fields=fields, u=u, v=v, w=w, dx=self.dx, dt=dt,
                                                               inflow_values=inflow, outs=outs,
                                                               work=_view(s[0], self.cells))
            for field, out in zip(fields, outs):
                field[...] = out
        elif self.smoke is not None:  # temperature and smoke share their traces: one pass per stage
            fields = (self.temperature, self.smoke)
            outs = [_view(s[1], self.cells), _view(s[2], self.cells)]
            clamped += advect_cells(scheme=self.advection, fields=fields, outs=outs,
                                    scratches=[_view(s[0], self.cells), _view(s[3], self.cells)], **common)
            for field, out in zip(fields, outs):
                field[...] = out
        else:
            out = _view(s[1], self.cells)
            clamped += scheme(field=self.temperature, offset=CELL, out=out, scratch=_view(s[0], self.cells), **common)
            self.temperature[...] = out
        if self.burnt_air is not None and self.scalar_advection != "conservative":
            out = _view(s[1], self.cells)
            clamped += scheme(field=self.burnt_air, offset=CELL, out=out, scratch=_view(s[0], self.cells), **common)
            self.burnt_air[...] = out
        if self.low_mach:
            air_heat.transform_temperature(field=self.temperature, kind=air_heat.DENSITY_RATIO,
                                          t_ambient=self.ambient_temperature)
        components = ((u, U_FACE, s[1]), (v, V_FACE, s[2]), (w, W_FACE, s[3]))[: self.dimension]
        outs = []
        # Second order in time: what is advected is u - (dt/2) grad p^n, the half of the pressure impulse
        # felt along the path before the step; the projection then removes the other half (trapezoid rule).
        # The last projection removed grad(x) = (dt_old/2) grad p^n, so the half-impulse is (dt/dt_old) grad(x).
        half_impulse = dt / self._potential_dt if (self.second_order_pressure and self._potential_dt > 0.0) else 0.0
        for axis, (field, offset, buffer) in enumerate(components):
            source = field
            if half_impulse:
                source = gradient_corrected(hierarchy=self._hierarchy, x=self._potential, axis=axis, field=field,
                                            scale=half_impulse, out=_view(s[4], field.shape))
            out = _view(buffer, field.shape)
            clamped += scheme(field=source, offset=offset, out=out, scratch=_view(s[0], field.shape), **common)
            outs.append(out)
        for (field, _, _), out in zip(components, outs):
            field[...] = out
        self._acc["advection_clamped"] += clamped
        air_boundaries.enforce_cell_values(field=self.temperature, solid=self.solid, sides=self.sides,
                                    solid_value=self.ambient_temperature, inflow_value=self.ambient_temperature)
        for scalar in (self.smoke, self.burnt_air):
            if scalar is not None:
                air_boundaries.enforce_cell_values(field=scalar, solid=self.solid, sides=self.sides,
                                                   solid_value=0.0, inflow_value=0.0)
        # 2. heat sources
        if self.low_mach:
            before = _view(s[4], self.cells)
            before[...] = self.temperature
        for source in self.sources:
            heat_release_rate, cap = source["heat_release_rate"], source["temperature"]
            if source["power_curve"] is None:
                energy = source["power"] * dt  # J: the convective part heats the air
            else:  # keyed: the curve's own mean over the step (exact), so the energy is the curve's integral
                start = self.time + self.scene_time_offset
                heat_release_rate = source["power_curve"].mean(start, start + dt)
                energy = (1.0 - self.radiative_fraction) * heat_release_rate * dt
            if source["cap_curve"] is not None:
                cap = source["cap_curve"].at(self.time + self.scene_time_offset + 0.5 * dt)
            self._acc["heat_radiated_J"] += heat_release_rate * dt - energy
            shares = source["fraction"]
            if source["flicker"] > 0.0:  # where the bed burns moves about; the total stays Q (source_flicker)
                shares = flicker_fractions(index=source["index"], fraction=source["fraction"],
                                           shape=self.temperature.shape, origin=self.origin, dx=self.dx,
                                           time=self.time + 0.5 * dt, amplitude=source["flicker"],
                                           time_scale=source["flicker_time"], length_scale=source["flicker_size"],
                                           seed=source["flicker_seed"], out=source["shares"])
            added, capped = air_heat.add_heat_sparse(
                temperature=self.temperature, index=source["index"], fraction=shares,
                energy_J=energy, kelvin_per_joule=self.kelvin_per_joule,
                cap=min(cap, self.max_temperature),
                reference_temperature=self._heat_reference_temperature)
            self._acc["heat_added_J"] += added
            self._acc["heat_capped_J"] += capped
            if self.smoke is not None and self.smoke_yield > 0.0:
                air_heat.add_sparse(field=self.smoke, index=source["index"], fraction=shares,
                                   amount=self.smoke_yield * heat_release_rate * dt / self.cell_volume)
        # 3. cooling, thermal diffusion, the temperature clamp
        if self.cooling_rate > 0.0:
            air_heat.relax_toward(field=self.temperature, target=self.ambient_temperature,
                                 rate=self.cooling_rate, dt=dt)
        if self.thermal_diffusivity > 0.0 or self.les:
            # low Mach diffuses ln(T / T_amb) (0 at ambient), linear there (air_heat.transform_temperature)
            if self.low_mach:
                air_heat.transform_temperature(field=self.temperature, kind=air_heat.LOG_RATIO,
                                              t_ambient=self.ambient_temperature)
            self._diffuse_cells(self.temperature, self.thermal_diffusivity, 1.0 / self.turbulent_prandtl,
                                0.0 if self.low_mach else self.ambient_temperature, dt)
            if self.low_mach:
                air_heat.transform_temperature(field=self.temperature, kind=air_heat.FROM_LOG_RATIO,
                                              t_ambient=self.ambient_temperature)
        if self.les and self.smoke is not None:
            self._diffuse_cells(self.smoke, 0.0, 1.0 / self.turbulent_schmidt, 0.0, dt)
        if self.burnt_air is not None and (self.thermal_diffusivity > 0.0 or self.les):  # it mixes as heat does
            self._diffuse_cells(self.burnt_air, self.thermal_diffusivity, 1.0 / self.turbulent_prandtl, 0.0, dt)
        t_clamped = air_heat.clamp_range(field=self.temperature, lo=MIN_TEMPERATURE, hi=self.max_temperature)
        if t_clamped:
            self._acc["temperature_clamped"] += t_clamped
            self._warn_once("temperature", f"air temperature clamped to {MIN_TEMPERATURE:g}.."
                                           f"{self.max_temperature:g} K ({t_clamped} cells at t = {self.time:.4g} s)")
        if self.low_mach:  # the volume the heating of steps 2-3 made, for the projection
            air_heat.accumulate_expansion(expansion=self._expansion, temperature=self.temperature, before=before,
                                         solid=self.solid, smoke=self.smoke)
        # 4. forces
        if self.buoyancy != 0.0 or (self.smoke is not None and self.smoke_weight != 0.0):
            air_forces.add_buoyancy(v=v, temperature=self.temperature, smoke=self.smoke,
                                 t_ambient=self.ambient_temperature, alpha=self.buoyancy, gravity=self.gravity,
                                 smoke_weight=self.smoke_weight, air_density=self.air_density, dt=dt,
                                 variable_density=self.low_mach)
        if self.low_mach and self._potential_dt > 0.0:
            fine = self._hierarchy.fine
            air_forces.add_baroclinic(u=u, v=v, w=w, impulse=self._impulse, temperature=self.temperature,
                                   weights=(fine.wx, fine.wy, fine.wz), scale=dt / self._potential_dt)
        if self.vorticity_confinement > 0.0:
            air_forces.add_vorticity_confinement(u=u, v=v, w=w, dx=self.dx, epsilon=self.vorticity_confinement,
                                              dt=dt, work=self._cell_work(5))
        if self.viscosity > 0.0 or self.les:
            self._enforce_all(count=False)
            self._diffuse_velocity(dt)
        # 5. boundaries, clamp, projection
        self._enforce_all()
        self._project(dt)
        bad = sum(reductions.count_nonfinite(a) for a in (u, v, self.temperature))
        if self.dimension == 3:
            bad += reductions.count_nonfinite(w)
        if bad:
            raise AirSolverError(f"the air solver produced {bad} non-finite values at t = {self.time:.6g} s "
                                 f"(dt = {dt:.3g} s); check the scene's sources and step limits")
        self.time += dt
        self.step_count += 1
        self._acc["steps"] += 1

    # --------------------------------------------------------------------------------------- coupling

    def add_heat(self, energy_per_cell_J, temperature_cap=None) -> float:
        """Release heat into the air: ``energy_per_cell_J`` (J, the cell shape; 2D: J per metre of depth)
        raises each cell by ``E / (rho c_p V_cell)`` (Boussinesq: rho the ambient density; low Mach: the cell's
        own, ``T <- T exp(E / (rho_amb c_p T_amb V_cell))``, and the gas expands by it at the next projection), at
        most up to ``temperature_cap`` K (default ``max_temperature``). Returns the energy actually added (J);
        the rest is counted as capped."""
        energy = np.asarray(energy_per_cell_J, dtype=np.float64)
        if energy.shape != self.temperature.shape:
            raise ValueError(f"add_heat: energy has shape {energy.shape}, the grid {self.temperature.shape}")
        cap = self.max_temperature if temperature_cap is None else min(float(temperature_cap), self.max_temperature)
        if self.low_mach:
            before = _view(self._scratch[4], self.cells)
            before[...] = self.temperature
        added, capped = air_heat.add_heat_dense(temperature=self.temperature, energy_per_cell_J=energy,
                                               kelvin_per_joule=self.kelvin_per_joule, cap=cap,
                                               reference_temperature=self._heat_reference_temperature)
        if self.low_mach:
            air_heat.accumulate_expansion(expansion=self._expansion, temperature=self.temperature, before=before,
                                         solid=self.solid, smoke=self.smoke)
        self._acc["heat_added_J"] += added
        self._acc["heat_capped_J"] += capped
        return added

    def exchange_buffers(self):
        """Zeroed scratch arrays for a coupling to gather into before :meth:`add_heat` and
        :meth:`add_momentum`: (energy per cell J, du, dv, dw m/s at the ambient density), views of the solver's
        scratch (free between steps; valid until the next call into the solver)."""
        shapes = (self.cells, self.u.shape, self.v.shape, self.w.shape)
        views = [_view(buffer, shape) for buffer, shape in zip(self._scratch[:4], shapes)]
        for view in views:
            view.fill(0.0)
        return tuple(views)

    def add_momentum(self, du, dv, dw) -> None:
        """Add a momentum given as face velocity changes at the ambient density (``J / (rho_amb V_cell)``, m/s).
        Boussinesq: as they are; low Mach: each face's air has the density ``rho_f`` of its cells, so the change
        is ``du rho_amb / rho_f`` (:func:`air_forces.add_face_momentum`)."""
        if self.low_mach:
            air_forces.add_face_momentum(u=self.u, v=self.v, w=self.w, du=du, dv=dv, dw=dw,
                                      temperature=self.temperature, t_ambient=self.ambient_temperature)
        else:
            self.u += du
            self.v += dv
            if self.dimension == 3:
                self.w += dw

    def thermal_energy(self) -> float:
        """Heat content above ambient, J (2D: J per metre of depth), ``sum rho c_p V (T - T_amb)`` over the air:
        Boussinesq ``rho = rho_amb``; low Mach ``rho = rho_amb T_amb / T``, so ``rho_amb c_p T_amb V sum (1 -
        T_amb / T)`` (c_p T_amb times the mass the heat has pushed out of the domain)."""
        fluid = self.solid == 0
        if self.low_mach:
            t_amb = self.ambient_temperature
            return float((t_amb * (1.0 - t_amb / self.temperature) * fluid).sum() / self.kelvin_per_joule)
        return float(((self.temperature - self.ambient_temperature) * fluid).sum() / self.kelvin_per_joule)

    def density(self) -> np.ndarray:
        """The air's density per cell, kg/m^3: ``rho_amb`` (Boussinesq) or ``rho_amb T_amb / T`` (low Mach)."""
        if self.low_mach:
            return self.air_density * self.ambient_temperature / self.temperature
        return np.full(self.cells, self.air_density)

    # ------------------------------------------------------------------------------------------ limits

    def max_dt(self) -> float:
        """Largest dt (s) for which a parcel moves at most ``cfl`` cells: speed dt + a dt^2 / 2 <= cfl dx, with
        the current max face speed (and the wind on inflow sides; low Mach: at least the speed at which the
        sources' gas expands, :meth:`_source_expansion_speed`: once a projection has made that flow the face
        speeds hold it, before it they do not) and the largest buoyant acceleration the current or source
        temperatures give. ``math.inf`` for air at rest with nothing to move it."""
        speed = max(reductions.max_abs(self.u), reductions.max_abs(self.v), reductions.max_abs(self.w))
        if (self.sides == INFLOW).any():
            winds = self._wind_curve.values if self._wind_curve else (self.wind,)  # keyed: the fastest key's
            speed = max(speed, max(abs(c) for wind in winds for c in wind))
        t_max = reductions.max_abs(self.temperature)
        if self.sources:
            t_max = max(t_max, max(s["temperature"] for s in self.sources))
        speed = max(speed, self._expansion_speed)
        accel = abs(self.buoyancy) * self.gravity * abs(t_max - self.ambient_temperature) / self.ambient_temperature
        if self.smoke is not None and self.smoke_weight:
            smoke_factor = t_max / self.ambient_temperature if self.low_mach else 1.0
            accel += (abs(self.smoke_weight) * self.gravity * reductions.max_abs(self.smoke) * smoke_factor
                      / self.air_density)
        distance = self.cfl * self.dx
        if not math.isfinite(speed) or not math.isfinite(accel):
            limit = 0.0
        elif accel <= 0.0:
            limit = distance / speed if speed > 0.0 else math.inf
        else:
            limit = (-speed + math.sqrt(speed * speed + 2.0 * accel * distance)) / accel
        self._offered_dt = limit
        return limit
