"""What the air solver builds once, before its first step: the sides' boundary kinds, the solid cells of the
obstacles, the prescribed heat sources rasterised onto the grid, and what follows from them (the inflow's
balance in a closed box, the LES test filter's ghosts, the speed at which a low-Mach source's gas expands).

Plain functions of the grid (``cells`` (nx, ny, nz), ``origin`` m, ``dx`` m) and the scene's items; the
solver (``solvers/air.py``) keeps what they return. Errors name the scene key (``air.boundaries.x_min``,
``flame.sources[0].shape``).
"""
from __future__ import annotations

import math

import numpy as np

from ember_bake.errors import SceneError
from ember_bake.kernels import turbulence
from ember_bake.kernels.air_shapes import SHAPES, rasterize_source, source_diameter
from ember_bake.kernels.source_flicker import puffing_frequency
from ember_bake.kernels.staggered import INFLOW, OPEN, SLIP, WALL
from ember_bake.scene.curves import is_curve, peak

SIDES = ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max")
BOUNDARY_KINDS = {
    "wall": WALL,  # no flow through, no slip (for viscosity)
    "slip": SLIP,  # no flow through, free slip
    "open": OPEN,  # zero pressure outside: air leaves or is drawn in freely
    "inflow": INFLOW,  # the face velocity is the wind; the first cell layer holds ambient air
}
DEFAULT_BOUNDARIES = {"x_min": "open", "x_max": "open", "y_min": "wall", "y_max": "open",
                      "z_min": "open", "z_max": "open"}


def item_value(item, name, default=None):
    """``item[name]`` of a mapping or ``item.name`` of a resolved scene item, else ``default``."""
    if isinstance(item, dict):
        return item.get(name, default)
    return getattr(item, name, default)


def vec3(value, name):
    """Three floats (m, m/s) from 2 or 3 numbers (a 2D vector gets z = 0)."""
    try:
        out = tuple(float(c) for c in value)
    except TypeError:
        raise SceneError(f"air: {name} must be a vector, got {value!r}") from None
    if len(out) == 2:
        out = out + (0.0,)
    if len(out) != 3 or not all(math.isfinite(c) for c in out):
        raise SceneError(f"air: {name} must be 2 or 3 finite numbers, got {value!r}")
    return out


def side_kinds(boundaries, dimension: int) -> tuple[dict, np.ndarray]:
    """(``{side: kind name}``, the kinds as kernel integers in :data:`SIDES` order) from the scene's
    ``air.boundaries`` over :data:`DEFAULT_BOUNDARIES`; a 2D grid's z sides are ``slip``."""
    kinds = dict(DEFAULT_BOUNDARIES)
    for side, kind in (boundaries or {}).items():
        if side not in SIDES:
            raise SceneError(f"air.boundaries: unknown side {side!r}; sides: {', '.join(SIDES)}")
        if kind not in BOUNDARY_KINDS:
            raise SceneError(f"air.boundaries.{side}: {kind!r} is not a boundary kind; "
                             f"kinds: {', '.join(BOUNDARY_KINDS)}")
        kinds[side] = kind
    if dimension == 2:
        kinds["z_min"] = kinds["z_max"] = "slip"
    return kinds, np.array([BOUNDARY_KINDS[kinds[s]] for s in SIDES], dtype=np.int64)


def check_inflow_balance(sides, cells, winds, dimension: int) -> None:
    """Refuse inflow sides that push a net volume into a box with no open side (for each of ``winds``, m/s:
    a keyed wind's every key)."""
    if (sides == OPEN).any():
        return
    nx, ny, nz = cells
    areas = (ny * nz, ny * nz, nx * nz, nx * nz, nx * ny, nx * ny)
    for wind in winds:
        net = 0.0
        for side in range(6 if dimension == 3 else 4):
            if sides[side] == INFLOW:
                axis = side // 2
                net += (1.0 if side % 2 == 0 else -1.0) * wind[axis] * areas[side]
        if abs(net) > 1e-12 * (1.0 + sum(abs(c) for c in wind)) * max(areas):
            raise SceneError("air.boundaries: inflow sides push air into a box with no open side; "
                             "make at least one side `open`")


