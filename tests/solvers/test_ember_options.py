"""Optional physics: physical cooling, burning, contacts, spin, dispersion, drag shapes."""
import math

import numpy as np
import pytest

from ember_bake.kernels import embers as K
from ember_bake.kernels import staggered
from ember_bake.solvers.embers import EmberSolver

G = 9.81
MU = 2.1e-5
SIGMA = 5.670374419e-8


class Air:
    def __init__(self, u, v, w, origin=(0.0, 0.0, 0.0), dx=1.0, temperature=None):
        self.u, self.v, self.w, self.origin, self.dx = u, v, w, origin, dx
        if temperature is not None:
            self.temperature = temperature


def uniform_air(wind=(0.0, 0.0, 0.0), temperature=None):
    t = None if temperature is None else np.full((1, 1, 1), float(temperature))
    return Air(*(np.full((1, 1, 1), float(c)) for c in wind), temperature=t)


def terminal_speed(cd, diameter, rho_p=500.0, rho_a=1.0, mu=MU):
    area, volume = math.pi * diameter ** 2 / 4.0, math.pi * diameter ** 3 / 6.0
    lo, hi = 1e-9, 1e3
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        balance = 0.5 * cd(rho_a * mid * diameter / mu) * rho_a * area * mid ** 2 - (rho_p - rho_a) * volume * G
        lo, hi = (mid, hi) if balance < 0.0 else (lo, mid)
    return lo


def sphere_cd(reynolds):
    return 24.0 * (1.0 + 0.15 * reynolds ** 0.687) / reynolds if reynolds <= 1000.0 else 0.44


def run(solver, t_end, dt):
    while solver.time < t_end - 1e-12:
        solver.step(min(dt, t_end - solver.time))
    return solver.points()


@pytest.mark.parametrize("dt", [1e-3, 5e-2])
def test_physical_cooling_against_an_independent_integration(dt):
    """An ember at its terminal speed (constant Re): m c dT/dt = -S [h (T - T_s) + eps sigma (T^4 - T_s^4)]."""
    d, rho, c, eps, k_air, pr = 1e-2, 500.0, 1100.0, 0.9, 0.03, 0.7
    v_t = terminal_speed(sphere_cd, d)
    reynolds = v_t * d / MU
    h = (2.0 + 0.6 * math.sqrt(reynolds) * pr ** (1 / 3)) * k_air / d
    solver = EmberSolver(air=uniform_air(), dt=dt, drag_density="air", cooling="physical", diameter=d,
                         extinction_temperature=305.0,
                         explicit=[{"position": (0, 0, 0), "temperature": 1150.0, "velocity": (0, -v_t, 0)}])

    def rate(t):
        return -6.0 / (rho * d * c) * (h * (t - 300.0) + eps * SIGMA * (t ** 4 - 300.0 ** 4))

    temperature, t = 1150.0, 0.0
    for target in (0.1, 0.3, 0.6, 1.2):
        while t < target - 1e-12:  # RK4 at 1 ms
            step = min(1e-3, target - t)
            k1 = rate(temperature)
            k2 = rate(temperature + 0.5 * step * k1)
            k3 = rate(temperature + 0.5 * step * k2)
            k4 = rate(temperature + step * k3)
            temperature += step / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += step
        measured = run(solver, target, dt)["temperature"][0]
        tolerance = 0.002 if dt <= 1e-3 else 0.03
        assert measured - 300.0 == pytest.approx(temperature - 300.0, rel=tolerance), target
        assert measured > 300.0


def test_physical_cooling_is_stable_at_any_step():
    """A 0.1 mm ember cools in ~ms; a 0.1 s step must land between T_s and its start, never below T_s."""
    solver = EmberSolver(air=uniform_air(), dt=0.1, drag_density="air", cooling="physical", diameter=1e-4,
                         extinction_temperature=301.0, surrounding_temperature=300.0,
                         explicit=[{"position": (0, 0, 0), "temperature": 1200.0}])
    temperatures = []
    for _ in range(3):
        solver.step(0.1)
        points = solver.points()
        temperatures.extend(points["temperature"].tolist())
    assert all(300.0 <= t < 1200.0 for t in temperatures)
    assert np.all(np.diff(temperatures) <= 0.0)


