"""Fire-plume correlations with their published constants, and a bake's centreline measured against them
(docs/validation.md).

Units as published: heat release rates in kW (a line fire: kW per metre), heights in m, temperatures in
K, velocities in m/s. ``g`` 9.81 m/s², ``c_p`` 1.005 kJ/(kg K); ambient density from the ideal gas at the
ambient temperature (the air solver's Boussinesq reference, 1.18 kg/m³ at 300 K).

* Heskestad (SFPE Handbook, "Fire plumes, flame height and air entrainment"; Heskestad 1984):
  ``ΔT0 = 9.1 (T∞/(g c_p² ρ∞²))^(1/3) Qc^(2/3) (z − z0)^(−5/3)``,
  ``u0 = 3.4 (g/(c_p ρ∞ T∞))^(1/3) Qc^(1/3) (z − z0)^(−1/3)``,
  virtual origin ``z0 = 0.083 Q^(2/5) − 1.02 D``, mean flame height ``L = 0.235 Q^(2/5) − 1.02 D``;
  valid above the flame (z > L). Qc is the convective part of Q.
* McCaffrey (1979, NBSIR 79-1910): ``u0 = κ (z/Q^(2/5))^η Q^(1/5)``,
  ``ΔT0 = T∞/(2g) (κ/C)² (z/Q^(2/5))^(2η−1)``, C = 0.9, and by ``z/Q^(2/5)`` (m/kW^(2/5)): continuous
  flame (< 0.08) κ = 6.8, η = 1/2; intermittent (0.08-0.2) κ = 1.9, η = 0; plume (> 0.2) κ = 1.1, η = −1/3.
* Line fire (far field; Yuan & Cox 1996, Fire Safety J. 27:123-139; the similarity of Lee & Emmons 1961,
  J. Fluid Mech. 11:353): with the buoyancy flux per metre ``B = g Q' / (ρ∞ c_p T∞)`` (m³/s³),
  ``u0 = C_u B^(1/3)`` independent of height and ``g ΔT0 / T∞ = C_T B^(2/3) / z`` (ΔT0·z constant);
  C_T = 2.6 (Yuan & Cox), C_u = 1.66 (Yuan & Cox, as quoted secondarily; pure line-plume theory with a
  top-hat entrainment coefficient α gives C_u = (2α)^(−1/3), C_T = (2α)^(−2/3): α ≈ 0.11-0.13, Richardson &
  Hunt 2022, J. Fluid Mech. 934 A11, gives 1.58-1.65 and 2.5-2.7).
"""
from __future__ import annotations

import math

import numpy as np

from ember_bake.constants import AIR_HEAT_CAPACITY, GRAVITY, ideal_gas_air_density
from ember_bake.errors import SceneError
from ember_bake.scene.curves import is_curve
from ember_bake.study import metrics

G = GRAVITY
CP_KJ = AIR_HEAT_CAPACITY / 1000.0  # kJ/(kg K)
LINE_C_U = 1.66
# The flame counts as present in a layer where a cell of the `flame` grid reaches this: the value from which
# the Blender add-on renders a cell at the soot's colour (FLAME_SOOT_SHARE in dcc/blender/addon.py, which
# Blender imports on its own), so the measured flame height is the height of the flame an artist sees.
VISIBLE_FLAME = 0.1
LINE_C_T = 2.6


def heskestad(q_kw: float, diameter: float, heights, ambient: float = 300.0, qc_kw: float | None = None) -> dict:
    """Heskestad's centreline temperature rise (K) and velocity (m/s) at ``heights`` above the fire's base,
    with the virtual origin and flame height (m)."""
    heights = np.asarray(heights, dtype=np.float64)
    qc = q_kw if qc_kw is None else qc_kw
    rho = ideal_gas_air_density(ambient)
    z0 = 0.083 * q_kw ** 0.4 - 1.02 * diameter
    flame = 0.235 * q_kw ** 0.4 - 1.02 * diameter
    rise = 9.1 * (ambient / (G * CP_KJ ** 2 * rho ** 2)) ** (1 / 3) * qc ** (2 / 3) * (heights - z0) ** (-5 / 3)
    speed = 3.4 * (G / (CP_KJ * rho * ambient)) ** (1 / 3) * qc ** (1 / 3) * (heights - z0) ** (-1 / 3)
    return {"dT": rise, "u": speed, "z0": z0, "flame_height": flame}


