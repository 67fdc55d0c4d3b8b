"""The ember solver against closed forms: terminal velocity, Stokes settling, cooling, wind, a vortex, order."""
import math

import numpy as np
import pytest

from ember_bake.kernels import staggered
from ember_bake.kernels.embers import SCHEMES
from ember_bake.solvers.embers import EmberSolver

G = 9.81
MU = 2.1e-5
PAPER_DIAMETER = math.sqrt(4.0 * 5.0e-4 / math.pi)


class Air:
    """Test-local air: staggered u, v, w, origin, dx (uniform wind is the (1, 1, 1) case)."""

    def __init__(self, u, v, w, origin=(0.0, 0.0, 0.0), dx=1.0):
        self.u, self.v, self.w, self.origin, self.dx = u, v, w, origin, dx


def uniform_air(wind=(0.0, 0.0, 0.0)):
    return Air(*(np.full((1, 1, 1), float(c)) for c in wind))


def field_air(velocity, cells, dx, origin):
    """Air whose faces sample ``velocity(x, y, z) -> (u, v, w)`` on a grid of ``cells``."""
    arrays = []
    for component, offset in enumerate((staggered.U_FACE, staggered.V_FACE, staggered.W_FACE)):
        x, y, z = staggered.cell_centres(cells, origin, dx, offset)
        x, y, z = np.broadcast_arrays(x, y, z)
        arrays.append(np.ascontiguousarray(velocity(x, y, z)[component], dtype=np.float64))
    return Air(*arrays, origin=origin, dx=dx)


def paper_cd(reynolds):
    return 24.0 * (1.0 + 0.15 * reynolds ** 0.687) / reynolds if reynolds <= 1000.0 else 0.44


def terminal_speed(diameter, drag_density, rho_p=500.0, rho_a=1.0, mu=MU):
    """Root of 1/2 C_d rho_drag A v^2 = (rho_p - rho_a) V g by bisection (the paper's force balance)."""
    area = math.pi * diameter ** 2 / 4.0
    volume = math.pi * diameter ** 3 / 6.0
    rho_drag = rho_p if drag_density == "ember" else rho_a

    def balance(speed):
        reynolds = rho_a * speed * diameter / mu
        return 0.5 * paper_cd(reynolds) * rho_drag * area * speed ** 2 - (rho_p - rho_a) * volume * G

    lo, hi = 1e-12, 1e3
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if balance(mid) < 0.0 else (lo, mid)
    return math.sqrt(lo * hi)


def reference_velocity(times, diameter, drag_density, wind=(0.0, 0.0, 0.0), rho_p=500.0, rho_a=1.0, mu=MU):
    """Eq. (1) from rest by RK4 at 1/20 of the drag time scale (an independent integrator)."""
    rho_drag = rho_p if drag_density == "ember" else rho_a
    area = math.pi * diameter ** 2 / 4.0
    mass = rho_p * math.pi * diameter ** 3 / 6.0
    gravity = np.array([0.0, -(rho_p - rho_a) / rho_p * G, 0.0])
    wind = np.asarray(wind, dtype=float)

    def accel(velocity):
        slip = wind - velocity
        speed = np.linalg.norm(slip)
        if speed == 0.0:
            return gravity.copy()
        reynolds = rho_a * speed * diameter / mu
        return 0.5 * paper_cd(reynolds) * rho_drag * area * speed * slip / mass + gravity

    tau = terminal_speed(diameter, drag_density, rho_p, rho_a, mu) / G
    h = min(tau / 20.0, 1e-3)
    out, velocity, t = [], np.zeros(3), 0.0
    for target in times:
        while t < target - 1e-15:
            step = min(h, target - t)
            k1 = accel(velocity)
            k2 = accel(velocity + 0.5 * step * k1)
            k3 = accel(velocity + 0.5 * step * k2)
            k4 = accel(velocity + step * k3)
            velocity = velocity + step / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += step
        out.append(velocity.copy())
    return np.array(out)


def one_ember(air, **kwargs):
    explicit = [{"position": kwargs.pop("position", (0.0, 0.0, 0.0)),
                 "temperature": kwargs.pop("temperature", 1150.0),
                 "diameter": kwargs.pop("diameter", None),
                 "velocity": kwargs.pop("velocity", (0.0, 0.0, 0.0))}]
    kwargs.setdefault("extinction_temperature", 10.0)  # motion tests: never extinguished
    kwargs.setdefault("surrounding_temperature", 5.0)
    return EmberSolver(air=air, explicit=explicit, **kwargs)


def test_paper_numbers_in_the_docs():
    """The paper's A_p = 5e-4 m^2 is d = 25.2 mm; still-air terminal speeds 0.87 m/s (its drag) / 19 m/s."""
    assert PAPER_DIAMETER == pytest.approx(0.02523, abs=1e-5)
    assert terminal_speed(PAPER_DIAMETER, "ember") == pytest.approx(0.865, abs=0.005)
    assert terminal_speed(PAPER_DIAMETER, "air") == pytest.approx(19.3, abs=0.1)