def test_convection_towards_the_local_air_temperature():
    """Held in hot air (1400 K) an ember heats up towards it; with convect_to=surroundings it cools."""
    hot = uniform_air(temperature=1400.0)
    kwargs = dict(dt=1e-2, drag_density="air", cooling="physical", diameter=1e-3, emissivity=0.0,
                  explicit=[{"position": (0, 0, 0), "temperature": 1150.0}])
    heated = run(EmberSolver(air=hot, convect_to_air=True, **kwargs), 2.0, 1e-2)["temperature"][0]
    cooled = run(EmberSolver(air=hot, convect_to_air=False, **kwargs), 0.2, 1e-2)["temperature"]
    assert heated == pytest.approx(1400.0, abs=5.0)
    assert cooled.size == 0 or cooled[0] < 1150.0


def test_burning_follows_the_d2_law_and_burns_out():
    """Viscous air (Re ~ 1e-4): d^2 = d0^2 - K0 t; removed as burnt out below 0.2 d0."""
    d0, k0 = 1e-3, 1e-7
    solver = EmberSolver(air=uniform_air(), dt=1e-2, drag_density="air", air_viscosity=1.0, diameter=d0,
                         burning=True, burning_rate=k0, extinction_temperature=10.0, surrounding_temperature=5.0,
                         explicit=[{"position": (0, 0, 0), "temperature": 1150.0}])
    points = run(solver, 5.0, 1e-2)
    assert points["widths"][0] ** 2 == pytest.approx(d0 ** 2 - k0 * 5.0, rel=1e-3)
    assert points["mass"][0] == pytest.approx(500.0 * math.pi / 6.0 * points["widths"][0] ** 3, rel=1e-12)
    burnout = (1.0 - 0.2 ** 2) * d0 ** 2 / k0
    run(solver, burnout - 0.05, 1e-2)
    assert solver.points()["ids"].size == 1
    run(solver, burnout + 0.05, 1e-2)
    assert solver.points()["ids"].size == 0
    assert solver.stats()["burnt_out"] == 1.0


def test_burning_is_faster_in_wind():
    kwargs = dict(dt=1e-2, drag_density="air", diameter=1e-3, burning=True, burning_rate=1e-7,
                  extinction_temperature=10.0, surrounding_temperature=5.0, ground=True, ground_height=-0.01,
                  explicit=[{"position": (0, 0.0, 0), "temperature": 1150.0}])
    still = run(EmberSolver(air=uniform_air(), **kwargs), 2.0, 1e-2)["widths"][0]
    blown = run(EmberSolver(air=uniform_air((5.0, 0.0, 0.0)), **kwargs), 2.0, 1e-2)["widths"][0]
    assert blown < still


def test_ground_bounce_and_rest():
    e = 0.5
    radius = 2.5e-3
    solver = EmberSolver(air=uniform_air(), dt=1e-3, drag_density="air", diameter=2 * radius, ground=True,
                         ground_height=0.0, restitution=e, friction=0.4, extinction_temperature=10.0,
                         surrounding_temperature=5.0, explicit=[{"position": (0, 1.0, 0), "temperature": 1150.0}])
    heights = []
    for _ in range(4000):
        solver.step(1e-3)
        heights.append(solver.points()["P"][0, 1])
    heights = np.array(heights)
    assert heights.min() >= radius - 1e-15
    first_contact = int(np.argmax(heights <= radius + 1e-12))
    apex = heights[first_contact:first_contact + 800].max()
    # A 5 mm ember falling 1 m in air loses a little to drag: apex just under e^2 of the drop
    assert 0.8 * e ** 2 < apex < e ** 2
    points = solver.points()
    assert points["P"][0, 1] == pytest.approx(radius)
    assert np.all(points["velocities"][0] == 0.0)
    assert points["resting"][0] == 1


