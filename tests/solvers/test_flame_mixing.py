"""How the SPH flame's fuel meets the air (docs/flame.md): the non-premixed reaction (``flame.reaction:
oxygen_limited``: the fuel burns with the oxygen of the air's cells, never more, and the air's burnt fraction books
exactly the oxygen given) and the particles' turbulent random walk (``flame.dispersion``: the diffusion it gives,
its drift, its determinism)."""

import math

import numba
import numpy as np
import pytest

from ember_bake.constants import AIR_OXYGEN_MASS_FRACTION as Y_O2
from ember_bake.kernels.flame_reaction import limit_by_oxygen
from ember_bake.kernels.flame_step import disperse
from ember_bake.solvers.air import AirSolver
from ember_bake.solvers.flame import FlameSolver
from ember_bake.solvers.flame_sources import FuelSource

R = Y_O2 * 5.7  # kg O2 per kg fuel (the schema's stoichiometric ratio: 5.7 kg of air per kg of fuel)


def _limit(positions, mass, burnt, burnt_air, temperature, *, share=0.5, low_mach=False, dx=0.1, origin=(0, 0, 0)):
    n = len(mass)
    fuel = np.full(n, 0.5)
    particle_temperature = np.full(n, 900.0)
    flame = np.ones(n)
    before = burnt.copy()
    fraction = limit_by_oxygen(positions, mass, burnt, fuel, particle_temperature, flame, 1000.0, burnt_air,
                               temperature, float(origin[0]), float(origin[1]), float(origin[2]), dx,
                               1.2 * dx ** 3, 300.0, low_mach, R, Y_O2, share, np.empty(burnt_air.shape))
    kept = before - burnt
    # what is not burnt goes back to the particle, fuel and heat alike
    np.testing.assert_allclose(fuel, 0.5 + kept, rtol=0, atol=1e-15)
    np.testing.assert_allclose(particle_temperature, 900.0 - 1000.0 * kept, rtol=0, atol=1e-9)
    return fraction, flame


def test_a_starved_cell_gives_exactly_its_share_of_oxygen_and_no_more():
    cells, dx = (3, 3, 3), 0.125  # binary: the cell centre's weights are exactly 1 and 0
    positions = np.tile([1.5 * dx] * 3, (10, 1))  # all at the middle cell's centre
    mass = np.full(10, 1e-4)  # 1 g of fuel: far more than the cell's 0.5 g of oxygen can burn
    burnt = np.full(10, 0.3)
    burnt_air = np.full(cells, 0.25)
    fraction, flame = _limit(positions, mass, burnt, burnt_air, np.full(cells, 300.0), share=0.4, dx=dx)
    oxygen = 1.2 * dx ** 3 * Y_O2 * 0.75 * 0.4  # kg: the cell's unburnt oxygen, the step's share of it
    assert float(np.sum(mass * burnt)) * R == pytest.approx(oxygen, rel=1e-12)
    assert fraction == pytest.approx(oxygen / R / (10 * 1e-4 * 0.3), rel=1e-12)
    np.testing.assert_allclose(flame, fraction, rtol=1e-12)
    assert burnt_air[1, 1, 1] == pytest.approx(0.25 + 0.4 * 0.75, rel=1e-12)
    untouched = np.ones(cells, dtype=bool)
    untouched[1, 1, 1] = False
    assert np.all(burnt_air[untouched] == 0.25)


def test_with_oxygen_to_spare_everything_burns_and_the_burnt_fraction_books_it():
    cells, dx = (4, 4, 4), 0.1
    rng = np.random.default_rng(3)
    positions = rng.uniform(0.05, 0.35, (20, 3))
    mass = np.full(20, 1e-7)
    burnt = rng.uniform(0.0, 0.2, 20)
    burnt_air = np.zeros(cells)
    expected = burnt.copy()
    fraction, _ = _limit(positions, mass, burnt, burnt_air, np.full(cells, 300.0))
    assert fraction == 1.0
    np.testing.assert_array_equal(burnt, expected)
    given = float(np.sum(burnt_air)) * 1.2 * dx ** 3 * Y_O2
    assert given == pytest.approx(R * float(np.sum(mass * burnt)), rel=1e-12)


