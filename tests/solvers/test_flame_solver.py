"""The SPH flame solver standalone: emission, reaction, buoyancy, dt independence, bitwise resume."""
import math
from types import SimpleNamespace

import numba
import numpy as np
import pytest

from ember_bake.errors import SceneError
from ember_bake.kernels.flame_reaction import react
from ember_bake.scene.schema import Context, resolve_section
from ember_bake.scene.sections.flame import FLAME
from ember_bake.solvers.air_interface import GridAir
from ember_bake.solvers.flame import FlameSolver
from ember_bake.solvers.flame_emission import EMISSION_BLOCK
from ember_bake.solvers.flame_sources import FuelSource, sample_surface, surface_area


@pytest.mark.parametrize("dimension", [2, 3])
@pytest.mark.parametrize("shape", ["disk", "box", "cylinder", "sphere"])
def test_emitted_fuel_matches_heat_release_rate(dimension, shape):
    """Fuel mass emitted over 0.5 s times the heat of combustion is Q * 0.5 s (to one particle)."""
    q = 30e3
    source = FuelSource(shape=shape, center=(0.1, 0.2, -0.1), size=(0.3, 0.1, 0.2), radius=0.1, height=0.15,
                        heat_release_rate=q)
    # no dynamics: the particles only age (tiny sound speed, no buoyancy/exchange)
    flame = FlameSolver(dimension=dimension, sources=[source], particle_spacing=0.03, ignition_temperature=5000.0,
                        buoyancy=0.0, drag_time=0.0, heat_exchange_time=0.0, pre_exponential=0.0,
                        sound_speed=1e-3, max_substeps=1000)
    for _ in range(10):
        flame.step(0.05)
    fuel_energy = flame.count * flame.particle_mass * flame.initial_fuel * flame.heat_of_combustion
    assert abs(fuel_energy - q * 0.5) <= flame.particle_mass * flame.initial_fuel * flame.heat_of_combustion
    assert flame.count > 20
    assert np.all(np.diff(flame.ids.astype(np.int64)) != 0)
    assert len(set(flame.ids.tolist())) == flame.count
    if dimension == 2:
        assert np.all(flame.positions[:, 2] == 0.0)


@pytest.mark.parametrize("dimension", [2, 3])
def test_surface_samples_lie_on_the_surface(dimension):
    rng = np.random.default_rng(0)
    c = np.array([0.1, 0.2, -0.1 if dimension == 3 else 0.0])
    cases = {
        "disk": (FuelSource(shape="disk", center=tuple(c), radius=0.2), 2 * 0.2 if dimension == 2 else math.pi * 0.04),
        "sphere": (FuelSource(shape="sphere", center=tuple(c), radius=0.2),
                   2 * math.pi * 0.2 if dimension == 2 else 4 * math.pi * 0.04),
        "box": (FuelSource(shape="box", center=tuple(c), size=(0.4, 0.2, 0.3)),
                0.4 + 2 * 0.2 if dimension == 2 else 0.4 * 0.3 + 2 * 0.2 * 0.3 + 2 * 0.4 * 0.2),
        "cylinder": (FuelSource(shape="cylinder", center=tuple(c), radius=0.2, height=0.3),
                     0.4 + 2 * 0.3 if dimension == 2 else math.pi * 0.04 + 2 * math.pi * 0.2 * 0.3),
    }
    for shape, (source, area) in cases.items():
        assert surface_area(source, dimension) == pytest.approx(area, rel=1e-12), shape
        points, normals = sample_surface(source, 2000, rng, dimension)
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, rtol=1e-12)
        rel = points - c
        if dimension == 2:
            assert np.all(points[:, 2] == 0.0) and np.all(normals[:, 2] == 0.0)
        if shape == "sphere":
            np.testing.assert_allclose(np.linalg.norm(rel, axis=1), 0.2, rtol=1e-12)
            np.testing.assert_allclose(rel / 0.2, normals, atol=1e-12)
        elif shape == "disk":
            assert np.all(rel[:, 1] == 0.0) and np.all(normals[:, 1] == 1.0)
            assert np.all(np.linalg.norm(rel[:, [0, 2]], axis=1) <= 0.2 + 1e-12)
        elif shape == "box":
            half = np.array([0.2, 0.1, 0.15])[:dimension]
            on_face = np.isclose(np.abs(rel[:, :dimension]), half).any(axis=1)
            assert np.all(on_face) and np.all(np.abs(rel[:, :dimension]) <= half + 1e-12)
            assert np.all(normals[:, 1] >= 0.0)  # the bottom is shut
        else:
            assert np.all(rel[:, 1] >= -1e-12) and np.all(rel[:, 1] <= 0.3 + 1e-12)
        # outward: the normal points away from the shape's middle
        middle = c + (np.array([0, 0.15, 0]) if shape == "cylinder" else 0.0)
        assert np.all(np.sum((points - middle) * normals, axis=1) >= -1e-12)