def test_resting_ember_smoulders_and_slides_in_wind():
    solver = EmberSolver(air=uniform_air((1.0, 0.0, 0.0)), dt=1e-3, drag_density="air", diameter=5e-3,
                         ground=True, ground_height=0.0, friction=0.4, explicit=[
                             {"position": (0, 2.5e-3, 0), "temperature": 1190.0}])
    temperatures = []
    for _ in range(500):
        solver.step(1e-3)
        points = solver.points()
        temperatures.append(points["temperature"][0])
        assert points["P"][0, 1] == pytest.approx(2.5e-3)
    assert np.all(np.diff(temperatures) < 0.0)
    # Drag of a 1 m/s wind on a 5 mm sphere (0.16 m/s^2) is below the friction of its weight: it stays put.
    assert points["P"][0, 0] == pytest.approx(0.0, abs=1e-9)
    strong = EmberSolver(air=uniform_air((15.0, 0.0, 0.0)), dt=1e-3, drag_density="air", diameter=5e-3,
                         ground=True, ground_height=0.0, friction=0.4,
                         explicit=[{"position": (0, 2.5e-3, 0), "temperature": 1190.0}])
    assert run(strong, 0.3, 1e-3)["P"][0, 0] > 0.05


@pytest.mark.parametrize("shape, top", [({"shape": "box", "center": (0.0, 0.5, 0.0), "size": (0.4, 0.2, 0.4)}, 0.6),
                                        ({"shape": "cylinder", "center": (0.0, 0.2, 0.0), "radius": 0.2,
                                          "height": 0.3}, 0.5),
                                        ({"shape": "sphere", "center": (0.0, 0.2, 0.0), "radius": 0.3}, 0.5)])
def test_rests_on_top_of_obstacles(shape, top):
    radius = 2.5e-3
    solver = EmberSolver(air=uniform_air(), dt=1e-3, drag_density="air", diameter=2 * radius, obstacles=[shape],
                         restitution=0.2, extinction_temperature=10.0, surrounding_temperature=5.0,
                         explicit=[{"position": (0, 1.0, 0), "temperature": 1150.0}])
    points = run(solver, 2.0, 1e-3)
    assert points["P"][0, 1] == pytest.approx(top + radius, abs=1e-9)
    assert points["resting"][0] == 1


def test_spin_relaxes_to_half_the_vorticity():
    omega = 3.0
    cells, dx, origin = (8, 4, 8), 0.1, (-0.4, -0.2, -0.4)
    arrays = []
    for component, offset in enumerate((staggered.U_FACE, staggered.V_FACE, staggered.W_FACE)):
        x, y, z = np.broadcast_arrays(*staggered.cell_centres(cells, origin, dx, offset))
        arrays.append(np.ascontiguousarray([-omega * z, 0.0 * y, omega * x][component]))
    air = Air(*arrays, origin=origin, dx=dx)
    solver = EmberSolver(air=air, dt=1e-2, drag_density="air", diameter=1e-3, rotation=True, ground=True,
                         ground_height=-0.01, extinction_temperature=10.0, surrounding_temperature=5.0,
                         explicit=[{"position": (0.05, 0.0, 0.0), "temperature": 1150.0}])
    points = run(solver, 3.0, 1e-2)  # Stokes spin-up time rho d^2 / (60 mu) = 0.4 s
    assert points["spin_rate"][0] == pytest.approx(omega, rel=1e-3)
    np.testing.assert_allclose(points["spin_axis"][0], [0.0, -1.0, 0.0], atol=1e-6)  # curl u = -2 omega y