MCCAFFREY = (("continuous flame", 0.08, 6.8, 0.5), ("intermittent", 0.2, 1.9, 0.0), ("plume", math.inf, 1.1, -1 / 3))


def mccaffrey(q_kw: float, heights, ambient: float = 300.0) -> dict:
    """McCaffrey's three regimes: temperature rise (K), velocity (m/s) and the regime name per height."""
    heights = np.asarray(heights, dtype=np.float64)
    scaled = heights / q_kw ** 0.4
    rise, speed, regimes = np.zeros_like(heights), np.zeros_like(heights), []
    for n, x in enumerate(scaled):
        for name, upper, kappa, eta in MCCAFFREY:
            if x < upper:
                break
        speed[n] = kappa * x ** eta * q_kw ** 0.2
        rise[n] = ambient / (2 * G) * (kappa / 0.9) ** 2 * x ** (2 * eta - 1)
        regimes.append(name)
    return {"dT": rise, "u": speed, "regime": regimes}


def line_plume(q_kw_per_m: float, heights, ambient: float = 300.0, *, c_u: float = LINE_C_U,
               c_t: float = LINE_C_T) -> dict:
    """The far-field line plume: velocity independent of height, temperature rise ∝ 1/z."""
    heights = np.asarray(heights, dtype=np.float64)
    buoyancy = G * q_kw_per_m * 1e3 / (ideal_gas_air_density(ambient) * CP_KJ * 1e3 * ambient)
    return {"dT": c_t * buoyancy ** (2 / 3) * ambient / G / heights,
            "u": np.full_like(heights, c_u * buoyancy ** (1 / 3)), "B": buoyancy}


def line_constants(q_kw_per_m: float, heights, dT, u, ambient: float = 300.0) -> dict:
    """The measured line-plume constants C_u = u0/B^(1/3) and C_T = g ΔT0 z/(T∞ B^(2/3)) per height."""
    heights = np.asarray(heights, dtype=np.float64)
    buoyancy = G * q_kw_per_m * 1e3 / (ideal_gas_air_density(ambient) * CP_KJ * 1e3 * ambient)
    return {"C_u": np.asarray(u) / buoyancy ** (1 / 3),
            "C_T": G * np.asarray(dT) * heights / (ambient * buoyancy ** (2 / 3))}