@pytest.mark.parametrize("dimension", [2, 3])
def test_volume_emission_fills_the_fuel_bed_uniformly_and_leaves_upward(dimension):
    """emission: volume (a porous pile): points inside the shape, uniform by volume (the share in the lower
    half of a box's height and in the inner half of a cylinder's radius within 4 sigma of 1/2 and (1/2)^d/..),
    normals up; the area is the cross-section the gas leaves through; a disk has no volume."""
    rng = np.random.default_rng(3)
    n = 20000
    c = np.array([0.1, 0.2, -0.1 if dimension == 3 else 0.0])
    sigma = 4.0 * math.sqrt(0.25 / n)
    box = FuelSource(shape="box", center=tuple(c), size=(0.4, 0.2, 0.3), emission="volume")
    assert surface_area(box, dimension) == pytest.approx(0.4 if dimension == 2 else 0.4 * 0.3, rel=1e-12)
    points, normals = sample_surface(box, n, rng, dimension)
    rel = points - c
    half = np.array([0.2, 0.1, 0.15])[:dimension]
    assert np.all(np.abs(rel[:, :dimension]) <= half + 1e-12)
    assert abs(np.mean(rel[:, 1] < 0.0) - 0.5) < sigma
    assert np.all(normals == (0.0, 1.0, 0.0))
    cylinder = FuelSource(shape="cylinder", center=tuple(c), radius=0.2, height=0.3, emission="volume")
    assert surface_area(cylinder, dimension) == pytest.approx(0.4 if dimension == 2 else math.pi * 0.04, rel=1e-12)
    points, _ = sample_surface(cylinder, n, rng, dimension)
    rel = points - c
    radial = np.abs(rel[:, 0]) if dimension == 2 else np.linalg.norm(rel[:, [0, 2]], axis=1)
    assert np.all(radial <= 0.2 + 1e-12) and np.all((rel[:, 1] >= 0.0) & (rel[:, 1] <= 0.3))
    inner = 0.5 if dimension == 2 else 0.25  # the inner half radius holds half the width, a quarter of the area
    assert abs(np.mean(radial < 0.1) - inner) < sigma
    sphere = FuelSource(shape="sphere", center=tuple(c), radius=0.2, emission="volume")
    points, _ = sample_surface(sphere, n, rng, dimension)
    distance = np.linalg.norm(points - c, axis=1)
    assert np.all(distance <= 0.2 + 1e-12) and abs(np.mean(distance < 0.1) - 0.5 ** dimension) < sigma
    if dimension == 2:
        assert np.all(points[:, 2] == 0.0)
    with pytest.raises(SceneError, match="volume"):
        surface_area(FuelSource(shape="disk", radius=0.2, emission="volume"), dimension)


def test_the_scene_refuses_volume_emission_from_a_disk(tmp_path):
    from ember_bake.scene import load_scene

    path = tmp_path / "s.yaml"
    path.write_text("scene: {dimension: 3}\nflame:\n  model: sph\n  sources: [{shape: disk, emission: volume}]\n")
    with pytest.raises(SceneError, match=r"flame\.sources\[0\]\.emission"):
        load_scene(path)