@pytest.mark.parametrize("dimension", [2, 3])
def test_dispersion_spreads_like_the_ornstein_uhlenbeck_process(dimension):
    """Tiny embers (tau ~ 0.5 ms) follow the unresolved velocity: Var x = 2 s^2 T (t - T (1 - e^{-t/T}))."""
    sigma, t_l, t = 0.4, 0.05, 1.0
    embers = [{"position": (0, 0, 0), "temperature": 1150.0}] * 3000
    solver = EmberSolver(air=uniform_air(), dt=5e-3, drag_density="air", diameter=2e-5, dimension=dimension,
                         dispersion_velocity=sigma, dispersion_time=t_l, explicit=embers)
    points = run(solver, t, 5e-3)
    expected = 2.0 * sigma ** 2 * t_l * (t - t_l * (1.0 - math.exp(-t / t_l)))
    assert np.var(points["P"][:, 0]) == pytest.approx(expected, rel=0.1)
    if dimension == 2:
        assert np.all(points["P"][:, 2] == 0.0)
    else:
        assert np.var(points["P"][:, 2]) == pytest.approx(expected, rel=0.1)


@pytest.mark.parametrize("shape, aspect", [("disk", 0.1), ("cylinder", 5.0)])
def test_shapes_reach_the_haider_levenspiel_terminal_speed(shape, aspect):
    diameter = 5e-3
    d_v = K.volume_equivalent_diameter(shape, diameter, aspect)
    a, b, c, d = K.haider_levenspiel_coefficients(K.shape_sphericity(shape, aspect))

    def cd(re):
        return 24.0 / re * (1.0 + a * re ** b) + c / (1.0 + d / re)

    v_t = terminal_speed(cd, d_v)
    solver = EmberSolver(air=uniform_air(), dt=1e-2, drag_density="air", diameter=diameter, shape=shape,
                         aspect_ratio=aspect, extinction_temperature=10.0, surrounding_temperature=5.0,
                         explicit=[{"position": (0, 0, 0), "temperature": 1150.0}])
    points = run(solver, 20.0 * v_t / G, 1e-2)
    assert -points["velocities"][0, 1] == pytest.approx(v_t, rel=0.005)
    assert v_t < terminal_speed(sphere_cd, d_v)  # flakes and twigs fall slower than a sphere of their volume
    assert points["widths"][0] == pytest.approx(d_v)


def test_storage_holds_only_what_the_model_uses():
    """The paper model stores position, velocity (24 B each), diameter, temperature, age, id (8 B each) and a
    status byte per ember; rotation, dispersion, collisions and burning add spin and turbulence (24 B each),
    a contact byte and the birth diameter (8 B) - and then behave as before (a short bake with all of them)."""
    explicit = [{"position": (0.1 * i, 1.0, 0.0)} for i in range(3000)]
    paper = EmberSolver(air=uniform_air(), explicit=explicit, max_count=4000)
    everything = EmberSolver(air=uniform_air((1.0, 0.0, 0.0)), explicit=explicit, max_count=4000, rotation=True,
                             dispersion_velocity=0.3, ground=True, burning=True)
    for solver in (paper, everything):
        solver.step(1e-3)
    capacity = paper._capacity  # noqa: SLF001 - slots, not embers
    assert paper.nbytes == capacity * (2 * 24 + 4 * 8 + 1) + 2 * 24 + 1  # the placeholders: one row each
    assert everything.nbytes == everything._capacity * (4 * 24 + 5 * 8 + 2)  # noqa: SLF001
    for solver in (paper, everything):
        for _ in range(200):
            solver.step(1e-3)
        state = solver.state()
        assert {k: v.shape[0] for k, v in state.items() if k.startswith("ember_")} == {
            f"ember_{name}": 3000 for name in ("position", "velocity", "spin", "turbulence", "diameter",
                                                "birth_diameter", "temperature", "age", "ids", "status", "contact")}
    assert np.all(paper.state()["ember_spin"] == 0.0)
    assert np.all(paper.state()["ember_birth_diameter"] == paper.state()["ember_diameter"])
    burnt = everything.state()
    assert np.all(burnt["ember_diameter"] < burnt["ember_birth_diameter"])  # burning shrinks; birth kept
    assert np.all(np.abs(burnt["ember_turbulence"]).sum(axis=1) > 0.0)
