"""One bake directory as the DCC exporters see it: the manifest's frames, the volume of each frame, the ember
archive, the time sampling and the simulation domain.

Everything here only reads (``ember_bake.io``): the manifest (with the frame journal of a running bake) names the
complete frames, the volume template and the archive; the first volume's metadata gives the grid geometry (cells,
voxel size, the simulation origin and the file's up axis).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ember_bake.errors import CacheError
from ember_bake.io import paths
from ember_bake.io.manifest import MANIFEST_NAME, complete_frames, read_manifest


@dataclass
class Bake:
    """A bake on disk (all paths absolute)."""

    directory: Path
    manifest: dict
    name: str
    fps: float
    frame_start: int
    frames: list[int]                       # complete frames, increasing
    times: dict[int, float]                 # frame -> simulation time (s)
    vdb_paths: dict[int, str]               # frame -> volume file (only frames whose file exists)
    archive_path: str | None                # the ember archive, None when the bake has none
    dimension: int
    up_axis: str                            # of the files ("y" or "z")
    ambient_temperature: float
    sim_origin: tuple                       # domain's lower corner, simulation axes (m)
    sim_cells: tuple                        # (nx, ny, nz), simulation axes
    voxel_size: float                       # m
    grid_names: list[str] = field(default_factory=list)
    grids: dict = field(default_factory=dict)   # name -> {"type": "float"|"vec3s", "class", "units"}
    file_origin: tuple = (0.0, 0.0, 0.0)        # lower corner of voxel (0,0,0)'s box, file axes (m)

    @property
    def sim_size(self) -> np.ndarray:
        return np.asarray(self.sim_cells, float) * self.voxel_size

    def file_cells(self) -> tuple:
        nx, ny, nz = self.sim_cells
        return (nx, nz, ny) if self.up_axis == "z" else (nx, ny, nz)


def _scene_value(manifest: dict, section: str, key: str, default=None):
    return (manifest.get("scene") or {}).get(section, {}).get(key, default)


def open_bake(directory) -> Bake:
    """Read the bake in ``directory`` (its ``manifest.json``); CacheError when there is none or it is empty."""
    directory = Path(directory).resolve()
    if directory.is_file() and directory.name == MANIFEST_NAME:
        directory = directory.parent
    manifest = read_manifest(directory)
    if manifest is None:
        raise CacheError(f"{directory}: no {MANIFEST_NAME} (not a bake directory; bake with `ember-bake bake "
                         f"SCENE --out {directory}`)")
    frames_info = complete_frames(directory, manifest)
    frames = sorted(int(f) for f in frames_info)
    if not frames:
        raise CacheError(f"{directory}: the bake has no complete frame yet")
    times = {int(f): float(v.get("time", 0.0)) for f, v in frames_info.items()}
    vdb_paths = {}
    template = manifest.get("vdb_template")
    for f in frames:
        rel = ((frames_info[str(f)].get("files") or {}).get("vdb") or {}).get("path")
        if rel is None and template:
            rel = paths.expand(template, f)
        if rel:
            full = directory / rel
            if full.exists():
                vdb_paths[f] = str(full)
    archive = manifest.get("embers_archive")
    archive_path = str(directory / archive) if archive and (directory / archive).exists() else None

    dimension = int(_scene_value(manifest, "scene", "dimension", 2))
    up_axis = str(_scene_value(manifest, "scene", "up_axis", "y"))
    ambient = float(_scene_value(manifest, "domain", "ambient_temperature", 300.0))
    grid_names: list[str] = []
    grids = {}
    file_origin = None
    if vdb_paths:
        import pyopenvdb

        first = vdb_paths[min(vdb_paths)]
        meta = pyopenvdb.readMetadata(first)
        up_axis = str(meta.get("up_axis", up_axis))
        dx = float(meta["voxel_size"])
        file_cells = tuple(int(c) for c in meta["cells"])
        cells = (file_cells[0], file_cells[2], file_cells[1]) if up_axis == "z" else file_cells
        origin = tuple(float(o) for o in meta["sim_origin"])
        file_origin = tuple(float(o) for o in meta.get("origin", origin))
        for grid in pyopenvdb.readAllGridMetadata(first):
            gmeta = dict(grid.metadata)
            grids[grid.name] = {"type": grid.valueTypeName, "class": grid.gridClass,
                                "units": str(gmeta.get("units", ""))}
        grid_names = list(grids)
    else:
        # no volumes: the domain from the resolved scene (origin unset: centred in x and z, ground at y = 0)
        size = [float(s) for s in _scene_value(manifest, "domain", "size", (2.0, 3.0, 0.0))]
        size = (size + [0.0])[:3]
        resolution = int(_scene_value(manifest, "domain", "resolution", 64))
        dx = max(size) / resolution
        if dimension == 2:
            size[2] = dx
        cells = tuple(max(1, int(round(s / dx))) for s in size)
        origin = _scene_value(manifest, "domain", "origin")
        if origin is None:
            origin = (-0.5 * size[0], 0.0, -0.5 * size[2])
        origin = tuple((list(map(float, origin)) + [-0.5 * dx])[:3])
    return Bake(directory=directory, manifest=manifest, name=str(manifest.get("scene_name", directory.name)),
                fps=float(manifest.get("fps", 24.0)), frame_start=int(manifest.get("frame_start", frames[0])),
                frames=frames, times=times, vdb_paths=vdb_paths, archive_path=archive_path, dimension=dimension,
                up_axis=up_axis, ambient_temperature=ambient, sim_origin=origin, sim_cells=tuple(cells),
                voxel_size=dx, grid_names=grid_names, grids=grids,
                file_origin=file_origin if file_origin is not None else _file_origin(origin, cells, dx, up_axis))


def _file_origin(origin, cells, dx, up_axis):
    if up_axis == "z":
        return (origin[0], -(origin[2] + cells[2] * dx), origin[1])
    return tuple(origin)


def grid_from_file(array: np.ndarray, up_axis: str) -> np.ndarray:
    """A file array (file axes) back in simulation axes: the inverse of ``io.axes.grid_to_file`` (scalars)."""
    if up_axis == "y":
        return array
    # file voxel (i, nz - 1 - k, j) holds simulation cell (i, j, k)
    return np.swapaxes(array, 1, 2)[:, :, ::-1]


def read_scalar_grid(path: str, name: str, bake: Bake) -> np.ndarray | None:
    """The dense ``(nx, ny, nz)`` values (simulation axes) of scalar grid ``name`` in ``path``; None if absent.
    Inactive voxels read as the grid's background."""
    import pyopenvdb

    try:
        grid = pyopenvdb.read(path, name)
    except (KeyError, LookupError, ValueError):
        return None
    except (OSError, RuntimeError) as error:
        raise CacheError(f"cannot read {path}: {error}") from error
    array = np.empty(bake.file_cells(), np.float32)
    array.fill(grid.background)
    grid.copyToArray(array, ijk=(0, 0, 0))
    return grid_from_file(array, bake.up_axis)


def relative_or_absolute(path: str, start: str) -> str:
    """``path`` relative to directory ``start`` (with forward slashes), or absolute when that is impossible."""
    try:
        return Path(os.path.relpath(path, start)).as_posix()
    except ValueError:  # another drive
        return Path(path).as_posix()