def test_emission_does_not_depend_on_dt():
    source = FuelSource(shape="disk", center=(0, 0.1, 0), radius=0.1, heat_release_rate=20e3)
    kwargs = dict(dimension=3, sources=[source], seed=4, ignition_temperature=5000.0, pre_exponential=0.0,
                  sound_speed=1e-3, buoyancy=0.0, drag_time=0.0, heat_exchange_time=0.0, max_substeps=1000)
    a, b = FlameSolver(**kwargs), FlameSolver(**kwargs)
    for _ in range(30):
        a.step(0.01)
    for dt in [0.0037, 0.011, 0.0213] * 10:
        b.step(min(dt, 0.3 - b.time))
        if b.time >= 0.3:
            break
    assert b.time == pytest.approx(0.3, abs=1e-12)
    assert a.count == b.count and a.count > 50
    order_a, order_b = np.argsort(a.ids), np.argsort(b.ids)
    np.testing.assert_array_equal(a.ids[order_a], b.ids[order_b])
    birth_a = a.time - a.age[order_a]
    birth_b = b.time - b.age[order_b]
    np.testing.assert_allclose(birth_a, birth_b, atol=1e-12)
    assert birth_a.min() >= 0.0 and birth_a.max() < 0.3


def test_reaction_rate_law_and_heat():
    t_ign, a, ta = 600.0, 20.0, 1000.0
    # constant temperature (no heating): exact exponential decay, whatever the step
    for steps in (1, 7, 50):
        temperature = np.array([900.0, 500.0])
        fuel = np.array([0.15, 0.15])
        flame, burnt = np.empty(2), np.empty(2)
        for _ in range(steps):
            react(temperature, fuel, 0.2 / steps, a, ta, t_ign, 0.0, 1.0, flame, burnt)
        k = a * math.exp(-ta / 900.0)
        assert fuel[0] == pytest.approx(0.15 * math.exp(-k * 0.2), rel=1e-12)
        assert fuel[1] == 0.15 and flame[1] == 0.0  # below ignition: nothing
    # with heating: energy conserved, burns out toward the adiabatic temperature
    temperature, fuel = np.array([650.0]), np.array([0.15])
    flame, burnt = np.empty(1), np.empty(1)
    total = 0.0
    for _ in range(2000):
        react(temperature, fuel, 1e-3, a, ta, t_ign, 8750.0, 1.0, flame, burnt)
        total += burnt[0]
    assert temperature[0] == pytest.approx(650.0 + 8750.0 * total, rel=1e-12)
    assert fuel[0] < 1e-6 and temperature[0] == pytest.approx(650.0 + 8750.0 * 0.15, rel=1e-5)

    # lit (fuel below the emitted Y0) below ignition: burns on at its rate; unlit (Y0 exactly) below it: nothing
    temperature, fuel = np.array([450.0, 450.0]), np.array([0.1499, 0.15])
    flame, burnt = np.empty(2), np.empty(2)
    react(temperature, fuel, 0.1, a, ta, t_ign, 0.0, 1.0, flame, burnt, 0.0, 0.15)
    assert fuel[0] == pytest.approx(0.1499 * math.exp(-a * math.exp(-ta / 450.0) * 0.1), rel=1e-12)
    assert fuel[1] == 0.15 and burnt[1] == 0.0


def test_a_steady_flame_gives_the_air_the_convective_heat_release_rate():
    """All the fuel burns, and the air receives (1 - chi_r) Q: the emitted gas's own heat (at T_e) is part of
    Q, not added to it. The gas is cooled by an ambient reservoir (no grid), so what leaves the particles is
    exactly what an air grid would receive."""
    q = 20e3
    source = FuelSource(shape="disk", center=(0, 0.05, 0), radius=0.15, heat_release_rate=q)
    flame = FlameSolver(dimension=3, sources=[source], particle_spacing=0.03, heat_exchange_time=0.05,
                        radiative_fraction=0.3)
    for _ in range(40):
        flame.step(0.05)  # 2 s: past a particle's burning time (a few tau_mix, ~0.25 s each)
    lost_before, particles_before = flame.heat_lost, flame.heat_on_particles()
    for _ in range(20):
        flame.step(0.05)
    rate = (flame.heat_lost - lost_before + flame.heat_on_particles() - particles_before) / 1.0
    assert rate == pytest.approx(0.7 * q, rel=0.05)  # a flame that left fuel unburnt, or added T_e's heat, fails
    unburnt = float(np.sum(flame.mass * flame.fuel)) / (flame.count * flame.particle_mass * flame.initial_fuel)
    assert unburnt < 0.5  # the old particles have burnt out (the young ones hold the rest)
    assert abs(flame.heat_balance()) <= 1e-9 * flame.heat_released


