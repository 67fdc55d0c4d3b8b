"""SPH sums: lattice density, the heat Laplacian on a quadratic field, and exact pair conservation."""
import numba
import numpy as np
import pytest

from ember_bake.kernels.neighbours import brute_force_lists, build_cell_grid
from ember_bake.kernels.sph import SUPPORT, kernel, pressure_from_density, sph_density, sph_forces


def _lattice(dimension, spacing, count):
    axis = (np.arange(count) - (count - 1) / 2) * spacing
    mesh = np.meshgrid(*([axis] * dimension), indexing="ij")
    points = np.zeros((mesh[0].size, 3))
    for a in range(dimension):
        points[:, a] = mesh[a].ravel()
    return points


def _sorted(points, h, dimension, reach=2):
    grid = build_cell_grid(positions=points, radius=SUPPORT * h, dimension=dimension, reach=reach)
    return points[grid.order], grid, grid.order


@pytest.mark.parametrize("dimension", [2, 3])
def test_lattice_density_is_mass_over_cell_volume(dimension):
    spacing, h = 0.01, 0.012
    points, grid, _ = _sorted(_lattice(dimension, spacing, 21 if dimension == 2 else 13), h, dimension)
    mass = np.full(len(points), 1.2 * spacing ** dimension)
    rho, table = sph_density(positions=points, mass=mass, grid=grid, h=h, dimension=dimension)
    interior = np.all(np.abs(points[:, :dimension]) < 3 * spacing, axis=1)
    np.testing.assert_allclose(rho[interior], 1.2, rtol=5e-3)
    assert rho[~interior].min() < 1.0  # deficient at the free edge, as SPH summation is


@pytest.mark.parametrize("dimension", [2, 3])
def test_heat_term_is_the_laplacian(dimension):
    """kappa = 1 on T = x^2 + y^2 (+ z^2): Laplacian 2 d in the interior of a uniform lattice."""
    spacing, h = 0.01, 0.013
    points, grid, _ = _sorted(_lattice(dimension, spacing, 25 if dimension == 2 else 15), h, dimension)
    n = len(points)
    mass = np.full(n, spacing ** dimension)
    rho, table = sph_density(positions=points, mass=mass, grid=grid, h=h, dimension=dimension)
    temperature = np.sum(points ** 2, axis=1)
    _, heating = sph_forces(positions=points, velocities=np.zeros((n, 3)), mass=mass, density=rho,
                            pressure=np.zeros(n), temperature=temperature, neighbours=table, h=h, dimension=dimension,
                            viscosity=0.0, artificial_viscosity=0.0, sound_speed=0.0, diffusivity=1.0)
    interior = np.all(np.abs(points[:, :dimension]) < 3 * spacing, axis=1)
    np.testing.assert_allclose(heating[interior], 2.0 * dimension, rtol=0.03)


@pytest.mark.parametrize("dimension", [2, 3])
def test_pair_terms_conserve_momentum_and_heat(dimension):
    rng = np.random.default_rng(11)
    n = 3000 if dimension == 3 else 1200
    points = rng.uniform(-0.1, 0.1, size=(n, 3))
    if dimension == 2:
        points[:, 2] = 0.0
    h = 0.012 if dimension == 3 else 0.006
    points, grid, _ = _sorted(points, h, dimension)
    velocities = rng.normal(size=(n, 3))
    if dimension == 2:
        velocities[:, 2] = 0.0
    mass = rng.uniform(0.5, 1.5, n) * 1e-6
    rho, table = sph_density(positions=points, mass=mass, grid=grid, h=h, dimension=dimension)
    pressure = pressure_from_density(density=rho, rest_density=0.5 * rho.mean(), sound_speed=10.0)
    assert np.count_nonzero(pressure) > n // 2
    temperature = rng.uniform(300, 2000, n)
    acc, heating = sph_forces(positions=points, velocities=velocities, mass=mass, density=rho, pressure=pressure,
                              temperature=temperature, neighbours=table, h=h, dimension=dimension, viscosity=1e-3,
                              artificial_viscosity=0.1, sound_speed=10.0, diffusivity=1e-3)
    momentum = (mass[:, None] * acc).sum(axis=0)
    scale = (mass[:, None] * np.abs(acc)).sum(axis=0).max()
    assert np.all(np.abs(momentum) < 1e-12 * scale)
    assert abs((mass * heating).sum()) < 1e-12 * (mass * np.abs(heating)).sum()
    if dimension == 2:
        assert np.all(acc[:, 2] == 0.0)


