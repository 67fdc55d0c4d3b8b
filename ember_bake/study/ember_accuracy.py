"""Ember trajectories against a converged reference: how far an ember scheme's path is off after one frame.

The reference integrates the paper's eq. (1) as written, in its force form,

    m dU/dt = 1/2 C_d rho_drag A |u_a - U| (u_a - U) + (rho_p - rho_a) V g,   dX/dt = U,

with C_d = 24 (1 + 0.15 Re^0.687) / Re (Re <= 1000), 0.44 above, by classical RK4 at a step of a tenth of the
local drag time (at most 10 us), the air interpolated by the grid's own trilinear sampler
(``kernels.staggered.sample_velocity``). It shares nothing with the ember kernels but that sampler: the
air a scheme reads is the air the reference reads. RK4's error at this step is below 1e-5 of the path
(halving its step moves the stiffest case by 5e-7 of its path: ``tests/solvers/test_ember_accuracy.py``).

The error of a case is |X_scheme - X_reference| / (the reference's path length over the frame), the
measure issue #12 sets: 0.5 % at the production preset (dt 1 ms), 2 % at preview (4 ms). The scheme runs
through :class:`~ember_bake.solvers.embers.EmberSolver` with equal steps of at most ``dt`` per frame, as the
baker takes them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numba as nb
import numpy as np

from ember_bake.constants import GRAVITY
from ember_bake.kernels.staggered import U_FACE, V_FACE, W_FACE, cell_centres, sample_velocity

FRAME = 1.0 / 24.0  # s
DIAMETERS = (5e-5, 5e-4, 5e-3, 2.52e-2, 5e-2)  # m: 0.05-50 mm, the paper's 25.2 mm among them
LAUNCH_SPEEDS = (0.0, 3.0, 10.0)  # m/s
DRAG_DENSITIES = ("ember", "air")
AIRS = ("still", "wind", "grid")


def uniform_air(wind=(0.0, 0.0, 0.0)):
    """Air of one (1, 1, 1) MAC cell: the same velocity everywhere (m/s)."""
    u, v, w = (np.full((1, 1, 1), float(c)) for c in wind)
    return SimpleNamespace(u=u, v=v, w=w, origin=(0.0, 0.0, 0.0), dx=1.0)


def plume_air(cells=(32, 48, 32), dx=0.02, origin=(-0.32, 0.0, -0.32)):
    """A MAC grid sampling a smooth, sheared, swirling updraft (1-3 m/s, gradients up to ~25 1/s)."""
    def velocity(x, y, z):
        r2 = x * x + z * z
        return (-4.0 * z - 0.5 * x + 0.3 * np.sin(5.0 * y),
                0.5 + 2.5 * np.exp(-r2 / 0.02) + 0.4 * np.cos(4.0 * y),
                4.0 * x - 0.5 * z + 0.2 * np.sin(4.0 * x))
    arrays = []
    for component, offset in enumerate((U_FACE, V_FACE, W_FACE)):
        x, y, z = np.broadcast_arrays(*cell_centres(cells, origin, dx, offset))
        arrays.append(np.ascontiguousarray(velocity(x, y, z)[component], dtype=np.float64))
    return SimpleNamespace(u=arrays[0], v=arrays[1], w=arrays[2], origin=origin, dx=dx)


def air_of(name):
    if name == "still":
        return uniform_air()
    if name == "wind":
        return uniform_air((2.0, 0.0, 0.0))
    if name == "grid":
        return plume_air()
    raise ValueError(f"air must be one of {', '.join(AIRS)}, not {name!r}")


@nb.njit(cache=True)
def _acceleration(u, v, w, ox, oy, oz, dx, x, y, z, ux, uy, uz, diameter, ember_density, air_density, viscosity,
                  drag_density):
    ax, ay, az = sample_velocity(u, v, w, x, y, z, ox, oy, oz, dx)
    sx, sy, sz = ax - ux, ay - uy, az - uz
    speed = math.sqrt(sx * sx + sy * sy + sz * sz)
    mass = ember_density * math.pi * diameter ** 3 / 6.0
    volume = math.pi * diameter ** 3 / 6.0
    area = math.pi * diameter ** 2 / 4.0
    weight = -(ember_density - air_density) * volume * GRAVITY / mass
    if speed == 0.0:
        return 0.0, weight, 0.0, 0.0
    reynolds = air_density * speed * diameter / viscosity
    cd = 24.0 * (1.0 + 0.15 * reynolds ** 0.687) / reynolds if reynolds <= 1000.0 else 0.44
    drag = 0.5 * cd * drag_density * area * speed / mass  # 1/s
    return drag * sx, drag * sy + weight, drag * sz, drag


@nb.njit(cache=True)
def _rk4(u, v, w, ox, oy, oz, dx, state, duration, diameter, ember_density, air_density, viscosity, drag_density,
         max_step, fraction):
    t = 0.0
    path = 0.0
    k = np.empty((4, 6))
    s = state.copy()
    trial = np.empty(6)
    while t < duration:
        rx, ry, rz, rate = _acceleration(u, v, w, ox, oy, oz, dx, s[0], s[1], s[2], s[3], s[4], s[5], diameter,
                                         ember_density, air_density, viscosity, drag_density)
        h = min(max_step, duration - t)
        if rate > 0.0:
            h = min(h, fraction / rate)
        for stage in range(4):
            c = 0.0 if stage == 0 else (h if stage == 3 else 0.5 * h)
            for i in range(6):
                trial[i] = s[i] + (c * k[stage - 1, i] if stage > 0 else 0.0)
            if stage == 0:
                gx, gy, gz = rx, ry, rz
            else:
                gx, gy, gz, _ = _acceleration(u, v, w, ox, oy, oz, dx, trial[0], trial[1], trial[2], trial[3],
                                              trial[4], trial[5], diameter, ember_density, air_density, viscosity,
                                              drag_density)
            k[stage, 0], k[stage, 1], k[stage, 2] = trial[3], trial[4], trial[5]
            k[stage, 3], k[stage, 4], k[stage, 5] = gx, gy, gz
        old = s.copy()
        for i in range(6):
            s[i] += h / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
        path += math.sqrt((s[0] - old[0]) ** 2 + (s[1] - old[1]) ** 2 + (s[2] - old[2]) ** 2)
        t += h
    return s, path


def reference_trajectory(air, position, velocity, *, diameter, drag_density, duration=FRAME, ember_density=500.0,
                         air_density=1.0, viscosity=2.1e-5, max_step=1e-5, fraction=0.1):
    """(final position m, final velocity m/s, path length m) of one ember by RK4 (see the module docstring)."""
    rho_drag = ember_density if drag_density == "ember" else air_density
    state = np.array(tuple(position) + tuple(velocity), dtype=np.float64)
    out, path = _rk4(air.u, air.v, air.w, float(air.origin[0]), float(air.origin[1]), float(air.origin[2]),
                     float(air.dx), state, float(duration), float(diameter), float(ember_density),
                     float(air_density), float(viscosity), float(rho_drag), float(max_step), float(fraction))
    return out[:3], out[3:], path


def scheme_trajectory(air, position, velocity, *, diameter, drag_density, scheme, dt, duration=FRAME,
                      ember_density=500.0, air_density=1.0, viscosity=2.1e-5):
    """(final position, final velocity) of one ember stepped by the ember solver with ``scheme``, in equal
    steps of at most ``dt`` s (the baker's rule)."""
    from ember_bake.solvers.embers import EmberSolver

    solver = EmberSolver(air=air, dt=dt, scheme=scheme, diameter=diameter, drag_density=drag_density,
                         ember_density=ember_density, air_density=air_density, air_viscosity=viscosity,
                         extinction_temperature=10.0, surrounding_temperature=5.0,
                         explicit=[{"position": tuple(position), "velocity": tuple(velocity)}])
    steps = max(1, math.ceil(duration / dt - 1e-9))
    for _ in range(steps):
        solver.step(duration / steps)
    points = solver.points()
    return points["P"][0], points["velocities"][0]


@dataclass(frozen=True)
class Case:
    diameter: float  # m
    drag_density: str
    launch_speed: float  # m/s
    direction: tuple  # unit launch direction
    air: str

    def label(self) -> str:
        way = "up" if self.direction[1] else "side"
        return (f"{self.diameter * 1e3:g} mm {self.drag_density} drag, {self.launch_speed:g} m/s {way}, "
                f"{self.air} air")


def cases(diameters=DIAMETERS, speeds=LAUNCH_SPEEDS, drag_densities=DRAG_DENSITIES, airs=AIRS):
    """Every combination; from rest only once (the direction does not matter)."""
    out = []
    for diameter in diameters:
        for drag in drag_densities:
            for speed in speeds:
                for direction in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)):
                    if speed == 0.0 and direction[1]:
                        continue
                    for air in airs:
                        out.append(Case(diameter, drag, speed, direction, air))
    return out