def test_isolated_hot_particle_rises_with_buoyancy_and_burns():
    source = FuelSource(shape="disk", center=(0, 0, 0), radius=0.05, heat_release_rate=0.0)
    flame = FlameSolver(dimension=3, sources=[source], drag_time=0.0, heat_exchange_time=0.0,
                        ambient_temperature=300.0, heat_transfer="exchange")  # a particle with its own heat
    flame.positions = np.zeros((1, 3))
    flame.velocities = np.zeros((1, 3))
    flame.mass = np.array([flame.particle_mass])
    flame.temperature = np.array([1500.0])
    flame.fuel = np.array([0.0])
    flame.age = np.zeros(1)
    flame.ids = np.zeros(1, dtype=np.uint64)
    flame.flame = np.zeros(1)
    flame.density = np.ones(1)
    for _ in range(10):
        flame.step(1e-3)
    assert flame.velocities[0, 1] == pytest.approx(9.81 * (1500 - 300) / 1500 * 0.01, rel=1e-9)
    assert flame.velocities[0, 0] == 0.0 and flame.velocities[0, 2] == 0.0


def _windy_air():
    from ember_bake.kernels.staggered import face_shapes

    cells, dx = (16, 24, 1), 0.025
    u, v, w = (np.zeros(s) for s in face_shapes(cells))
    u += 0.3
    return GridAir(u=u, v=v, w=w, temperature=np.full(cells, 300.0), origin=(-0.2, 0.0, -dx / 2), dx=dx,
                   air_density=1.2)


def test_resume_is_bitwise():
    source = FuelSource(shape="box", center=(0, 0.06, 0), size=(0.15, 0.04, 0.1), heat_release_rate=40e3)

    def make(air):
        return FlameSolver(dimension=2, sources=[source], air=air, seed=8, max_age=0.05)

    air_a = _windy_air()
    a = make(air_a)
    for _ in range(60):
        a.step(1.5e-3)
    assert a.stats()["removed"] > 0
    air_b = _windy_air()
    b = make(air_b)
    for _ in range(30):
        b.step(1.5e-3)
    saved = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in b.state().items()}
    air_saved = {k: getattr(air_b, k).copy() for k in ("u", "v", "w", "temperature")}
    air_c = _windy_air()
    for k, v in air_saved.items():
        getattr(air_c, k)[...] = v
    c = make(air_c)
    c.load_state(saved)
    for _ in range(30):
        c.step(1.5e-3)
    assert a.count > 10
    for name, value in a.state().items():
        np.testing.assert_array_equal(np.asarray(c.state()[name]), np.asarray(value), err_msg=name)
    np.testing.assert_array_equal(air_a.temperature, air_c.temperature)
    np.testing.assert_array_equal(air_a.u, air_c.u)


def _hot_block(air, side=20, spacing=0.02, seed=3):
    """A 3D FlameSolver holding side^3 burning particles on a jittered lattice, nothing to emit."""
    rng = np.random.default_rng(seed)
    axis = (np.arange(side) - (side - 1) / 2) * spacing
    positions = np.stack([m.ravel() for m in np.meshgrid(axis, axis + 0.3, axis, indexing="ij")], axis=1)
    positions += rng.uniform(-0.1, 0.1, positions.shape) * spacing
    n = positions.shape[0]
    flame = FlameSolver(dimension=3, air=air, particle_spacing=spacing, max_age=1e9)
    temperature = rng.uniform(900.0, 1600.0, n)
    flame.load_state({
        "positions": positions, "velocities": rng.normal(scale=0.2, size=(n, 3)),
        "mass": np.full(n, flame.rest_density(1500.0) * spacing ** 3), "temperature": temperature,
        "fuel": np.full(n, 0.5 * flame.initial_fuel), "age": np.zeros(n), "ids": np.arange(n, dtype=np.uint64),
        "flame": np.zeros(n), "density": np.ones(n), "time": 0.0, "next_id": n, "max_acceleration": 9.81,
        "heat_emitted": 0.0, "heat_released": 0.0, "heat_radiated": 0.0, "heat_to_grid": 0.0, "heat_lost": 0.0,
        "momentum_to_grid": np.zeros(3)})
    return flame


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs NUMBA_NUM_THREADS >= 2")
def test_steps_are_bitwise_identical_on_one_and_two_threads():
    """Enough particles (8000 > PARALLEL_MIN) for the parallel pair passes, coupled to a feedback grid."""
    from ember_bake.kernels.sph import PARALLEL_MIN
    from ember_bake.kernels.staggered import face_shapes

    runs = []
    previous = numba.get_num_threads()
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            cells, dx = (16, 24, 16), 0.04
            u, v, w = (np.zeros(s) for s in face_shapes(cells))
            air = GridAir(u=u, v=v, w=w, temperature=np.full(cells, 300.0), origin=(-0.32, 0.0, -0.32), dx=dx,
                          air_density=1.2)
            flame = _hot_block(air)
            assert flame.count > PARALLEL_MIN
            for _ in range(4):
                flame.step(flame.stable_dt())
            runs.append((flame.state(), air))
    finally:
        numba.set_num_threads(previous)
    (a, air_a), (b, air_b) = runs
    for name, value in a.items():
        np.testing.assert_array_equal(np.asarray(b[name]), np.asarray(value), err_msg=name)
    for name in ("u", "v", "w", "temperature"):
        np.testing.assert_array_equal(getattr(air_b, name), getattr(air_a, name), err_msg=name)
    assert a["heat_to_grid"] != 0.0 and np.any(a["velocities"] != 0.0)


