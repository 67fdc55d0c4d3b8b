# The paper's setting (Yoshida & Fujishiro): a 2D campfire whose buoyant plume carries embers.
# Table 1 parameters: dt 1e-3 s, A_p 5e-4 m^2, rho_p 500 kg/m^3, rho_a 1.0 kg/m^3, mu 2.1e-5 Pa s;
# the paper's drag (rho_p in the drag term) and cooling (k = 1.5e-4 per 1 ms step, T_s = 300 K,
# born at 1100-1200 K, extinguished below 1000 K in flight). Births uniform in time and over the fuel surface.
# Extensions beyond the paper, marked below (docs/embers.md, "A campfire's embers"): more births, a lognormal size
# (median 2 mm instead of the paper's 25 mm), launch velocities in a cone, the unresolved turbulence, and landing:
# an ember that lands on the ground or the pile stays there, cools by the paper's law and fades out at 750 K.
scene:
  name: campfire2d
  dimension: 2
  fps: 24
  frame_start: 1001
  frame_end: 1048          # 2 s
  seed: 1
  preroll: 3.5             # s burning before frame_start, not written (the 2D default)
domain:
  size: [2.0, 3.0]         # m: 2 m wide, 3 m tall, ground at y = 0
  ambient_temperature: 300
air:
  model: grid
  # A fire plume is turbulent; the grid resolves only its largest eddies. Here a constant eddy viscosity and
  # diffusivity of order u' l ~ 0.5 m/s x 0.04 m stand for the rest (without them the plume stays a thin
  # laminar jet). The LES closure (turbulence: deardorff, docs/air.md) computes it per cell instead; at this
  # resolution its plume is not yet within the validation's bands (docs/validation.md), so it is not the default.
  turbulence: constant
  viscosity: 0.02
  thermal_diffusivity: 0.02
  boundaries: {x_min: open, x_max: open, y_min: wall, y_max: open}
flame:
  # The paper's flame: SPH particles of burning gas (docs/flame.md) emitted from the pile, heating and pushing the
  # air. `model: none` is the cheap option: the pile heats the air directly (docs/air.md).
  model: sph
  # heat_transfer: direct (the default): what the gas burns heats the air cell it burns in (the cell is the same
  # gas), so the air is heated where the fuel burns; the plume then follows the line-plume law (docs/validation.md).
  sources:
    - shape: box           # the burning wood: a 0.5 m wide, 0.15 m tall pile on the ground
      center: [0.0, 0.075]
      size: [0.5, 0.15]
      heat_release_rate: 100 kW   # per metre of depth in 2D (a 50 kW, 0.5 m campfire)
      temperature: 1200      # used by `model: none` (its cap); the SPH gas leaves the pile at its ignition temperature
      flicker: 0.5           # `model: none`: where the bed burns moves about (kernels/source_flicker.py)
embers:
  model: paper             # drag_density ember, cooling paper; sizes, launch, turbulence, contacts: below
  dt: 1.0e-3
  density: 500
  cross_section_area: 5.0e-4   # the paper's size: explicit embers; births take birth.diameter below
  air_density: 1.0
  air_viscosity: 2.1e-5
  surrounding_temperature: 300
  extinction_temperature: 1000
  birth:
    temperature_min: 1100
    temperature_max: 1200
    rate: 150                                                       # extension (was 40/s)
    diameter: {distribution: lognormal, median: 2 mm, sigma: 0.5}   # extension (the paper: 25.2 mm)
    launch: {speed: 2.0, speed_spread: 0.5, cone_angle: 0.6}        # extension (the paper: born at rest)
  cooling: {model: paper, coefficient: 1.5e-4, reference_dt: 1.0e-3}
  dispersion: {enabled: true, velocity: 0.5, time_scale: 0.08}      # extension: u'^2 T_L = the air's 0.02 m^2/s
  collisions: {ground: true, sources: true, landing: stick, fade_temperature: 750}   # extension
output:
  vdb: vdb/campfire2d.$F4.vdb
  embers: campfire2d.embers.h5
  grids: [temperature, vel, heat, flame, density]   # density only where air.smoke is on
