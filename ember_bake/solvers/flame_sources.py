"""The SPH flame's fuel: the sources that emit burning gas (``FuelSource``), where on them the gas is born
(``sample_surface``: uniform over the emitting faces, or inside a porous bed), their areas, and the fire's
characteristic diameter D* that the flame's time scales follow (docs/flame.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ember_bake.constants import AIR_HEAT_CAPACITY, CORRELATION_AIR_DENSITY, GRAVITY
from ember_bake.errors import SceneError
from ember_bake.kernels import libm

SHAPES = ("disk", "box", "cylinder", "sphere")


@dataclass(frozen=True)
class FuelSource:
    """A fuel surface emitting burning gas: ``shape`` disk | box | cylinder | sphere (see docs/flame.md).

    ``center`` (m): the disk's face centre, the box's centre, the cylinder's base centre, the sphere's centre;
    ``size`` (m) full box extents; ``radius``, ``height`` (m); ``heat_release_rate`` Q (W; 2D W/m);
    ``emission`` ``surface`` (the gas leaves the shape's faces, the bottom shut) or ``volume`` (a porous fuel bed:
    the gas is born anywhere inside a box, cylinder or sphere, moving up).
    """

    shape: str = "disk"
    center: tuple = (0.0, 0.0, 0.0)
    size: tuple = (0.4, 0.1, 0.4)
    radius: float = 0.15
    height: float = 0.1
    heat_release_rate: float = 50e3
    emission: str = "surface"


def characteristic_diameter(heat_release_rate: float, dimension: int, ambient_temperature: float = 300.0,
                            air_density: float = CORRELATION_AIR_DENSITY,
                            air_specific_heat: float = AIR_HEAT_CAPACITY) -> float:
    """The fire's characteristic length D* (m) from its heat release rate Q (W; 2D W/m).

    3D: D* = (Q / (rho c_p T sqrt(g)))^(2/5) (Zukoski; Heskestad's L = 3.7 D* - 1.02 D); 2D, a line fire of
    Q' W/m: D* = (Q' / (rho c_p T sqrt(g)))^(2/3). Buoyant plumes are self-similar in D* and sqrt(D*/g).
    """
    if heat_release_rate <= 0.0:
        return 0.0
    scale = heat_release_rate / (air_density * air_specific_heat * ambient_temperature * math.sqrt(GRAVITY))
    return scale ** (0.4 if dimension == 3 else 2.0 / 3.0)


# ----------------------------------------------------------------------------------------------- emission surfaces
EMISSIONS = ("surface", "volume")


def _patches(source: FuelSource, dimension: int) -> list:
    """The source's emitting surface as (kind, params, area) patches; the bottom of a box/cylinder is shut.
    With ``emission: volume`` one ("volume", (lower corner, upper corner) or (centre, radius, height), area)
    patch whose area is the source's horizontal cross-section (the gas born inside leaves upward through it)."""
    cx, cy, cz = (float(c) for c in source.center)
    r = float(source.radius)
    if source.shape not in SHAPES:
        raise SceneError(f"flame source shape {source.shape!r} is not one of {', '.join(SHAPES)}")
    if source.emission not in EMISSIONS:
        raise SceneError(f"flame source emission {source.emission!r} is not one of {', '.join(EMISSIONS)}")
    if source.emission == "volume":
        return [_volume_patch(source, dimension)]
    if dimension == 2:
        cz = 0.0
        if source.shape == "disk":
            return [("segment", ((cx - r, cy), (cx + r, cy), (0.0, 1.0)), 2 * r)]
        if source.shape == "sphere":
            return [("circle", (cx, cy, r), 2 * math.pi * r)]
        if source.shape == "box":
            sx, sy = float(source.size[0]), float(source.size[1])
            x0, x1, y0, y1 = cx - sx / 2, cx + sx / 2, cy - sy / 2, cy + sy / 2
        else:  # cylinder, base centre at center
            x0, x1, y0, y1 = cx - r, cx + r, cy, cy + float(source.height)
        return [("segment", ((x0, y1), (x1, y1), (0.0, 1.0)), x1 - x0),
                ("segment", ((x0, y0), (x0, y1), (-1.0, 0.0)), y1 - y0),
                ("segment", ((x1, y0), (x1, y1), (1.0, 0.0)), y1 - y0)]
    if source.shape == "disk":
        return [("disk", (cx, cy, cz, r), math.pi * r * r)]
    if source.shape == "sphere":
        return [("sphere", (cx, cy, cz, r), 4 * math.pi * r * r)]
    if source.shape == "cylinder":
        h = float(source.height)
        return [("disk", (cx, cy + h, cz, r), math.pi * r * r),
                ("tube", (cx, cy, cz, r, h), 2 * math.pi * r * h)]
    sx, sy, sz = (float(s) for s in source.size)
    lo = (cx - sx / 2, cy - sy / 2, cz - sz / 2)
    hi = (cx + sx / 2, cy + sy / 2, cz + sz / 2)
    # ("rect", corner, edge a, edge b, normal)
    return [("rect", ((lo[0], hi[1], lo[2]), (sx, 0, 0), (0, 0, sz), (0, 1, 0)), sx * sz),
            ("rect", ((lo[0], lo[1], lo[2]), (0, sy, 0), (0, 0, sz), (-1, 0, 0)), sy * sz),
            ("rect", ((hi[0], lo[1], lo[2]), (0, sy, 0), (0, 0, sz), (1, 0, 0)), sy * sz),
            ("rect", ((lo[0], lo[1], lo[2]), (sx, 0, 0), (0, sy, 0), (0, 0, -1)), sx * sy),
            ("rect", ((lo[0], lo[1], hi[2]), (sx, 0, 0), (0, sy, 0), (0, 0, 1)), sx * sy)]


