"""The one air interface: what the flame and the embers read from (and the flame writes into) the air.

Every air the baker can build provides it (``AirSolver``, ``UniformAir``), and tests build :class:`GridAir`, a
plain record of arrays with the same attributes, instead of guessing a subset:

- ``u, v, w``: face velocities (m/s), float64 arrays of the shapes in ``kernels/staggered.py``;
- ``temperature``: cell-centred air temperature (K), ``(nx, ny, nz)``;
- ``origin`` (m, 3 values), ``dx`` (m): the grid (``kernels/staggered.py``'s convention);
- ``air_density`` (kg/m^3): the density at the ambient temperature, the mass per volume its temperature
  equation heats (Boussinesq: everywhere; low Mach: a cell's density is ``air_density T_amb / T``);
- ``heat_capacity`` (J/(kg K)): c_p of its temperature equation;
- ``density_model``: ``"boussinesq"`` or ``"low_mach"``. A low-Mach air also has ``exchange_buffers()`` (zeroed
  per-cell energy J and face velocity arrays), ``add_heat(energy)`` and ``add_momentum(du, dv, dw)``: it takes
  heat and momentum at its own density (``solvers/coupling.py``).

An ``AirSolver`` also offers what the SPH flame's options read: ``burnt_air`` (cells, 0..1, or None: the share of
the air's oxygen a non-premixed flame has used; ``flame.reaction: oxygen_limited`` writes into it) and
``heat_diffusivity(out)`` (kappa + nu_t / Pr_t per cell, m^2/s: what ``flame.dispersion`` walks with).

The embers read only the moving air, ``u, v, w, origin, dx`` (:data:`VELOCITY_ATTRIBUTES`), and the
``temperature`` where they convect towards it; the flame reads and writes all of it.

The coupling writes into ``u, v, w`` and ``temperature`` in place, so an air must not copy them between a
``flame.step`` and its own ``step``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ember_bake.constants import AIR_HEAT_CAPACITY, ideal_gas_air_density

DENSITY_MODELS = ("boussinesq", "low_mach")
VELOCITY_ATTRIBUTES = ("u", "v", "w", "origin", "dx")
GRID_ATTRIBUTES = VELOCITY_ATTRIBUTES + ("temperature", "air_density", "heat_capacity", "density_model")
LOW_MACH_METHODS = ("exchange_buffers", "add_heat", "add_momentum")


def check_air(air, *, velocity_only: bool = False) -> None:
    """Raise ``TypeError`` naming what ``air`` lacks of the air interface (this module's docstring): all of it,
    or with ``velocity_only`` what the embers read."""
    missing = [name for name in (VELOCITY_ATTRIBUTES if velocity_only else GRID_ATTRIBUTES)
               if not hasattr(air, name)]
    if velocity_only and not missing:
        return
    if not missing and getattr(air, "density_model") == "low_mach":
        missing = [name for name in LOW_MACH_METHODS if not callable(getattr(air, name, None))]
    if missing:
        raise TypeError(f"{type(air).__name__} is not an air (solvers/air_interface.py): it has no "
                        f"{', '.join(missing)}")
    if air.density_model not in DENSITY_MODELS:
        raise TypeError(f"{type(air).__name__}.density_model is {air.density_model!r}, not one of "
                        f"{', '.join(DENSITY_MODELS)}")


@dataclass
class GridAir:
    """A Boussinesq air grid as plain arrays (no solver): what tests hand the flame and the embers.

    ``GridAir.at_rest(cells, dx, origin, temperature)`` builds one of still air; the arrays can then be set.
    """

    u: np.ndarray
    v: np.ndarray
    w: np.ndarray
    temperature: np.ndarray
    origin: tuple
    dx: float
    air_density: float = field(default_factory=lambda: ideal_gas_air_density(300.0))
    heat_capacity: float = AIR_HEAT_CAPACITY
    density_model: str = "boussinesq"

    @classmethod
    def at_rest(cls, cells, dx: float, origin=(0.0, 0.0, 0.0), temperature: float = 300.0,
                air_density: float | None = None) -> "GridAir":
        nx, ny, nz = (int(c) for c in cells)
        return cls(u=np.zeros((nx + 1, ny, nz)), v=np.zeros((nx, ny + 1, nz)), w=np.zeros((nx, ny, nz + 1)),
                   temperature=np.full((nx, ny, nz), float(temperature)),
                   origin=tuple(float(c) for c in origin), dx=float(dx),
                   air_density=ideal_gas_air_density(temperature) if air_density is None else float(air_density))