@pytest.mark.parametrize("reach", [1, 2])
@pytest.mark.parametrize("dimension", [2, 3])
def test_density_pass_neighbour_table_matches_brute_force(dimension, reach):
    rng = np.random.default_rng(20 + reach)
    points = rng.uniform(-0.1, 0.1, size=(2000, 3))
    if dimension == 2:
        points[:, 2] = 0.0
    h = 0.01 if dimension == 3 else 0.004
    points, grid, _ = _sorted(points, h, dimension, reach)
    mass = np.ones(len(points))
    rho, table = sph_density(positions=points, mass=mass, grid=grid, h=h, dimension=dimension, width=2)
    assert table.table.shape[1] > table.counts.max() > 2  # widened itself
    ref_offsets, ref = brute_force_lists(positions=points, radius=SUPPORT * h)
    partners = [[] for _ in range(len(points))]  # the half table (j > i, each pair once), made symmetric
    for i in range(len(points)):
        for j in table.table[i, :table.counts[i]]:
            assert j > i
            partners[i].append(j)
            partners[j].append(i)
    for i in range(len(points)):
        np.testing.assert_array_equal(np.sort(partners[i]), ref[ref_offsets[i]:ref_offsets[i + 1]])
    brute = np.array([np.sum(kernel(r=np.linalg.norm(points - p, axis=1), h=h, dimension=dimension))
                      for p in points[:50]])
    np.testing.assert_allclose(rho[:50], brute, rtol=1e-12)


def _passes(points, h, dimension, rng):
    """Both pair passes on sorted random particles, forced parallel (serial_below=0)."""
    points, grid, _ = _sorted(points, h, dimension)
    n = len(points)
    velocities = rng.normal(size=(n, 3))
    if dimension == 2:
        velocities[:, 2] = 0.0
    mass = rng.uniform(0.5, 1.5, n) * 1e-6
    temperature = rng.uniform(300, 2000, n)
    rho, table = sph_density(positions=points, mass=mass, grid=grid, h=h, dimension=dimension, serial_below=0)
    pressure = pressure_from_density(density=rho, rest_density=0.5 * rho.mean(), sound_speed=10.0)
    acc, heating = sph_forces(positions=points, velocities=velocities, mass=mass, density=rho, pressure=pressure,
                              temperature=temperature, neighbours=table, h=h, dimension=dimension, viscosity=1e-3,
                              artificial_viscosity=0.1, sound_speed=10.0, diffusivity=1e-3, serial_below=0)
    return rho, table, acc, heating


@pytest.mark.parametrize("dimension", [2, 3])
def test_partners_stay_in_their_slab_or_the_next(dimension):
    """The invariant the parallel passes rest on: every partner j > i of a particle of slab s is in slab s or
    s + 1, so the even slabs (then the odd ones) never write the same particle."""
    rng = np.random.default_rng(5)
    points = rng.uniform(-0.1, 0.1, size=(4000, 3))
    if dimension == 2:
        points[:, 2] = 0.0
    h = 0.008 if dimension == 3 else 0.004
    _, table, _, _ = _passes(points, h, dimension, rng)
    starts = table.slab_start
    assert starts[0] == 0 and starts[-1] == len(points) and len(starts) - 1 >= 6
    slab = np.searchsorted(starts, np.arange(len(points)), side="right") - 1
    for i in range(len(points)):
        partners = table.table[i, :table.counts[i]]
        assert np.all((slab[partners] == slab[i]) | (slab[partners] == slab[i] + 1))


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs NUMBA_NUM_THREADS >= 2")
@pytest.mark.parametrize("dimension", [2, 3])
def test_pair_passes_are_bitwise_identical_on_one_and_two_threads(dimension):
    results = []
    previous = numba.get_num_threads()
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            rng = np.random.default_rng(17)
            points = rng.uniform(-0.1, 0.1, size=(6000 if dimension == 3 else 3000, 3))
            if dimension == 2:
                points[:, 2] = 0.0
            results.append(_passes(points, 0.01 if dimension == 3 else 0.004, dimension, rng))
    finally:
        numba.set_num_threads(previous)
    (rho1, t1, acc1, heat1), (rho2, t2, acc2, heat2) = results
    assert len(t1.slab_start) - 1 >= 6  # several slabs in each phase
    np.testing.assert_array_equal(rho1, rho2)
    np.testing.assert_array_equal(t1.counts, t2.counts)
    for i in range(len(rho1)):
        np.testing.assert_array_equal(t1.table[i, :t1.counts[i]], t2.table[i, :t2.counts[i]])
    np.testing.assert_array_equal(acc1, acc2)
    np.testing.assert_array_equal(heat1, heat2)
    assert np.count_nonzero(acc1) > acc1.size // 2 and np.count_nonzero(heat1) > heat1.size // 2