def measure_centreline(bake_dir, scene, records, heights, *, since: float) -> dict:
    """Time-averaged centreline temperature rise (K) and vertical velocity (m/s) at ``heights`` over the
    frames at or after ``since`` (s), the heat rate the air actually received there (W, or W/m in 2D: the
    sources' ``air.heat_added_J`` (their temperature cap refuses the rest) and the SPH flame's
    ``flame.heat_to_air_J`` (which a low-Mach air already counts in its own) per frame over the frame time),
    and the mean heat carried up through each height's plane (``heat_flux_W``,
    :func:`metrics.plane_heat_flux`): equal to the received heat above an established plume; and the mean
    flame height ``flame_height_50`` (m, the 50 % intermittency height): from an SPH flame's particles where
    the bake wrote their point cache (:func:`metrics.particle_flame_presence`: the flame's own, independent of
    the air grid), else from the `flame` grid; ``flame_height_50_grid``: always from the `flame` grid, the flame
    a renderer is given (at production 4.7 cm cells sample it coarser than its particles)."""
    from pathlib import Path

    from ember_bake.io.paths import expand
    from ember_bake.io.vdb import read_vdb
    from ember_bake.study.run import plume_axis

    ambient = scene.domain.ambient_temperature
    axis_xz = plume_axis(scene)
    density_model = getattr(scene.air, "density_model", "boussinesq")
    low_mach = density_model == "low_mach"
    samples, fluxes, added, spans, presence, layer_heights = [], [], 0.0, 0.0, [], None
    grid_presence, grid_layer_heights = [], None
    # an SPH flame's own point cache (validate_plume asks for it): the flame height from its particles
    particles, smoothing_length, flame_scale = None, 0.0, 1.0
    points_path = Path(bake_dir) / str(getattr(scene.flame, "points_file", ""))
    if scene.flame.model == "sph" and getattr(scene.flame, "write_points", False) and points_path.is_file():
        from ember_bake.io.points import open_archive
        from ember_bake.solvers.flame import visible_flame_scale

        particles = open_archive(points_path)
        # the flame the bake's `flame` grid shows: each particle's burning mixture (solvers/coupling.splat_fields)
        flame_scale = visible_flame_scale(scene.flame.reaction, scene.flame.stoichiometric_ratio)
        smoothing_length = (float(scene.flame.smoothing_ratio) * float(scene.flame.particle_spacing)
                            * flame_scale ** (1.0 / scene.dimension))
    previous_time = None
    for record in sorted(records, key=lambda r: r["frame"]):
        time_s = float(record["time"])
        if time_s >= since - 1e-9:
            grids = read_vdb(Path(bake_dir) / expand(scene.output.vdb, record["frame"]))["grids"]
            grid = metrics.CellGrid.from_vdb_grid(grids["temperature"])
            samples.append(metrics.centreline_profile(grids["temperature"]["array"], grids["vel"]["array"], grid,
                                                      axis_xz=axis_xz, heights=heights))
            fluxes.append(metrics.plane_heat_flux(grids["temperature"]["array"], grids["vel"]["array"], grid,
                                                  heights=heights, ambient=ambient, density_model=density_model))
            if "flame" in grids:  # the flame as the bake's `flame` grid shows it (what a renderer gets)
                present, grid_layer_heights = metrics.flame_presence(
                    grids["flame"]["array"], metrics.CellGrid.from_vdb_grid(grids["flame"]), VISIBLE_FLAME)
                grid_presence.append(present)
            if particles is not None:  # the SPH flame itself: its particles' interpolant, sampled finer
                points = particles.read_frame(int(record["frame"]), sim_axes=True)
                present, layer_heights = metrics.particle_flame_presence(
                    points["P"], flame_scale * points["widths"].astype(np.float64) ** scene.dimension,
                    points["flame_intensity"],
                    smoothing_length=smoothing_length, dimension=scene.dimension, origin=scene.grid.origin,
                    height=scene.domain.size[1], threshold=VISIBLE_FLAME)
                presence.append(present)
            if previous_time is not None:
                added += float(record["stats"].get("air.heat_added_J", 0.0))
                if not low_mach:  # a low-Mach air books the flame's heat in its own heat_added_J
                    added += float(record["stats"].get("flame.heat_to_air_J", 0.0))
                spans += time_s - previous_time
        previous_time = time_s
    if particles is not None:
        particles.close()
    return {"heights": np.asarray(heights), "frames": len(samples),
            "dT": np.mean([s["temperature"] for s in samples], axis=0) - ambient,
            "u": np.mean([s["velocity"] for s in samples], axis=0),
            "dT_std": np.std([s["temperature"] for s in samples], axis=0),
            "heat_rate_W": added / spans if spans > 0 else math.nan,
            "heat_flux_W": np.mean(fluxes, axis=0),
            "flame_height_50": (metrics.intermittency_height(presence, layer_heights) if presence else
                                (metrics.intermittency_height(grid_presence, grid_layer_heights) if grid_presence
                                 else math.nan)),
            "flame_height_50_grid": (metrics.intermittency_height(grid_presence, grid_layer_heights)
                                     if grid_presence else math.nan)}


