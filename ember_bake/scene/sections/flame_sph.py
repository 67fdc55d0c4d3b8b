"""The SPH flame's own keys, merged into the ``flame`` section (used when ``flame.model: sph``).

Every equation these constants enter is stated in ``docs/flame.md``; the defaults are a small wood/campfire
flame (wood volatiles, premixed at the stoichiometric ratio as Yoshida & Fujishiro 2023 assume).
"""
from ember_bake.scene.schema import Key, PerDimension


def emitted_fuel_fraction(reaction: str, stoichiometric_ratio: float) -> float:
    """Y0, the fuel mass fraction of the gas the sources emit (docs/flame.md, Particles): the premixed gas
    1 / (1 + s), the non-premixed volatiles (``reaction: oxygen_limited``) 1."""
    return 1.0 if reaction == "oxygen_limited" else 1.0 / (1.0 + float(stoichiometric_ratio))


FLAME_SPH_KEYS = [
    # particles and the SPH gas
    Key("particle_spacing", float, PerDimension(0.01, 0.02), unit="m", min=0.0, exclusive_min=True,
        doc="Spacing of the emitted gas particles; a particle's mass is rho_emit * spacing^d."),
    Key("smoothing_ratio", float, PerDimension(1.3, 1.1), min=0.5, max=4.0,
        doc="SPH smoothing length h over particle spacing (cubic-spline support 2h: ~21 neighbours in 2D, ~45 in 3D)."),
    Key("gas_density", float, 1.2, unit="kg/m^3", min=0.0, exclusive_min=True,
        doc="Density of the unburnt fuel-air mixture at the ambient temperature."),
    Key("thermal_expansion", bool, True,
        doc="The gas's rest density falls as 1/T (ideal gas at one pressure): hot gas expands."),
    Key("sound_speed", float, 8.0, unit="m/s", min=0.0, exclusive_min=True,
        doc="Artificial sound speed of the weakly compressible gas (stiffness c^2; sets the CFL step)."),
    Key("viscosity", float, 1e-4, unit="m^2/s", min=0.0, doc="Kinematic viscosity of the gas (physical term)."),
    Key("artificial_viscosity", float, 0.1, min=0.0, doc="Monaghan's artificial viscosity alpha (approaching pairs)."),
    Key("thermal_diffusivity", float, 2e-4, unit="m^2/s", min=0.0,
        doc="Heat diffusion between particles (SPH Laplacian)."),
    Key("specific_heat", float, 1200.0, unit="J/(kg K)", min=0.0, exclusive_min=True,
        doc="Specific heat of the burning gas."),
    # combustion
    Key("heat_of_combustion", float, 1.5e7, unit="J/kg", min=0.0, exclusive_min=True,
        doc="Heat released per kg of fuel (wood volatiles ~15 MJ/kg); fuel mass flow = Q / this."),
    Key("stoichiometric_ratio", float, 5.7, min=0.0,
        doc="kg of air per kg of fuel in the premixed gas; the fuel mass fraction at emission is 1/(1+this)."),
    Key("reaction", str, "premixed", choices={
        "premixed": "the gas carries its own air (Yoshida & Fujishiro's assumption): it burns where it is",
        "oxygen_limited": "non-premixed: the gas's fuel burns only as fast as the air around it brings oxygen "
                          "(FDS's eddy dissipation), the air grid carrying its burnt fraction"},
        doc="How the fuel meets its oxygen (docs/flame.md, Reaction); `oxygen_limited` needs `air.model: grid` "
            "and `heat_transfer: direct`."),
    Key("dispersion", bool, False,
        doc="The air's unresolved eddies carry the gas particles on a random walk with the air's own heat "
            "diffusivity (kappa + nu_t / Pr_t), so the fuel mixes as the heat does (docs/flame.md, Dispersion); "
            "needs `air.model: grid`."),
    Key("ignition_temperature", float, 600.0, unit="K", min=0.0, exclusive_min=True,
        doc="Fuel reacts only at or above this temperature."),
    Key("emission_temperature", float, None, unit="K", min=0.0, exclusive_min=True, nullable=True,
        doc="Temperature of the gas leaving the fuel surface; unset: the ignition temperature."),
    Key("pre_exponential", float, 200.0, unit="1/s", min=0.0,
        doc="Arrhenius rate constant A of k(T) = A exp(-T_a / T)."),
    Key("mixing_time_factor", float, 1.0, min=0.0,
        doc="C of the mixing time C sqrt(D*/g) that limits the burning rate (D*: the fire's characteristic "
            "diameter from its total Q); 0: chemistry alone. 1.0 puts the shipped 3D campfire's mean (50 % "
            "intermittency) flame height on Heskestad's (docs/flame.md)."),
    Key("mixing_length", str, "fire", choices={
        "fire": "D*, the fire's characteristic diameter from its total heat release rate",
        "bed": "the fuel bed's diameter (of a disk as large as the sources' footprints): the engulfing eddies of "
               "a fire's base scale with it, whatever Q"},
        doc="The length L of the mixing time C sqrt(L/g) (docs/flame.md, Reaction)."),
    Key("activation_temperature", float, 1000.0, unit="K", min=0.0,
        doc="Arrhenius activation temperature T_a."),
    # coupling with the air
    Key("buoyancy", float, 1.0, min=0.0,
        doc="Scale of the buoyant acceleration g (T - T_air) / T on the particles."),
    Key("drag_time", float, 0.05, unit="s", min=0.0,
        doc="Relaxation time of a particle's velocity toward the air's (entrainment); 0 disables."),
    Key("heat_transfer", str, "direct", choices={
        "direct": "each particle's reaction heat goes into the air cells where it burns; the particles carry the "
                  "fuel at the air's temperature, so the gas's heat is held once, by the grid",
        "exchange": "the particles hold their own heat and exchange it with the air over heat_exchange_time "
                    "(before 2026-12-24: the gas's heat capacity counted twice, the fire's heat reached the air "
                    "too high; docs/validation.md)"},
        doc="How the burning gas's heat reaches the air grid (docs/flame.md, Coupling)."),
    Key("heat_exchange_time", float, 0.2, unit="s", min=0.0,
        doc="`heat_transfer: exchange`: relaxation time of a particle's temperature toward the air's (heat into "
            "the grid); 0 disables."),
    # life and death
    Key("burnt_fraction", float, 0.02, min=0.0, max=1.0,
        doc="A particle is burnt when its fuel falls below this fraction of the emitted fuel."),
    Key("removal_excess_temperature", float, 30.0, unit="K", min=0.0,
        doc="A burnt particle is removed once within this of the air's temperature."),
    Key("max_age", float, 3.0, unit="s", min=0.0, exclusive_min=True, doc="Particles older than this are removed."),
    Key("max_substeps", int, 64, min=1, max=1000,
        doc="The flame may cut an air step into this many stable SPH substeps (max_dt = this * stable step, and "
            "no longer than the fastest particle takes to cross an air cell): the SPH's acoustic step, not the "
            "air's, is the short one."),
    Key("write_points", bool, False,
        doc="Also write the SPH particles as their own point cache (for point-sprite rendering)."),
    Key("points_file", str, "flame.points.h5",
        doc="Path of that point cache (HDF5, the ember archive's format) in the bake directory."),
]
