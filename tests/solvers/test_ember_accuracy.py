"""Ember trajectories against a converged reference (issue #12): the shipped default is accurate at every preset,
never overshoots the terminal speed, and the measure catches a scheme that is not.

The reference is ``study.ember_accuracy.reference_trajectory``: the paper's eq. (1) in force form by RK4 at a
tenth of the drag time, sharing nothing with the kernels but the grid's trilinear sampler. The bands are the
issue's: 0.5 % of the path after one frame at the production preset (dt 1 ms), 2 % at preview (4 ms), for
0.05-50 mm embers launched at 0-10 m/s, both drag densities, still, uniform and grid air.
"""
import math

import numpy as np
import pytest

from ember_bake.scene.presets import PRESETS
from ember_bake.scene.sections.embers import EMBERS
from ember_bake.study import ember_accuracy as A

PRODUCTION_DT = PRESETS["production"]["embers.dt"]
PREVIEW_DT = PRESETS["preview"]["embers.dt"]
DEFAULT_SCHEME = next(key.default for key in EMBERS.keys if key.name == "scheme")


@pytest.fixture(scope="module")
def references():
    airs = {name: A.air_of(name) for name in A.AIRS}
    out = {}
    for case in A.cases():
        velocity = tuple(case.launch_speed * c for c in case.direction)
        out[case] = A.reference_trajectory(airs[case.air], A.START, velocity, diameter=case.diameter,
                                           drag_density=case.drag_density)
    return airs, out


def _worst(scheme, dt, references):
    airs, refs = references
    errors = [A.case_error(case, scheme=scheme, dt=dt, reference=refs[case], airs=airs) for case in refs]
    return max(errors, key=lambda e: e["path_error"]), errors


def test_the_reference_is_converged():
    """Halving the reference's step moves no end point by more than 1e-5 of the path (the stiffest case: 5e-7),
    500 times inside the production band."""
    for case in (A.Case(5e-5, "ember", 10.0, (0.0, 1.0, 0.0), "still"),
                 A.Case(5e-3, "ember", 3.0, (1.0, 0.0, 0.0), "grid"),
                 A.Case(5e-2, "air", 10.0, (0.0, 1.0, 0.0), "wind")):
        air = A.air_of(case.air)
        velocity = tuple(case.launch_speed * c for c in case.direction)
        coarse = A.reference_trajectory(air, A.START, velocity, diameter=case.diameter, drag_density=case.drag_density)
        fine = A.reference_trajectory(air, A.START, velocity, diameter=case.diameter, drag_density=case.drag_density,
                                      max_step=5e-6, fraction=0.05)
        assert np.linalg.norm(coarse[0] - fine[0]) < 1e-5 * fine[2], case


def test_reference_reaches_the_paper_terminal_speed():
    """The reference's force law: the paper's 25.2 mm ember falls at 0.865 m/s with its drag (docs/embers.md)."""
    _, velocity, _ = A.reference_trajectory(A.uniform_air(), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), diameter=0.02523,
                                            drag_density="ember", duration=3.0)
    assert -velocity[1] == pytest.approx(0.865, abs=0.005)


def test_default_scheme_is_adaptive():
    assert DEFAULT_SCHEME == "adaptive"


@pytest.mark.parametrize("dt, band", [(PRODUCTION_DT, 0.005), (PREVIEW_DT, 0.02)])
def test_default_scheme_within_the_band_at_every_preset(dt, band, references):
    worst, errors = _worst(DEFAULT_SCHEME, dt, references)
    assert len(errors) == 150
    assert worst["path_error"] < band, worst
    # and the typical case is far inside it (the band is set by the stiffest decelerations)
    assert np.median([e["path_error"] for e in errors]) < 0.02 * band


def test_first_order_scheme_fails_the_band(references):
    """The measure can fail: the first-order scheme (the paper's, the old default) misses 0.5 % at 1 ms by far
    (a 0.5 mm ember launched upward at 10 m/s in still air: C_d frozen at launch stops it short)."""
    worst, _ = _worst("exponential", PRODUCTION_DT, references)
    assert worst["path_error"] > 0.1, worst