def validate_plume(scene_path, out_dir, *, quality: str = "production", seconds: float = 3.0,
                   average_from: float = 1.5, heights=None, overrides=(), preroll: float | None = None) -> dict:
    """Bake ``scene_path`` (in this process) for ``seconds`` and compare its time-averaged centreline above
    the first source with the correlations: Heskestad and McCaffrey in 3D, the line plume in 2D. Returns
    the measured profile, the correlations, their ratios (solver / correlation), the heat carried through each
    height over the heat received (``heat_flux_ratio``: 1 above an established plume) and the bake's cost.

    ``seconds`` and ``average_from`` count from the first written frame, after ``preroll`` s of burning
    (default: the scene's own ``scene.preroll``, so the plume is established; 0 measures from ignition, where
    the plume's head and then the heat its start-up stored still pass the upper heights for seconds)."""
    from ember_bake.bake import Baker
    from ember_bake.scene import load_scene

    if preroll is not None:
        overrides = [f"scene.preroll={float(preroll)!r}", *overrides]
    base = load_scene(scene_path, overrides=list(overrides), quality=quality)
    if base.flame.model == "sph":  # the flame height is read from the particles (measure_centreline)
        overrides = [*overrides, "flame.write_points=true"]
    if base.flame.sources and is_curve(base.flame.sources[0].heat_release_rate):
        raise SceneError("flame.sources[0].heat_release_rate is keyed: the plume correlations are for a steady "
                         "fire; give one heat release rate to validate against them")
    last = base.scene.frame_start + math.ceil(seconds * base.fps - 1e-9) - 1
    scene = load_scene(scene_path, overrides=list(overrides) + [f"scene.frame_end={last}"], quality=quality)
    first = min(last, scene.scene.frame_start + max(0, math.floor(average_from * scene.fps + 1e-9) - 2))
    summary = Baker(scene, out_dir=out_dir, frames=(first, last), overwrite=True).run()  # pre-roll unwritten
    records = [{"frame": r.frame, "time": r.time, "stats": r.stats} for r in summary.frames]
    source = scene.flame.sources[0]
    q_nominal = float(source.heat_release_rate) / 1e3  # kW (2D: kW/m)
    # what the air should receive: (1 - chi_r) Q, the radiated fraction leaving the scene (docs/flame.md; both
    # flame models)
    radiated = float(scene.flame.radiative_fraction)
    q_convective = q_nominal * (1.0 - radiated)
    if heights is None:
        heights = [1.0, 1.5, 2.0, 2.5]
    measured = measure_centreline(out_dir, scene, records, heights, since=average_from)
    q_delivered = measured["heat_rate_W"] / 1e3
    ambient = scene.domain.ambient_temperature
    out = {"scene": scene.scene.name, "quality": quality, "dimension": scene.dimension,
           "resolution": scene.domain.resolution, "dx": scene.grid.dx, "seconds": seconds,
           "average_from": average_from, "q_nominal_kW": q_nominal, "q_convective_kW": q_convective,
           "q_delivered_kW": q_delivered, "preroll_s": float(scene.preroll_time),
           "heat_flux_ratio": measured["heat_flux_W"] / 1e3 / q_delivered,
           "heights": np.asarray(heights), "measured": measured, "wall_s": summary.wall_s,
           "viscosity": scene.air.viscosity, "thermal_diffusivity": scene.air.thermal_diffusivity}
    if scene.dimension == 3:
        diameter = (2.0 * float(source.radius) if source.shape in ("disk", "cylinder", "sphere")
                    else float(max(source.size[0], source.size[2])))
        out["diameter"] = diameter
        # Heskestad: the virtual origin and flame height from the whole Q, the plume from its convective part
        for name, model in (("heskestad", heskestad(q_nominal, diameter, heights, ambient, qc_kw=q_delivered)),
                            ("mccaffrey", mccaffrey(q_delivered, heights, ambient))):
            out[name] = model
            out[name + "_ratio_dT"] = measured["dT"] / model["dT"]
            out[name + "_ratio_u"] = measured["u"] / model["u"]
    else:
        model = line_plume(q_delivered, heights, ambient)
        out["line"] = model
        out["line_ratio_dT"] = measured["dT"] / model["dT"]
        out["line_ratio_u"] = measured["u"] / model["u"]
        out["line_constants"] = line_constants(q_delivered, heights, measured["dT"], measured["u"], ambient)
    return out