@pytest.mark.parametrize("drag_density", ["ember", "air"])
@pytest.mark.parametrize("scheme", sorted(SCHEMES))
def test_terminal_velocity_and_its_approach_in_still_air(drag_density, scheme):
    v_t = terminal_speed(PAPER_DIAMETER, drag_density)
    tau = v_t / G
    dt = 1e-3 if drag_density == "ember" else 1e-2
    solver = one_ember(uniform_air(), scheme=scheme, drag_density=drag_density, dt=dt)
    sample_times = [0.25 * tau, 0.5 * tau, tau, 2.0 * tau, 12.0 * tau]
    reference = reference_velocity(sample_times, PAPER_DIAMETER, drag_density)
    for target, ref in zip(sample_times, reference):
        while solver.time < target - 1e-12:
            solver.step(min(dt, target - solver.time))
        velocity = solver.points()["velocities"][0]
        assert abs(velocity[1] - ref[1]) < 0.005 * v_t, (target, velocity, ref)
        assert velocity[0] == 0.0 and velocity[2] == 0.0
    assert -velocity[1] == pytest.approx(v_t, rel=0.005)


@pytest.mark.parametrize("drag_density", ["ember", "air"])
@pytest.mark.parametrize("dt_over_tau", [0.1, 1.0, 100.0])
def test_stokes_settling_closed_form(drag_density, dt_over_tau):
    """Re ~ 1e-6 (a 1.2 um particle): z(t) = v_t [t - tau (1 - e^{-t/tau})] at any dt/tau."""
    diameter = 1.2e-6
    ratio = 500.0 if drag_density == "ember" else 1.0
    tau = 500.0 * diameter ** 2 / (18.0 * MU * ratio)
    v_t = tau * G * (1.0 - 1.0 / 500.0)
    assert 1.0 * v_t * diameter / MU < 2e-6  # Stokes: Schiller-Naumann's correction is below 2e-5
    solver = one_ember(uniform_air(), diameter=diameter, drag_density=drag_density, dt=dt_over_tau * tau)
    for _ in range(30):
        solver.step(dt_over_tau * tau)
        t = solver.time
        y = solver.points()["P"][0, 1]
        expected = -v_t * (t - tau * (1.0 - math.exp(-t / tau)))
        assert y == pytest.approx(expected, rel=1e-4)


def cooling_lifetime(start_temperature, dt):
    """Age (s) at which the paper model extinguishes an ember born at ``start_temperature``."""
    solver = EmberSolver(air=uniform_air(), dt=dt, explicit=[{"position": (0, 0, 0),
                                                              "temperature": start_temperature}])
    while solver.points()["ids"].size or solver.time == 0.0:
        solver.step(dt)
        if solver.time > 10.0:
            raise AssertionError("never extinguished")
    return solver.time


def closed_form_lifetime(start_temperature, k=1.5e-4, dt_ref=1e-3, t_s=300.0, t_e=1000.0):
    rate = -math.log(1.0 - k) / dt_ref
    return math.log((start_temperature - t_s) / (t_e - t_s)) / rate


@pytest.mark.parametrize("start_temperature, lifetime", [(1100.0, 0.89), (1200.0, 1.68)])
def test_cooling_lifetime_within_one_step_and_independent_of_dt(start_temperature, lifetime):
    exact = closed_form_lifetime(start_temperature)
    assert exact == pytest.approx(lifetime, abs=0.005)
    for dt in (1e-4, 1e-3, 1e-2):
        measured = cooling_lifetime(start_temperature, dt)
        assert exact - 1e-9 <= measured <= exact + dt + 1e-9, (dt, measured, exact)


def test_cooling_reproduces_the_paper_recursion_at_its_step():
    """At dt = 1 ms the exponential is the paper's T <- (1 - k)(T - T_s) + T_s exactly (to rounding)."""
    solver = EmberSolver(air=uniform_air(), dt=1e-3, explicit=[{"position": (0, 0, 0), "temperature": 1180.0}])
    temperature = 1180.0
    for _ in range(500):
        solver.step(1e-3)
        temperature = (1.0 - 1.5e-4) * (temperature - 300.0) + 300.0
    assert solver.points()["temperature"][0] == pytest.approx(temperature, rel=1e-12)


@pytest.mark.parametrize("drag_density", ["ember", "air"])
def test_uniform_wind_is_reached_less_the_slip(drag_density):
    wind = (4.0, 3.0, -2.0)
    diameter = 0.005
    solver = one_ember(uniform_air(wind), drag_density=drag_density, diameter=diameter, dt=2e-3)
    v_t = terminal_speed(diameter, drag_density)
    for _ in range(int(30.0 * v_t / G / 2e-3) + 50):
        solver.step(2e-3)
    velocity = solver.points()["velocities"][0]
    # Horizontal: the wind; vertical: the wind less the still-air terminal slip (the slip is all vertical).
    assert velocity[0] == pytest.approx(4.0, rel=1e-6)
    assert velocity[2] == pytest.approx(-2.0, rel=1e-6)
    assert 3.0 - velocity[1] == pytest.approx(v_t, rel=0.005)
    np.testing.assert_allclose(velocity, reference_velocity([30.0 * v_t / G], diameter, drag_density, wind)[0],
                               rtol=0, atol=0.005 * v_t)