def _terminal_speed(diameter, drag_density, rho_p=500.0, rho_a=1.0, mu=2.1e-5, g=9.81):
    """Root of 1/2 C_d rho_drag A v^2 = (rho_p - rho_a) V g (Schiller-Naumann), by bisection in log v."""
    rho_drag = rho_p if drag_density == "ember" else rho_a

    def excess(v):
        reynolds = rho_a * v * diameter / mu
        cd = 24.0 * (1.0 + 0.15 * reynolds ** 0.687) / reynolds if reynolds <= 1000.0 else 0.44
        drag = 0.5 * cd * rho_drag * math.pi * diameter ** 2 / 4.0 * v * v
        return drag - (rho_p - rho_a) * math.pi * diameter ** 3 / 6.0 * g

    lo, hi = 1e-12, 1e4
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if excess(mid) < 0.0 else (lo, mid)
    return math.sqrt(lo * hi)


# Re at the terminal speed: 5e-5 m with air drag ~ 1e-4 (Stokes), 50 mm with the paper's drag ~ 2900 and
# 25 mm with air drag ~ 2e4 (both Newton: C_d = 0.44, quadratic drag).
REGIMES = [(5e-5, "air"), (5e-2, "ember"), (2.5e-2, "air")]


def _speeds(scheme, diameter, drag_density, dt, start_speed, steps=40):
    from ember_bake.solvers.embers import EmberSolver

    solver = EmberSolver(air=A.uniform_air(), dt=dt, scheme=scheme, diameter=diameter, drag_density=drag_density,
                         cooling_coefficient=0.0, extinction_temperature=10.0,
                         explicit=[{"position": (0.0, 0.0, 0.0), "velocity": (0.0, -start_speed, 0.0)}])
    speeds = [start_speed]
    for _ in range(steps):
        solver.step(dt)
        speeds.append(-solver.points()["velocities"][0, 1])
    return np.array(speeds)


@pytest.mark.parametrize("diameter, drag_density", REGIMES)
@pytest.mark.parametrize("dt_over_tau", np.logspace(-2.0, 2.0, 9))
def test_no_overshoot_or_oscillation_at_any_dt_over_tau(diameter, drag_density, dt_over_tau):
    """From rest the fall speed rises monotonically to the terminal speed and never passes it; from three times
    the terminal speed it falls monotonically to it and never below (tau = v_t / g, the drag time at terminal)."""
    v_t = _terminal_speed(diameter, drag_density)
    dt = dt_over_tau * v_t / 9.81
    rising = _speeds(DEFAULT_SCHEME, diameter, drag_density, dt, 0.0)
    assert np.all(np.diff(rising) >= -1e-12 * v_t) and rising.max() <= v_t * (1.0 + 1e-12)
    falling = _speeds(DEFAULT_SCHEME, diameter, drag_density, dt, 3.0 * v_t)
    assert np.all(np.diff(falling) <= 1e-12 * v_t) and falling.min() >= v_t * (1.0 - 1e-12)
    if dt_over_tau <= 1.0:  # the last of 40 steps has arrived where 40 dt >= several tau
        return
    assert rising[-1] == pytest.approx(v_t, rel=1e-6) and falling[-1] == pytest.approx(v_t, rel=1e-6)


def test_first_order_scheme_overshoots_in_quadratic_drag():
    """What the guarantee rules out, shown on the scheme that lacks it: the paper's 25.2 mm ember at dt = 0.2 s
    overshoots its terminal speed and oscillates (issue #12: 2.1x)."""
    v_t = _terminal_speed(0.02523, "ember")
    speeds = _speeds("exponential", 0.02523, "ember", 0.2, 0.0, steps=20)
    assert speeds.max() > 1.5 * v_t
    assert np.any(np.diff(speeds) < 0.0)