def filter_ghosts(sides, wall_velocity, wind) -> tuple[np.ndarray, np.ndarray]:
    """Deardorff's test filter beyond each side: the cell inside (open, slip: FDS's OPEN and MIRROR) or
    the side's velocity (a wall's ``wall_velocity`` (6, 3) m/s, an inflow's ``wind``)."""
    kinds = np.full(6, turbulence.MIRROR, dtype=np.int64)
    velocity = np.zeros((6, 3))
    for side in range(6):
        if sides[side] == WALL:
            kinds[side], velocity[side] = WALL, wall_velocity[side]
        elif sides[side] == INFLOW:
            kinds[side], velocity[side] = INFLOW, wind
    return kinds, velocity


def coverage(item, shape, cells, origin, dx) -> np.ndarray:
    """The fraction (0..1) of each cell that the scene item's ``shape`` (its center, size, radius, height) covers."""
    return rasterize_source(shape=shape, center=vec3(item_value(item, "center", (0, 0, 0)), "center"),
                            size=vec3(item_value(item, "size", (0, 0, 0)), "size"),
                            radius=float(item_value(item, "radius", 0.0) or 0.0),
                            height=float(item_value(item, "height", 0.0) or 0.0), cells=cells, origin=origin, dx=dx)


def solid_cells(obstacles, cells, origin, dx) -> np.ndarray:
    """uint8 (nx, ny, nz): 1 in the cells at least half inside one of ``obstacles`` (box, sphere, cylinder)."""
    solid = np.zeros(cells, dtype=np.uint8)
    for index, item in enumerate(obstacles):
        shape = item_value(item, "shape")
        if shape not in ("box", "sphere", "cylinder"):
            raise SceneError(f"air.obstacles[{index}].shape: {shape!r} is not box, sphere or cylinder")
        solid[coverage(item, shape, cells, origin, dx) >= 0.5] = 1
    return solid


def compile_source(index, item, *, cells, origin, dx, solid, dimension, max_temperature, radiative_fraction,
                   seed) -> dict:
    """The prescribed heat source ``flame.sources[index]`` on the grid: its cells (flat ``index``) and their
    shares ``fraction`` of it (solid cells excluded), the convective power ``(1 - chi_r) Q`` (W; 2D W/m), its
    temperature cap (K), keyed curves and flicker settings."""
    shape = item_value(item, "shape")
    if shape not in SHAPES:
        raise SceneError(f"flame.sources[{index}].shape: {shape!r} is not one of {', '.join(SHAPES)}")
    weights = coverage(item, shape, cells, origin, dx)
    weights[solid != 0] = 0.0
    total = weights.sum()
    if total <= 0.0:
        raise SceneError(f"flame.sources[{index}] covers no air cell of the grid (outside the domain or "
                         f"inside an obstacle)")
    flat = weights.ravel()
    cell_index = np.flatnonzero(flat).astype(np.int64)
    # keyed values: stepped from their curves (AirSolver.step); the bounds below take their peaks
    power_curve = item_value(item, "heat_release_rate", 0.0)
    power_curve = power_curve if is_curve(power_curve) else None
    cap_curve = item_value(item, "temperature", max_temperature)
    cap_curve = cap_curve if is_curve(cap_curve) else None
    power = float(peak(item_value(item, "heat_release_rate", 0.0)))
    cap = float(peak(item_value(item, "temperature", max_temperature)))
    if not (power >= 0.0 and math.isfinite(power)):
        raise SceneError(f"flame.sources[{index}].heat_release_rate must be >= 0 W, got {power!r}")
    if not (cap > 0.0 and math.isfinite(cap)):
        raise SceneError(f"flame.sources[{index}].temperature must be a positive K, got {cap!r}")
    compiled = {"index": cell_index, "fraction": flat[cell_index] / total, "coverage": flat[cell_index],
                "power": (1.0 - radiative_fraction) * power, "heat_release_rate": power,
                "temperature": cap, "cells": float(total), "power_curve": power_curve, "cap_curve": cap_curve,
                "flicker": float(item_value(item, "flicker", 0.0) or 0.0)}
    if compiled["flicker"] > 0.0:
        diameter = source_diameter(shape=shape, size=vec3(item_value(item, "size", (0, 0, 0)), "size"),
                                   radius=float(item_value(item, "radius", 0.0) or 0.0), dimension=dimension)
        flicker_time = item_value(item, "flicker_time")
        flicker_size = item_value(item, "flicker_size")
        compiled["flicker_time"] = (float(flicker_time) if flicker_time is not None
                                    else 0.5 / puffing_frequency(diameter))
        compiled["flicker_size"] = float(flicker_size) if flicker_size is not None else 0.5 * diameter
        compiled["flicker_seed"] = (seed * 1000003 + index) & 0x7FFFFFFFFFFFFFFF
        compiled["shares"] = np.empty_like(compiled["fraction"])
    return compiled