def vortex_air(omega=2.0):
    """Solid-body rotation about the vertical axis x = z = 0 (in the x-z plane), exact under trilinear sampling."""
    return field_air(lambda x, y, z: (-omega * z, 0.0 * y, omega * x), cells=(24, 4, 24), dx=0.1,
                     origin=(-1.2, -0.2, -1.2))


def run_vortex(scheme, dt, t_end=1.0, diameter=4e-4, drag_density="air"):
    omega = 2.0
    r0 = 0.2
    solver = one_ember(vortex_air(omega), scheme=scheme, dt=dt, diameter=diameter, drag_density=drag_density,
                       position=(r0, 0.0, 0.0), velocity=(0.0, 0.0, omega * r0))
    radii, angles, times = [], [], []
    while solver.time < t_end - 1e-12:
        solver.step(dt)
        p = solver.points()["P"][0]
        radii.append(math.hypot(p[0], p[2]))
        angles.append(math.atan2(p[2], p[0]))
        times.append(solver.time)
    return np.array(times), np.array(radii), np.unwrap(np.array(angles)), solver


def test_vortex_spirals_outward():
    """Heavier than air, an ember lags the rotation and drifts out: r grows monotonically, and for a
    near-Stokes ember at the rate Re(lambda), lambda = (-1 + sqrt(1 + 4 i Omega tau)) / (2 tau)."""
    times, radii, angles, solver = run_vortex("exponential_midpoint", 1e-3, t_end=1.0, diameter=1.5e-4)
    assert np.all(np.diff(radii) > 0.0)
    assert radii[-1] > 1.05 * radii[0]
    # Linear theory with tau of the falling ember's settled Reynolds number (vertical slip dominates).
    v_t = terminal_speed(1.5e-4, "air")
    reynolds = v_t * 1.5e-4 / MU
    tau = 500.0 * 1.5e-4 ** 2 / (18.0 * MU * (1.0 + 0.15 * reynolds ** 0.687))
    lam = (-1.0 + np.sqrt(1.0 + 4.0j * 2.0 * tau)) / (2.0 * tau)
    late = times > 0.5
    growth = np.polyfit(times[late], np.log(radii[late]), 1)[0]
    spin = np.polyfit(times[late], angles[late], 1)[0]
    assert growth == pytest.approx(lam.real, rel=0.05)
    assert spin == pytest.approx(lam.imag, rel=0.01)


@pytest.mark.parametrize("scheme, order", [("exponential", 1.0), ("exponential_midpoint", 2.0), ("adaptive", 2.0)])
def test_order_of_accuracy(scheme, order):
    """Nonlinear drag (Re ~ 10-100) in the vortex: the error at t = 0.5 s falls as dt^order."""
    reference = run_vortex("exponential_midpoint", 1.25e-4, t_end=0.5, diameter=2e-3, drag_density="air")[3]
    p_ref = reference.points()["P"][0]
    errors = []
    steps = (0.02, 0.01, 0.005)
    for dt in steps:
        p = run_vortex(scheme, dt, t_end=0.5, diameter=2e-3, drag_density="air")[3].points()["P"][0]
        errors.append(np.linalg.norm(p - p_ref))
    measured = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert measured == pytest.approx(order, abs=0.25), errors


@pytest.mark.parametrize("drag_density", ["ember", "air"])
@pytest.mark.parametrize("scheme", ["adaptive", "exponential_midpoint"])
def test_stiff_drag_is_stable_and_monotone(drag_density, scheme):
    """A 50 um ember with the paper's drag has tau ~ 7 us; at dt = 0.1 s (1.5e4 tau) the speed still rises
    monotonically to the terminal speed and never overshoots (explicit Euler would explode). The first-order
    scheme is stable here but overshoots by 2.5 % (C_d frozen at Re = 0): docs/embers.md, "What is guaranteed"."""
    diameter = 5e-5
    v_t = terminal_speed(diameter, drag_density)
    solver = one_ember(uniform_air(), diameter=diameter, drag_density=drag_density, dt=0.1, scheme=scheme)
    speeds = []
    for _ in range(40):
        solver.step(0.1)
        speeds.append(-solver.points()["velocities"][0, 1])
    speeds = np.array(speeds)
    assert np.all(np.isfinite(speeds))
    assert np.all(np.diff(speeds) >= -1e-12)
    assert np.all(speeds <= v_t * (1.0 + 1e-6))
    assert speeds[-1] == pytest.approx(v_t, rel=0.005)
