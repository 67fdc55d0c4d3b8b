"""Physical constants, in SI units, defined once for every solver, kernel and study.

numba kernels read them as compile-time constants (module globals), so a kernel that imports one from here
compiles exactly as with a literal.
"""
GRAVITY = 9.81  # m/s^2, standard gravity, along -y in simulation axes
STEFAN_BOLTZMANN = 5.670374419e-8  # W/(m^2 K^4), CODATA 2018 (exact from the SI defining constants)
ATMOSPHERE = 101325.0  # Pa, the air's (constant) thermodynamic pressure
GAS_CONSTANT_AIR = 287.05  # J/(kg K), specific gas constant of dry air
AIR_HEAT_CAPACITY = 1005.0  # J/(kg K), c_p of dry air near 300 K
AIR_OXYGEN_MASS_FRACTION = 0.232  # kg O2 per kg of dry air
# kg/m^3: the ambient density the fire-plume correlations' D* = (Q / (rho c_p T sqrt(g)))^(2/5) is quoted with
# (Heskestad; McCaffrey), a fixed number of the correlation rather than the scene's air
CORRELATION_AIR_DENSITY = 1.2


def ideal_gas_air_density(temperature: float) -> float:
    """Density (kg/m^3) of dry air at ``temperature`` (K) and :data:`ATMOSPHERE`: rho = p / (R T)."""
    return ATMOSPHERE / (GAS_CONSTANT_AIR * float(temperature))