def source_expansion_speed(sources, *, cell_volume, dx, dimension, air_density, heat_capacity,
                           ambient_temperature, max_speed) -> float:
    """m/s: a bound on the speed at which the low-Mach gas leaves a source as it expands. A source's hottest
    cell expands at ``D = q / (rho_amb c_p T_amb)`` (q its heat release per volume); a source of N cells,
    all at that rate, pushes ``D N V_cell`` m^3/s out; through one face of the cube of its volume (the
    source against a wall, leaving one way) that is the speed ``D N^(1/d) dx``. The largest over the
    ``sources`` (:func:`compile_source`), at most ``max_speed`` (the clamp no face speed may pass)."""
    speed = 0.0
    for source in sources:
        rate = (source["power"] * float(source["fraction"].max()) / cell_volume
                / (air_density * heat_capacity * ambient_temperature))
        speed = max(speed, rate * source["cells"] ** (1.0 / dimension) * dx)
    return min(speed, max_speed)


def positive(value, name: str, unit: str) -> float:
    """``value`` as a float, or a SceneError naming ``air.<name>`` unless it is positive and finite."""
    value = float(value)
    if not (value > 0.0 and math.isfinite(value)):
        raise SceneError(f"air.{name} must be a positive number{' in ' + unit if unit else ''}, got {value!r}")
    return value


def non_negative(value, name: str, unit: str) -> float:
    """``value`` as a float, or a SceneError naming ``air.<name>`` unless it is zero or positive and finite."""
    value = float(value)
    if not (value >= 0.0 and math.isfinite(value)):
        raise SceneError(f"air.{name} must be zero or positive{' in ' + unit if unit else ''}, got {value!r}")
    return value


def scene_arguments(scene) -> dict:
    """The ``AirSolver`` keyword arguments of a resolved scene (``scene.air.model == 'grid'``); prescribed heat
    sources are ``scene.flame.sources`` when ``scene.flame.model == 'none'``."""
    air = scene.air
    grid = scene.grid
    boundaries = {side: getattr(air.boundaries, side) for side in SIDES}
    sources = ()
    flame = getattr(scene, "flame", None)
    if flame is not None and getattr(flame, "model", "none") == "none":
        sources = tuple(flame.sources)
    return dict(
        cells=grid.cells, dx=grid.dx, origin=grid.origin,
        ambient_temperature=scene.domain.ambient_temperature,
        advection=air.advection, boundaries=boundaries, wind=air.wind,
        pressure_tolerance=air.pressure_tolerance, pressure_max_iterations=air.pressure_max_iterations,
        cfl=air.cfl, buoyancy=air.buoyancy, smoke=air.smoke, smoke_weight=air.smoke_weight,
        smoke_yield=air.smoke_yield, viscosity=air.viscosity, thermal_diffusivity=air.thermal_diffusivity,
        cooling_rate=air.cooling_rate, vorticity_confinement=air.vorticity_confinement,
        obstacles=tuple(air.obstacles), sources=sources, max_speed=air.max_speed,
        max_temperature=air.max_temperature, density_model=air.density_model,
        flame_temperature=getattr(flame, "visible_temperature", None) if sources else None,
        radiative_fraction=flame.radiative_fraction if sources else 0.0,
        seed=getattr(scene, "seed", 0), turbulence_model=air.turbulence.model,
        turbulence_coefficient=air.turbulence.coefficient, turbulent_prandtl=air.turbulence.prandtl,
        turbulent_schmidt=air.turbulence.schmidt, scene_time_offset=-float(getattr(scene, "preroll_time", 0.0)),
        scalar_advection=getattr(air, "scalar_advection", "lagrangian"),
        burnt_air=(flame is not None and getattr(flame, "model", "none") == "sph"
                   and getattr(flame, "reaction", "premixed") == "oxygen_limited"))