def _volume_patch(source: FuelSource, dimension: int):
    cx, cy, cz = (float(c) for c in source.center)
    r = float(source.radius)
    if source.shape == "disk":
        raise SceneError("flame.sources[].emission: volume needs a source with a volume (box, cylinder or sphere), "
                         "not a disk")
    if source.shape == "sphere":
        return ("ball", (cx, cy, cz, r), 2 * r if dimension == 2 else math.pi * r * r)
    if source.shape == "cylinder":
        return ("cylinder", (cx, cy, cz, r, float(source.height)), 2 * r if dimension == 2 else math.pi * r * r)
    sx, sy, sz = (float(v) for v in source.size)
    lo, hi = (cx - sx / 2, cy - sy / 2, cz - sz / 2), (cx + sx / 2, cy + sy / 2, cz + sz / 2)
    return ("block", (lo, hi), sx if dimension == 2 else sx * sz)


def footprint(source: FuelSource, dimension: int) -> float:
    """The horizontal area (m^2; 2D: width, m) ``source`` covers: a disk's, cylinder's or sphere's pi r^2 (2r), a
    box's x z (x)."""
    if source.shape == "box":
        return float(source.size[0]) * (1.0 if dimension == 2 else float(source.size[2]))
    r = float(source.radius)
    return 2.0 * r if dimension == 2 else math.pi * r * r


def bed_diameter(sources, dimension: int) -> float:
    """The fuel bed's diameter D (m): of the disk as large as all the sources' footprints together (3D:
    sqrt(4 A / pi)), in 2D their total width."""
    area = sum(footprint(source, dimension) for source in sources)
    return area if dimension == 2 else math.sqrt(4.0 * area / math.pi)


def surface_area(source: FuelSource, dimension: int) -> float:
    """Emitting area (m^2; 2D: length, m) of ``source``."""
    return float(sum(p[2] for p in _patches(source, dimension)))