def test_step_subcycles_within_max_dt_and_reports_stats():
    source = FuelSource(shape="disk", center=(0, 0.05, 0), radius=0.1, heat_release_rate=20e3)
    flame = FlameSolver(dimension=2, sources=[source], air=_windy_air(), max_substeps=3)
    assert 0.0 < flame.stable_dt() < flame.max_dt() == pytest.approx(3 * flame.stable_dt())
    flame.step(0.01)
    # the default lets the air step hold many SPH substeps, but no more than a particle's crossing of a cell
    fast = FlameSolver(dimension=2, sources=[source], air=_windy_air())
    fast.step(0.01)
    vmax = np.sqrt((fast.velocities ** 2).sum(axis=1).max())
    assert fast.max_dt() == pytest.approx(min(64 * fast.stable_dt(), 0.025 / vmax))
    assert fast.max_dt() > 10 * fast.stable_dt()
    stats = flame.stats()
    assert stats["substeps"] >= math.ceil(0.01 / flame.max_dt() * 3) - 1
    assert flame.time == 0.01
    assert stats["emitted"] == flame.count > 0
    points = flame.points()
    assert points["P"].shape == (flame.count, 3) and points["ids"].dtype == np.uint64
    for key in ("velocities", "widths", "temperature", "fuel", "flame", "age", "density"):
        assert points[key].shape[0] == flame.count
    fields = flame.output_fields(["flame", "fuel", "temperature"])
    assert set(fields) == {"flame", "fuel"} and fields["flame"].shape == (16, 24, 1)
    assert flame.stats()["substeps"] == 0.0


def test_bad_input_raises_scene_errors():
    with pytest.raises(SceneError):
        FlameSolver(sources=[FuelSource(shape="torus")])
    with pytest.raises(SceneError):
        FlameSolver(particle_spacing=-0.01)
    with pytest.raises(SceneError):
        FlameSolver(dimension=3, sources=[FuelSource(shape="box", size=(0.0, 0.0, 0.0))])
    with pytest.raises(SceneError):
        FlameSolver(radiative_fraction=1.0)


def test_from_scene_reads_the_flame_section():
    context = Context(dimension=2)
    section = resolve_section(FLAME, {"model": "sph", "particle_spacing": "8 mm", "sources": [
        {"shape": "box", "center": [0.0, 0.1], "size": [0.3, 0.1], "heat_release_rate": "40 kW"}]}, "flame", context)
    assert not context.problems
    scene = SimpleNamespace(flame=section, dimension=2, seed=3,
                            domain=SimpleNamespace(ambient_temperature=290.0))
    flame = FlameSolver.from_scene(scene)
    assert flame.particle_spacing == 0.008 and flame.ambient_temperature == 290.0
    assert flame.sources[0].center == (0.0, 0.1, 0.0)
    mixture = 40e3 / flame.heat_of_combustion * (1 + flame.stoichiometric_ratio)
    assert flame.emission_rates()[0] == pytest.approx(mixture / flame.particle_mass, rel=1e-12)
    assert EMISSION_BLOCK > 0