START = (0.03, 0.2, 0.02)  # m: off the grid air's axis, inside its box for a frame at 10 m/s


def case_error(case: Case, *, scheme: str, dt: float, reference=None, airs=None) -> dict:
    """Path error (fraction of the reference path) and velocity error (m/s) of one case."""
    airs = airs if airs is not None else {}
    air = airs.get(case.air) or air_of(case.air)
    velocity = tuple(case.launch_speed * c for c in case.direction)
    if reference is None:
        reference = reference_trajectory(air, START, velocity, diameter=case.diameter,
                                         drag_density=case.drag_density)
    position, end_velocity = scheme_trajectory(air, START, velocity, diameter=case.diameter,
                                               drag_density=case.drag_density, scheme=scheme, dt=dt)
    ref_position, ref_velocity, path = reference
    return {"case": case.label(), "path_error": float(np.linalg.norm(position - ref_position) / path),
            "velocity_error": float(np.linalg.norm(end_velocity - ref_velocity)), "path": float(path),
            "reference_speed": float(np.linalg.norm(ref_velocity))}


def accuracy_table(schemes_and_steps, case_list=None) -> list:
    """For each (scheme, dt): the worst and median path error over ``case_list`` (default :func:`cases`) and
    the case of the worst, with the reference computed once per case."""
    case_list = cases() if case_list is None else case_list
    airs = {name: air_of(name) for name in AIRS}
    references = {}
    rows = []
    for scheme, dt in schemes_and_steps:
        errors = []
        for case in case_list:
            if case not in references:
                velocity = tuple(case.launch_speed * c for c in case.direction)
                references[case] = reference_trajectory(airs[case.air], START, velocity, diameter=case.diameter,
                                                        drag_density=case.drag_density)
            errors.append(case_error(case, scheme=scheme, dt=dt, reference=references[case], airs=airs))
        worst = max(errors, key=lambda e: e["path_error"])
        rows.append({"scheme": scheme, "dt": dt, "worst_path_error": worst["path_error"], "worst_case": worst["case"],
                     "median_path_error": float(np.median([e["path_error"] for e in errors])),
                     "cases": len(errors)})
    return rows
