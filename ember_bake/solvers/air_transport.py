"""The implicit parts of the air solver's step: the eddy viscosity of the turbulence closure, implicit diffusion
of the cell scalars and of the velocity, and the pressure projection (docs/air.md). A base class of
:class:`ember_bake.solvers.air.AirSolver`, whose grids, scratch and settings it reads.
"""
from __future__ import annotations

import numpy as np

from ember_bake.kernels import diffusion, reductions, turbulence
from ember_bake.kernels.pressure import project
from ember_bake.kernels.staggered import INFLOW, WALL


class AirTransport:
    """Eddy viscosity, diffusion and projection of the air solver (see the module docstring)."""

    def _compute_eddy_viscosity(self):
        """nu_t (m^2/s) per cell from the current velocity into ``self.eddy_viscosity``."""
        if self.turbulence_model == "plume":
            turbulence.plume_viscosity(v=self.v, temperature=self.temperature, solid=self.solid,
                                       ambient_temperature=self.ambient_temperature, dx=self.dx,
                                       coefficient=self.turbulence_coefficient, out=self.eddy_viscosity)
        elif self.turbulence_model == "smagorinsky":
            turbulence.smagorinsky_viscosity(u=self.u, v=self.v, w=self.w, solid=self.solid, dx=self.dx,
                                             coefficient=self.turbulence_coefficient, out=self.eddy_viscosity)
        else:
            turbulence.deardorff_viscosity(u=self.u, v=self.v, w=self.w, solid=self.solid, dx=self.dx,
                                           coefficient=self.turbulence_coefficient,
                                           ghost_velocity=self._filter_ghost_velocity,
                                           ghost_kind=self._filter_ghost_kind, out=self.eddy_viscosity,
                                           work=self._cell_work(3))

    def heat_diffusivity(self, out):
        """The diffusivity kappa + nu_t / Pr_t (m^2/s) the air's heat diffuses with, per cell, into ``out`` (the
        cell shape), with the eddy viscosity of the last step: what the SPH flame's particles walk with."""
        out.fill(self.thermal_diffusivity)
        if self.eddy_viscosity is not None:
            out += self.eddy_viscosity / self.turbulent_prandtl
        return out

    def _diffuse_cells(self, field, diffusivity, eddy_ratio, inflow_value, dt):
        """Implicit diffusion of a cell field with ``diffusivity + eddy_ratio * nu_t`` (m^2/s): no flux through
        walls, slip and open sides and obstacles; ``inflow_value`` half a cell beyond inflow sides."""
        ghost_weight = [2.0 if k == INFLOW else 0.0 for k in self.sides]
        if self.dimension == 2:
            ghost_weight[4] = ghost_weight[5] = 0.0
        self._acc["diffusion_iterations"] += diffusion.diffuse_implicit(
            field=field, active=self._fluid, diffusivity=diffusivity, dt=dt, dx=self.dx, ghost_weight=ghost_weight,
            ghost_value=[inflow_value] * 6, known_weight=0.0, work=self._scratch[:4] + self._link_work,
            eddy_viscosity=self.eddy_viscosity, eddy_ratio=eddy_ratio)

    def _diffuse_velocity(self, dt):
        for axis, component in enumerate((self.u, self.v, self.w)[: self.dimension]):
            ghost_weight = np.zeros(6)
            ghost_value = np.zeros(6)
            for side in range(6):
                other = side // 2
                if other == axis or (self.dimension == 2 and other == 2):
                    continue
                kind = self.sides[side]
                if kind == WALL:
                    ghost_weight[side], ghost_value[side] = 2.0, self.wall_velocity[side, axis]
                elif kind == INFLOW:
                    ghost_weight[side], ghost_value[side] = 2.0, self.wind[axis]
            self._acc["diffusion_iterations"] += diffusion.diffuse_implicit(
                field=component, active=self._face_active[axis], diffusivity=self.viscosity, dt=dt, dx=self.dx,
                ghost_weight=ghost_weight, ghost_value=ghost_value, known_weight=1.0,
                work=self._scratch[:4] + self._link_work, location=axis, eddy_viscosity=self.eddy_viscosity,
                eddy_ratio=1.0)

    def _project(self, dt):
        x = self._potential
        if self._potential_dt > 0.0 and self._potential_dt != dt:
            x *= dt / self._potential_dt  # the warm start scales with dt
        target = None
        if self.low_mach:
            # the step's whole pressure impulse: the half the advection removed (the warm start, now scaled to
            # dt, when second-order) plus what this projection removes
            if self.second_order_pressure and self._potential_dt > 0.0:
                self._impulse[...] = x
            else:
                self._impulse.fill(0.0)
            target = self._expansion
            target *= self.dx / dt  # ln(T / T_before) -> the net outflow dx D (m/s) a cell must have
            self._acc["divergence_target_max"] = reductions.max_abs(target) / self.dx
        result = project(hierarchy=self._hierarchy, u=self.u, v=self.v, w=self.w, x=x,
                         tolerance=self.pressure_tolerance, max_iterations=self.pressure_max_iterations,
                         work=self._cell_work(5), smoothing=self.multigrid_smoothing,
                         absolute_tolerance=1e-14 * (self.max_speed + 1.0), target_outflow=target)
        if self.low_mach:
            self._impulse += x
            self._expansion.fill(0.0)
        self._potential_dt = dt
        acc = self._acc
        acc["pressure_iterations_total"] += result.iterations
        acc["pressure_iterations_max"] = max(acc["pressure_iterations_max"], result.iterations)
        acc["pressure_iterations"] = result.iterations
        acc["pressure_residual"] = result.residual
        acc["divergence_before"] = result.initial_outflow / self.dx
        acc["divergence"] = result.final_outflow / self.dx
        if not result.converged:
            acc["pressure_unconverged"] += 1
            self._warn_once("pressure", f"pressure projection stopped at {result.iterations} iterations with "
                                        f"relative residual {result.residual:.2g} > {self.pressure_tolerance:g}")
