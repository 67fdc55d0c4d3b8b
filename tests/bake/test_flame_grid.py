"""The `flame` grid: in the default output, read back with pyopenvdb, 0..1, lit over the source and dark far from
it, for both flame models; `density` joins it where the air carries smoke; Blender's reader names what the
volumes hold."""
import json
import textwrap

import numpy as np
import pyopenvdb
import pytest

from ember_bake.bake import Baker
from ember_bake.dcc.blender.reader import read_bake
from ember_bake.scene import load_scene
from ember_bake.solvers.air import FLAME_TEMPERATURE_RISE

# No output.grids: the default list (temperature, vel, flame, density).
PRESCRIBED = textwrap.dedent("""\
    scene: {name: flame-none, dimension: 2, frame_start: 1, frame_end: 2, seed: 5, fps: 24, preroll: 0.5}
    domain: {size: [1.0, 1.5], resolution: 24}
    air: {model: grid}
    flame:
      sources: [{shape: box, center: [0.0, 0.05], size: [0.3, 0.1], heat_release_rate: 85.7 kW}]  # 60 kW convective
    embers: {model: none}
    """)
SPH = textwrap.dedent("""\
    scene: {name: flame-sph, dimension: 2, frame_start: 1, frame_end: 2, seed: 3, fps: 24, preroll: 0.1}
    domain: {size: [0.8, 1.2], resolution: 16}
    air: {model: grid}
    flame:
      model: sph
      particle_spacing: 0.02
      sources: [{shape: disk, center: [0.0, 0.0], radius: 0.1, heat_release_rate: 20 kW}]
    embers: {model: none}
    """)


def bake(tmp_path, text, *overrides):
    path = tmp_path / "scene.yaml"
    path.write_text(text)
    scene = load_scene(path, overrides=list(overrides))
    Baker(scene, out_dir=tmp_path / "bake").run()
    return tmp_path / "bake", scene


def read_grid(path, name):
    """A grid as pyopenvdb reads it: the grid, and its dense array (inactive voxels read as the background)."""
    grid = pyopenvdb.read(str(path), name)
    cells = tuple(int(c) for c in pyopenvdb.readMetadata(str(path))["cells"])
    array = np.full(cells, grid.background, dtype=np.float32)
    grid.copyToArray(array, ijk=(0, 0, 0))
    return grid, array


def cell_of(scene, x, y):
    grid = scene.grid
    return int((x - grid.origin[0]) / grid.dx), int((y - grid.origin[1]) / grid.dx)


@pytest.fixture(scope="module")
def prescribed(tmp_path_factory):
    return bake(tmp_path_factory.mktemp("prescribed"), PRESCRIBED)


