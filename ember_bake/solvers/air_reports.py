"""What the air solver reports, saves and writes: its per-frame statistics, the state a resume restores bit for
bit, the output grids and the prescribed sources' flame field, and the memory it holds. A base class of
:class:`ember_bake.solvers.air.AirSolver`, whose attributes (the grids, the scratch, the sources) it reads.
"""
from __future__ import annotations

import numpy as np

from ember_bake.kernels import reductions
from ember_bake.kernels.staggered import cell_velocity


class AirReports:
    """Statistics, saved state, output fields and memory of the air solver (see the module docstring)."""

    _STAT_KEYS = ("steps", "pressure_iterations", "pressure_iterations_total", "pressure_iterations_max",
                  "pressure_residual", "pressure_unconverged", "divergence", "divergence_before",
                  "advection_clamped", "speed_clamped", "temperature_clamped", "heat_added_J", "heat_capped_J",
                  "heat_radiated_J", "cfl_exceeded", "diffusion_iterations", "divergence_target_max",
                  "scalar_substeps")

    def _reset_stats(self):
        self._acc = {key: 0 if key in ("steps", "pressure_iterations", "pressure_iterations_total",
                                       "pressure_iterations_max", "pressure_unconverged", "advection_clamped",
                                       "speed_clamped", "temperature_clamped", "cfl_exceeded",
                                       "diffusion_iterations", "scalar_substeps") else 0.0
                     for key in self._STAT_KEYS}

    def stats(self) -> dict:
        """Diagnostics since the last call: ``pressure_iterations`` (last step), ``_mean``/``_max``,
        ``pressure_residual`` (relative, last step), ``divergence`` (max |div u| after the last projection,
        1/s; low Mach max |div u - D|), ``divergence_target_max`` (low Mach: max |D| of the last projection,
        1/s), clamp counts, heat added/capped (J), ``cfl_exceeded`` (steps longer than max_dt), and the
        current ``max_speed_now`` (m/s), ``max_temperature_now`` (K) and, with an LES closure,
        ``eddy_viscosity_max_now`` (m^2/s, the last step's largest nu_t)."""
        acc = self._acc
        out = {key: float(value) for key, value in acc.items()}
        out["pressure_iterations_mean"] = acc["pressure_iterations_total"] / acc["steps"] if acc["steps"] else 0.0
        out["max_speed_now"] = max(reductions.max_abs(self.u), reductions.max_abs(self.v), reductions.max_abs(self.w))
        out["max_temperature_now"] = reductions.max_abs(self.temperature)
        if self.eddy_viscosity is not None:
            out["eddy_viscosity_max_now"] = reductions.max_abs(self.eddy_viscosity)
        self._reset_stats()
        return out

    def state(self) -> dict:
        """Everything needed to resume bit for bit (arrays are copies)."""
        state = {"u": self.u.copy(), "v": self.v.copy(), "w": self.w.copy(),
                 "temperature": self.temperature.copy(), "pressure_potential": self._potential.copy(),
                 "pressure_potential_dt": float(self._potential_dt), "time": float(self.time),
                 "step_count": int(self.step_count)}
        # the eddy viscosity of the last step: the SPH flame's random walk reads it before the next step
        for name in ("smoke", "burnt_air", "eddy_viscosity"):
            if getattr(self, name) is not None:
                state[name] = getattr(self, name).copy()
        if self.low_mach:
            state["expansion"] = self._expansion.copy()
            state["pressure_impulse"] = self._impulse.copy()
        for key, value in self._acc.items():
            state[f"stats.{key}"] = value
        return state

    def load_state(self, state) -> None:
        """Restore a :meth:`state` (from the same scene)."""
        from ember_bake.errors import CacheError

        self._offered_dt = None  # said of the state before

        names = ["u", "v", "w", "temperature"] + [name for name in ("smoke", "burnt_air")
                                                  if getattr(self, name) is not None]
        arrays = {name: getattr(self, name) for name in names}
        if self.low_mach:
            arrays.update(expansion=self._expansion, pressure_impulse=self._impulse)
        for name in list(arrays) + ["pressure_potential"]:
            if name not in state:
                raise CacheError(f"air state has no {name!r}: it was saved by another scene or version")
        for name, target in arrays.items():
            value = np.asarray(state[name])
            if value.shape != target.shape:
                raise CacheError(f"air state {name!r} has shape {value.shape}, the grid needs {target.shape}")
            target[...] = value
        if self.eddy_viscosity is not None and "eddy_viscosity" in state:  # states saved before 2026-12-25 lack it
            self.eddy_viscosity[...] = np.asarray(state["eddy_viscosity"])
        self._potential[...] = np.asarray(state["pressure_potential"])
        self._potential_dt = float(state["pressure_potential_dt"])
        self.time = float(state["time"])
        self.step_count = int(state["step_count"])
        for key in self._STAT_KEYS:
            if f"stats.{key}" in state:
                value = state[f"stats.{key}"]
                self._acc[key] = type(self._acc[key])(np.asarray(value).item())

    # ----------------------------------------------------------------------------------------- outputs

    def output_fields(self, names) -> dict:
        """Cell-centred float32 arrays for the names this solver has: ``temperature`` (K), ``vel``
        ((nx, ny, nz, 3) m/s, face averages), ``density`` (smoke, kg/m^3; only with smoke), ``heat``
        (``clip((T - T_amb) / (heat_reference_temperature - T_amb), 0, 1)``), ``flame`` (0..1, only with
        prescribed sources: :meth:`flame_field`), ``pressure`` (Pa). Other names are left out (another solver
        provides them)."""
        out = {}
        for name in names:
            if name == "temperature":
                out[name] = self.temperature.astype(np.float32)
            elif name == "vel":
                out[name] = cell_velocity(u=self.u, v=self.v, w=self.w).astype(np.float32)
            elif name == "density" and self.smoke is not None:
                out[name] = self.smoke.astype(np.float32)
            elif name == "heat":
                rise = self.heat_reference_temperature - self.ambient_temperature
                out[name] = np.clip((self.temperature - self.ambient_temperature) / rise, 0.0, 1.0).astype(np.float32)
            elif name == "flame" and self.sources:
                out[name] = self.flame_field().astype(np.float32)
            elif name == "pressure":
                dt = self._potential_dt
                scale = self.air_density * self.dx / dt if dt > 0.0 else 0.0
                if self.low_mach:  # p = rho (p/rho), from the last step's whole impulse
                    out[name] = (self._impulse * scale * self.ambient_temperature
                                 / self.temperature).astype(np.float32)
                else:
                    out[name] = (self._potential * scale).astype(np.float32)
        return out

    def flame_field(self) -> np.ndarray:
        """The flame of the prescribed sources (0..1, cell-centred): the burning region for a renderer's flame
        emission, distinct from hot clear air. A cell's value is the larger of

        - the fraction of it a source releasing heat covers (the fuel bed burns: 1 inside a source), and
        - its hot gas, ``clip((T - T_f) / (T_hot - T_f), 0, 1)``: 0 at ``flame_temperature`` T_f (ambient
          + :data:`FLAME_TEMPERATURE_RISE` by default: where the shipped campfire's flame ends at its mean flame
          height), 1 at ``heat_reference_temperature`` T_hot (the hottest source's temperature).

        A scene whose sources are no hotter than T_f has only the first part."""
        span = self.heat_reference_temperature - self.flame_temperature
        if span > 0.0:
            field = np.clip((self.temperature - self.flame_temperature) / span, 0.0, 1.0)
        else:
            field = np.zeros(self.cells)
        flat = field.reshape(-1)
        for source in self.sources:
            if source["power"] > 0.0:
                flat[source["index"]] = np.maximum(flat[source["index"]], source["coverage"])
        return field

    def memory_bytes(self) -> int:
        """Bytes held in arrays by this solver (fields, scratch, multigrid, masks)."""
        arrays = [self.u, self.v, self.w, self.temperature, self._potential, self.solid] + self._scratch
        if self.smoke is not None:
            arrays.append(self.smoke)
        if self.low_mach:
            arrays.extend([self._expansion, self._impulse])
        if self._face_active:
            arrays.extend(self._face_active)
        if self._fluid is not None:
            arrays.append(self._fluid)
        if self.eddy_viscosity is not None:
            arrays.append(self.eddy_viscosity)
        arrays.extend(self._link_work)
        total = sum(a.nbytes for a in arrays) + self._hierarchy.nbytes()
        total += sum(s["index"].nbytes + s["fraction"].nbytes for s in self.sources)
        return int(total)
