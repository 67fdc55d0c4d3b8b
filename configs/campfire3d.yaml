# A 3D campfire: a 50 kW, 0.5 m pile burning as the paper's SPH flame, heating a variable-density 3D air grid; embers with the paper's model (its drag,
# density and cooling, extinguished below 1000 K in flight), with a campfire's births and landings as extensions
# (docs/embers.md, "A campfire's embers"): sparks of a lognormal size (median 2 mm), launched in a cone, carried by
# the unresolved turbulence, landing on the ground where they stay and fade out at 750 K.
scene:
  name: campfire3d
  dimension: 3
  frame_start: 1001
  frame_end: 1048
  seed: 1
  preroll: 3.0             # s burning before frame_start, not written (the 3D default)
domain:
  size: [2.0, 3.0, 2.0]
  ambient_temperature: 300
air:
  model: grid
  # A fire plume is turbulent; a grid of 5-10 cells across the fire resolves only its largest eddies. The
  # plume closure (docs/air.md, Turbulence) gives the rest their eddy viscosity from the resolved plume itself,
  # nu_t = 0.028 w0 r1/2 per layer (Prandtl's free-shear model with the round jet's constant; Pr_t 0.6), so it
  # grows with the fire and with height: over this 50 kW fire about 0.008 m^2/s at 0.26 m, 0.02 at 1.5 m and
  # 0.03 at 2.5 m. The LES closures (deardorff, smagorinsky) leave a laminar plume at this resolution, and a
  # hand-set constant fits one fire only (docs/validation.md).
  turbulence: plume
  # Variable density (docs/air.md): heat at the gas's own density, so a flame's 1000 K gas holds the heat it
  # really holds (Boussinesq would need twice the heat to be as hot near the fire).
  density_model: low_mach
  boundaries: {x_min: open, x_max: open, y_min: wall, y_max: open, z_min: open, z_max: open}
flame:
  # The paper's flame: SPH particles of burning gas (docs/flame.md) emitted from the pile, heating and pushing the
  # air. `model: none` is the cheap option: the pile heats the air directly (docs/air.md).
  model: sph
  particle_spacing: 0.03     # m: ~4 particles per air cell (dx 4.7 cm at production); 0.02 costs 2.3x as much
  # heat_transfer: direct (the default): what the gas burns heats the air cell it burns in (docs/flame.md)
  sources:
    - shape: cylinder
      center: [0.0, 0.0, 0.0]
      radius: 0.25
      height: 0.15
      heat_release_rate: 50 kW
      temperature: 1200      # used by `model: none` (its cap); the SPH gas leaves the pile at its ignition temperature
      flicker: 0.5           # `model: none`: where the bed burns moves about (kernels/source_flicker.py)
embers:
  model: paper             # drag_density ember, cooling paper, density 500 kg/m^3, extinction 1000 K
  birth:
    rate: 150              # extension of the paper's 40/s: about 100-200 alive at once
    diameter: {distribution: lognormal, median: 2 mm, sigma: 0.5}   # extension (the paper: one 25 mm size)
    launch: {speed: 2.0, speed_spread: 0.5, cone_angle: 0.6}        # extension (the paper: born at rest)
  # Extension: the unresolved eddies, of the order of the plume's eddy viscosity (0.01-0.03 m^2/s; 0.02 = u' l,
  # 0.5 m/s x 0.04 m): rms u' = 0.5 m/s with T_L = l / u' = 0.08 s, so the embers diffuse about as the air's heat does
  # (u'^2 T_L = 0.02 m^2/s).
  dispersion: {enabled: true, velocity: 0.5, time_scale: 0.08}
  # Extension: the ground and the pile are solid for embers; one landing on them stays there, cools by the paper's
  # law and fades out at 750 K (a dull red glow) instead of the 1000 K of flying embers.
  collisions: {ground: true, sources: true, landing: stick, fade_temperature: 750}
output:
  vdb: vdb/campfire3d.$F4.vdb
  embers: campfire3d.embers.h5
  grids: [temperature, vel, heat, flame, density]   # density only where air.smoke is on