def test_the_default_grids_carry_a_flame_grid(prescribed):
    out, scene = prescribed
    assert scene.output.grids == ("temperature", "vel", "flame", "density")
    path = out / "vdb/fire.0002.vdb"
    assert sorted(grid.name for grid in pyopenvdb.readAllGridMetadata(str(path))) == ["flame", "temperature", "vel"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["vdb_grids"] == ["temperature", "vel", "flame"]  # no smoke: no density
    grid, _ = read_grid(path, "flame")
    assert grid.gridClass == "fog volume" and grid.background == 0.0 and dict(grid.metadata)["units"] == "1"


def test_the_prescribed_flame_is_the_burning_source_and_the_gas_above_the_flame_temperature(prescribed):
    out, scene = prescribed
    path = out / "vdb/fire.0002.vdb"
    _, flame = read_grid(path, "flame")
    _, temperature = read_grid(path, "temperature")
    flame, temperature = flame[:, :, 0], temperature[:, :, 0]
    assert flame.min() == 0.0 and flame.max() == 1.0
    i, j = cell_of(scene, 0.0, 0.02)  # inside the fuel bed (the box's lowest cells)
    assert flame[i, j] == 1.0
    top_i, top_j = cell_of(scene, -0.45, 1.45)
    assert flame[top_i, top_j] == 0.0 and flame[:, -6:].max() == 0.0  # far above: nothing burns
    assert flame[:3].max() == 0.0 and flame[-3:].max() == 0.0  # far to the sides
    # hot gas above the flame temperature (ambient + 300 K) ramps up to 1 at the source's 1200 K ...
    ambient = scene.domain.ambient_temperature
    edge = ambient + FLAME_TEMPERATURE_RISE
    assert edge == 600.0
    above = temperature > edge
    ramp = np.clip((temperature - edge) / (1200.0 - edge), 0.0, 1.0)
    np.testing.assert_allclose(flame[above], np.maximum(ramp[above], flame[above]), rtol=0, atol=1e-6)
    assert np.any((flame > 0.0) & (flame < 1.0) & above)  # the ramp, not only the source's cells
    # ... and hot clear air below it is not flame: the renderer sees a flame distinct from the plume
    clear = (temperature > ambient + 50.0) & (temperature < edge)
    source_cells = np.zeros_like(flame, dtype=bool)
    source_cells[cell_of(scene, -0.15, 0.0)[0]:cell_of(scene, 0.15, 0.0)[0] + 1, :2] = True
    assert np.count_nonzero(clear & ~source_cells) > 5 and flame[clear & ~source_cells].max() == 0.0


def test_visible_temperature_moves_the_flame_edge(prescribed, tmp_path):
    out, _ = prescribed
    lower, _ = bake(tmp_path, PRESCRIBED, "flame.visible_temperature=450")
    _, default = read_grid(out / "vdb/fire.0002.vdb", "flame")
    _, wider = read_grid(lower / "vdb/fire.0002.vdb", "flame")
    assert np.count_nonzero(wider) > np.count_nonzero(default) and np.all(wider >= default)


def test_smoke_adds_the_density_grid(tmp_path):
    out, _ = bake(tmp_path, PRESCRIBED, "air.smoke=true", "scene.preroll=0.1")
    assert json.loads((out / "manifest.json").read_text())["vdb_grids"] == ["temperature", "vel", "flame",
                                                                              "density"]
    grid, density = read_grid(out / "vdb/fire.0002.vdb", "density")
    assert grid.gridClass == "fog volume" and density.max() > 0.0


def test_the_sph_flame_grid_is_its_particles_flame_splatted(tmp_path):
    out, scene = bake(tmp_path, SPH)
    path = out / "vdb/fire.0002.vdb"
    assert "flame" in [grid.name for grid in pyopenvdb.readAllGridMetadata(str(path))]
    grid, flame = read_grid(path, "flame")
    flame = flame[:, :, 0]
    assert grid.gridClass == "fog volume"
    assert flame.min() >= 0.0 and flame.max() <= 1.0
    i, j = cell_of(scene, 0.0, 0.05)
    assert flame[i - 1:i + 2, j:j + 3].max() > 0.1  # the burning gas over the disk
    assert flame[:, -4:].max() == 0.0 and flame[:2].max() == 0.0 and flame[-2:].max() == 0.0  # far away: none


def test_blender_reads_the_grids_the_volumes_hold(prescribed, tmp_path):
    out, _ = prescribed
    bake_info = read_bake(out / "manifest.json")
    assert bake_info["grids"] == ["temperature", "vel", "flame"] and bake_info["velocity_grid"] == "vel"
    blender, _ = bake(tmp_path, PRESCRIBED, "output.profile=blender", "scene.preroll=0")
    bake_info = read_bake(blender / "manifest.json")
    assert sorted(bake_info["grids"]) == ["flame", "temperature", "velocity"]
    assert bake_info["velocity_grid"] == "velocity"
    # a manifest of a bake that did not record them: the names asked for, vel renamed for Blender
    manifest = json.loads((blender / "manifest.json").read_text())
    del manifest["vdb_grids"]
    (blender / "manifest.json").write_text(json.dumps(manifest))
    assert read_bake(blender / "manifest.json")["grids"] == ["temperature", "velocity", "flame", "density"]
    assert read_bake(blender / "manifest.json")["velocity_grid"] == "velocity"