def sample_surface(source: FuelSource, count: int, rng: np.random.Generator, dimension: int):
    """``count`` points uniform on the emitting surface and their outward unit normals, both (count, 3)."""
    patches = [p for p in _patches(source, dimension) if p[2] > 0.0]
    points = np.zeros((count, 3))
    normals = np.zeros((count, 3))
    if count == 0 or not patches:
        return points, normals
    areas = np.array([p[2] for p in patches])
    which = rng.choice(len(patches), size=count, p=areas / areas.sum()) if len(patches) > 1 else np.zeros(count, int)
    a = rng.random(count)
    b = rng.random(count)
    for index, (kind, params, _) in enumerate(patches):
        sel = which == index
        ua, ub = a[sel], b[sel]
        if kind in ("ball", "cylinder", "block"):  # emission: volume, uniform in the volume, moving up
            normals[sel] = (0.0, 1.0, 0.0)
            uc = rng.random(ua.size)
            if kind == "block":
                lo, hi = (np.asarray(v, dtype=float) for v in params)
                points[sel] = lo + np.column_stack([ua, ub, uc]) * (hi - lo)
                if dimension == 2:
                    points[sel, 2] = 0.0
            elif kind == "cylinder":
                cx, cy, cz, r, h = params
                if dimension == 2:
                    points[sel] = np.column_stack([cx + r * (2 * ua - 1), cy + h * ub, np.zeros(ua.size)])
                else:
                    rad = r * np.sqrt(ua)
                    angle = 2 * math.pi * ub
                    points[sel] = np.column_stack([cx + rad * libm.cos(angle), cy + h * uc,
                                                   cz + rad * libm.sin(angle)])
            else:  # ball: the radius by the inverse of its CDF r^d, the direction uniform
                cx, cy, cz, r = params
                rad = r * ua ** (1.0 / dimension)
                if dimension == 2:
                    angle = 2 * math.pi * ub
                    points[sel] = np.column_stack([cx + rad * libm.cos(angle), cy + rad * libm.sin(angle),
                                                   np.zeros(ua.size)])
                else:
                    cos_t = 2 * ub - 1
                    sin_t = np.sqrt(np.maximum(0.0, 1 - cos_t ** 2))
                    angle = 2 * math.pi * uc
                    points[sel] = np.column_stack([cx + rad * sin_t * libm.cos(angle), cy + rad * cos_t,
                                                   cz + rad * sin_t * libm.sin(angle)])
        elif kind == "segment":
            (x0, y0), (x1, y1), (nx, ny) = params
            points[sel, 0] = x0 + (x1 - x0) * ua
            points[sel, 1] = y0 + (y1 - y0) * ua
            normals[sel] = (nx, ny, 0.0)
        elif kind == "circle":
            cx, cy, r = params
            angle = 2 * math.pi * ua
            normals[sel, 0], normals[sel, 1] = libm.cos(angle), libm.sin(angle)
            points[sel, 0] = cx + r * normals[sel, 0]
            points[sel, 1] = cy + r * normals[sel, 1]
        elif kind == "disk":
            cx, cy, cz, r = params
            rad = r * np.sqrt(ua)
            angle = 2 * math.pi * ub
            points[sel] = np.column_stack([cx + rad * libm.cos(angle), np.full(ua.size, cy),
                                           cz + rad * libm.sin(angle)])
            normals[sel] = (0.0, 1.0, 0.0)
        elif kind == "tube":
            cx, cy, cz, r, h = params
            angle = 2 * math.pi * ua
            nrm = np.column_stack([libm.cos(angle), np.zeros(ua.size), libm.sin(angle)])
            normals[sel] = nrm
            points[sel] = np.column_stack([cx + r * nrm[:, 0], cy + h * ub, cz + r * nrm[:, 2]])
        elif kind == "sphere":
            cx, cy, cz, r = params
            cos_t = 2 * ua - 1
            sin_t = np.sqrt(np.maximum(0.0, 1 - cos_t ** 2))
            angle = 2 * math.pi * ub
            nrm = np.column_stack([sin_t * libm.cos(angle), cos_t, sin_t * libm.sin(angle)])
            normals[sel] = nrm
            points[sel] = np.array([cx, cy, cz]) + r * nrm
        else:  # rect
            corner, edge_a, edge_b, normal = (np.asarray(v, dtype=float) for v in params)
            points[sel] = corner + ua[:, None] * edge_a + ub[:, None] * edge_b
            normals[sel] = normal
    return points, normals


# ------------------------------------------------------------------------------------------------------ the solver