@pytest.mark.parametrize("low_mach", [False, True])
def test_no_cell_ever_gives_more_oxygen_than_it_holds(low_mach):
    cells, dx = (6, 5, 4), 0.05
    rng = np.random.default_rng(11)
    n = 400
    positions = rng.uniform(-0.02, 0.32, (n, 3)) * [1.0, 0.8, 0.65]  # some outside the grid: clamped weights
    mass = rng.uniform(0.5e-5, 2e-5, n)
    burnt = rng.uniform(0.0, 0.5, n)
    burnt_air = rng.uniform(0.0, 0.9, cells)
    temperature = rng.uniform(300.0, 1500.0, cells)
    before = burnt_air.copy()
    asked = float(np.sum(mass * burnt))
    fraction, _ = _limit(positions, mass, burnt, burnt_air, temperature, share=0.6, low_mach=low_mach, dx=dx)
    cell_air = 1.2 * dx ** 3 * (300.0 / temperature if low_mach else 1.0)
    given = (burnt_air - before) * cell_air * Y_O2  # kg O2 per cell
    assert np.all(given <= 0.6 * (1.0 - before) * cell_air * Y_O2 * (1 + 1e-12))
    assert np.all(burnt_air <= 1.0)
    assert 0.0 < fraction < 1.0  # this load is oxygen-starved in places
    assert float(given.sum()) == pytest.approx(R * float(np.sum(mass * burnt)), rel=1e-12)
    assert float(np.sum(mass * burnt)) == pytest.approx(fraction * asked, rel=1e-12)


def _closed_box_fire(reaction, burnt):
    dx, cells = 0.05, (8, 8, 8)
    walls = {side: "wall" for side in ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max")}
    air = AirSolver(cells=cells, dx=dx, origin=(-0.2, 0.0, -0.2), boundaries=walls, burnt_air=True,
                    scalar_advection="conservative", turbulence_model="constant", thermal_diffusivity=1e-3)
    air.burnt_air[...] = burnt
    source = FuelSource(shape="disk", center=(0.0, 0.02, 0.0), radius=0.1, heat_release_rate=30e3)
    flame = FlameSolver(dimension=3, sources=[source], air=air, particle_spacing=0.02, reaction=reaction)
    before = float(air.burnt_air.sum())
    for _ in range(40):  # 1 s
        dt = min(air.max_dt(), 0.025)
        flame.step(dt)
        air.step(dt)
    return flame, air, (float(air.burnt_air.sum()) - before) * air.air_density * dx ** 3 * Y_O2


def test_a_fire_in_a_closed_box_of_burnt_air_burns_only_the_oxygen_it_finds():
    """A 30 kW fire in a shut 0.4 m box whose air is nine tenths burnt already releases far less than the same
    premixed fire (whose gas brings its own air), and every joule released is booked as oxygen the air gave."""
    premixed, _, _ = _closed_box_fire("premixed", 0.9)
    flame, air, oxygen_given = _closed_box_fire("oxygen_limited", 0.9)
    assert flame.initial_fuel == 1.0  # the gas is the volatiles alone
    assert flame.heat_released < 0.5 * premixed.heat_released
    assert flame.heat_released > 0.01 * premixed.heat_released  # it does burn
    # the burnt fraction is carried as a mass fraction in flux form: its sum moves only by the q div u of the
    # flame's drag on the air before the projection, here a few parts in 1e4 of what was burnt
    assert oxygen_given * flame.heat_of_combustion / R == pytest.approx(flame.heat_released, rel=3e-3)


def _walk(positions, diffusivity, *, steps=1, dt=0.1, dimension=3, ids=None, dx=0.1):
    positions = positions.copy()
    ids = np.arange(positions.shape[0], dtype=np.uint64) if ids is None else ids
    for step in range(steps):
        disperse(positions, ids, diffusivity, 7, step, dt, 0.0, 0.0, 0.0, dx, dimension)
    return positions


@pytest.mark.parametrize("dimension", [2, 3])
def test_the_random_walk_spreads_as_diffusion_does(dimension):
    """In uniform D the walk's variance is 2 D t per axis (diffusion's), its mean zero; 2D leaves z alone."""
    n, d, steps, dt = 40000, 0.02, 10, 0.05
    start = np.full((n, 3), 1.0)
    end = _walk(start, np.full((20, 20, 20), d), steps=steps, dt=dt, dimension=dimension)
    moved = end - start
    expected = 2.0 * d * steps * dt
    for axis in range(dimension):
        assert moved[:, axis].var() == pytest.approx(expected, rel=0.04)  # 4 % is 5 standard errors
        assert abs(moved[:, axis].mean()) < 5 * math.sqrt(expected / n)
    if dimension == 2:
        assert np.all(moved[:, 2] == 0.0)


def test_the_walk_drifts_up_the_diffusivity_gradient():
    """Ito's drift grad D: where D grows along x the particles move that way on average by grad D dt (without
    it they would gather where D is small, and a well-mixed fuel would unmix)."""
    dx = 0.1
    x = (np.arange(20) + 0.5) * dx
    gradient = 0.02  # m/s: D = 0.01 + 0.02 x
    diffusivity = np.broadcast_to((0.01 + gradient * x)[:, None, None], (20, 20, 20)).copy()
    n, dt = 100000, 0.1
    moved = _walk(np.full((n, 3), 1.0), diffusivity, dt=dt) - 1.0
    spread = math.sqrt(2.0 * 0.03 * dt / n)
    assert abs(moved[:, 0].mean() - gradient * dt) < 5 * spread  # 2e-3 m against a 2.5e-4 m standard error
    assert abs(moved[:, 1].mean()) < 5 * spread


def test_the_walk_depends_on_each_particle_alone():
    """Its noise is keyed by the particle's id and the step: the same whatever the particles' order, and on one
    and two threads."""
    rng = np.random.default_rng(1)
    positions = rng.uniform(0.2, 1.8, (5000, 3))
    ids = rng.permutation(10 ** 6)[:5000].astype(np.uint64)
    diffusivity = rng.uniform(0.0, 0.03, (20, 20, 20))
    reference = _walk(positions, diffusivity, steps=3, ids=ids)
    order = rng.permutation(5000)
    shuffled = _walk(positions[order], diffusivity, steps=3, ids=ids[order])
    np.testing.assert_array_equal(shuffled, reference[order])
    previous = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        np.testing.assert_array_equal(_walk(positions, diffusivity, steps=3, ids=ids), reference)
    finally:
        numba.set_num_threads(previous)


def _mixing_fire():
    air = AirSolver(cells=(10, 14, 10), dx=0.05, origin=(-0.25, 0.0, -0.25), burnt_air=True, density_model="low_mach",
                    scalar_advection="conservative", turbulence_model="plume",
                    boundaries={"y_min": "wall", "x_min": "open", "x_max": "open", "y_max": "open",
                                "z_min": "open", "z_max": "open"})
    source = FuelSource(shape="cylinder", center=(0.0, 0.0, 0.0), radius=0.1, height=0.06, heat_release_rate=20e3,
                        emission="volume")
    flame = FlameSolver(dimension=3, sources=[source], air=air, particle_spacing=0.02, seed=4,
                        reaction="oxygen_limited", dispersion=True)
    return air, flame


def test_a_mixing_fire_resumes_bit_for_bit():
    def run(air, flame, steps):
        for _ in range(steps):
            flame.step(0.01)
            air.step(0.01)

    air_a, a = _mixing_fire()
    run(air_a, a, 30)
    air_b, b = _mixing_fire()
    run(air_b, b, 15)
    flame_state, air_state = b.state(), air_b.state()
    air_c, c = _mixing_fire()
    air_c.load_state(air_state)
    c.load_state(flame_state)
    run(air_c, c, 15)
    assert a.count > 50 and float(air_a.burnt_air.max()) > 0.1
    for name, value in a.state().items():
        np.testing.assert_array_equal(np.asarray(c.state()[name]), np.asarray(value), err_msg=name)
    for name in ("temperature", "burnt_air", "u"):
        np.testing.assert_array_equal(getattr(air_c, name), getattr(air_a, name), err_msg=name)


def test_a_non_premixed_particles_flame_is_its_burning_mixture():
    """The `flame` grid spreads a volatiles particle as the mixture it burns in: 1 + s times its volume, with the
    smoothing length of that volume (docs/flame.md, the flame grid); its fuel stays its own."""
    from ember_bake.solvers import coupling
    from ember_bake.solvers.air_interface import GridAir
    from ember_bake.solvers.flame import visible_flame_scale

    assert visible_flame_scale("premixed", 5.7) == 1.0
    scale = visible_flame_scale("oxygen_limited", 5.7)
    assert scale == pytest.approx(6.7)
    air = GridAir.at_rest((40, 40, 40), 0.01, (-0.2, -0.2, -0.2), 300.0)
    one = dict(air=air, positions=np.zeros((1, 3)), volume=np.array([1e-7]), flame=np.array([0.5]),
               fuel=np.array([1.0]), smoothing_length=0.02, dimension=3)
    own, mixture = coupling.splat_fields(**one), coupling.splat_fields(**one, flame_scale=scale)
    cell = 0.01 ** 3
    assert float(own["flame"].sum()) * cell == pytest.approx(0.5e-7, rel=1e-9)
    assert float(mixture["flame"].sum()) * cell == pytest.approx(scale * 0.5e-7, rel=1e-9)
    np.testing.assert_array_equal(mixture["fuel"], own["fuel"])
    _, _, z = np.meshgrid(*(np.arange(40) * 0.01 - 0.195,) * 3, indexing="ij")
    width = [math.sqrt(float((f["flame"] * z ** 2).sum() / f["flame"].sum())) for f in (own, mixture)]
    assert width[1] / width[0] == pytest.approx(scale ** (1 / 3), rel=0.05)  # h (1 + s)^(1/3)


def test_the_beds_mixing_time_is_set_by_its_footprint_not_by_q():
    """``mixing_length: bed``: tau_mix = C sqrt(D / g) with D the diameter of a disk as large as the sources'
    footprints (docs/flame.md, the mixing length), whatever their heat release rate; ``fire``: D* from Q."""
    from ember_bake.constants import GRAVITY
    from ember_bake.solvers.flame_sources import characteristic_diameter

    pile = FuelSource(shape="cylinder", center=(0.0, 0.0, 0.0), radius=0.25, height=0.15, heat_release_rate=50e3)
    bed = FlameSolver(dimension=3, sources=[pile], mixing_length="bed", mixing_time_factor=0.55)
    assert bed.mixing_time == pytest.approx(0.55 * math.sqrt(0.5 / GRAVITY), rel=1e-12)
    hotter = FuelSource(shape="cylinder", center=(0.0, 0.0, 0.0), radius=0.25, height=0.15, heat_release_rate=150e3)
    assert FlameSolver(dimension=3, sources=[hotter], mixing_length="bed",
                       mixing_time_factor=0.55).mixing_time == bed.mixing_time
    fire = FlameSolver(dimension=3, sources=[hotter], mixing_time_factor=0.55)
    assert fire.mixing_time == pytest.approx(0.55 * math.sqrt(characteristic_diameter(150e3, 3) / GRAVITY))
    logs = [FuelSource(shape="box", center=(x, 0.05, 0.0), size=(0.2, 0.1, 0.6), heat_release_rate=20e3)
            for x in (-0.2, 0.2)]
    two = FlameSolver(dimension=3, sources=logs, mixing_length="bed", mixing_time_factor=1.0)
    assert two.mixing_time == pytest.approx(math.sqrt(math.sqrt(4 * 0.24 / math.pi) / GRAVITY), rel=1e-12)
    line = FlameSolver(dimension=2, sources=logs, mixing_length="bed", mixing_time_factor=1.0)
    assert line.mixing_time == pytest.approx(math.sqrt(0.4 / GRAVITY), rel=1e-12)  # 2D: the widths, 0.2 + 0.2 m
