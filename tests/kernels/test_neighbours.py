"""The cell-grid neighbour search against brute force (fixed seeds), in 2D and 3D."""
import numpy as np
import pytest

from ember_bake.kernels.neighbours import brute_force_lists, build_cell_grid, neighbour_lists, stable_order_by_cell


def _random_points(seed, n, dimension, spread=1.0):
    rng = np.random.default_rng(seed)
    points = rng.uniform(-spread, spread, size=(n, 3))
    if dimension == 2:
        points[:, 2] = 0.0
    return points


@pytest.mark.parametrize("reach", [1, 2, 3])
@pytest.mark.parametrize("dimension", [2, 3])
@pytest.mark.parametrize("seed", [1, 2])
def test_matches_brute_force(dimension, seed, reach):
    points = _random_points(seed, 1500, dimension)
    radius = 0.25 if dimension == 3 else 0.06
    offsets, neighbours = neighbour_lists(positions=points, radius=radius, dimension=dimension, reach=reach)
    ref_offsets, ref_neighbours = brute_force_lists(positions=points, radius=radius)
    assert ref_offsets[-1] > 3 * len(points)  # the test has real neighbours to find
    np.testing.assert_array_equal(offsets, ref_offsets)
    np.testing.assert_array_equal(neighbours, ref_neighbours)


def test_clustered_points_and_coarsened_cells():
    """A few far-away points force larger cells (bounded cell budget); the answer must not change."""
    points = _random_points(3, 800, 3, spread=0.2)
    points[:5] *= 400.0
    grid = build_cell_grid(positions=points, radius=0.05, dimension=3)
    assert grid.cell_size > 0.05
    assert np.prod(grid.dims) <= max(4096, 8 * len(points))
    offsets, neighbours = neighbour_lists(positions=points, radius=0.05)
    ref_offsets, ref_neighbours = brute_force_lists(positions=points, radius=0.05)
    np.testing.assert_array_equal(offsets, ref_offsets)
    np.testing.assert_array_equal(neighbours, ref_neighbours)


def test_counting_sort_is_a_stable_permutation_by_cell():
    points = _random_points(4, 2000, 3)
    grid = build_cell_grid(positions=points, radius=0.1)
    assert sorted(grid.order.tolist()) == list(range(len(points)))
    cells = grid.cell_of[grid.order]
    assert np.all(np.diff(cells) >= 0)
    same = np.diff(cells) == 0
    assert np.all(np.diff(grid.order)[same] > 0)  # stable: input order kept inside a cell
    counts = np.bincount(grid.cell_of, minlength=np.prod(grid.dims))
    np.testing.assert_array_equal(np.diff(grid.cell_start), counts)


def test_empty_and_single():
    offsets, neighbours = neighbour_lists(positions=np.zeros((0, 3)), radius=0.1)
    assert offsets.tolist() == [0] and neighbours.size == 0
    offsets, neighbours = neighbour_lists(positions=np.zeros((1, 3)), radius=0.1)
    assert offsets.tolist() == [0, 0]


@pytest.mark.parametrize("cell_count", [1, 50, 10**9])  # one cell, the counting sort, the argsort fallback
def test_stable_order_by_cell_is_numpy_stable_argsort(cell_count):
    rng = np.random.default_rng(3)
    cells = rng.integers(0, min(cell_count, 40), size=1000)  # many ties: stability matters
    order = stable_order_by_cell(cells, cell_count)
    assert order.dtype == np.int64
    np.testing.assert_array_equal(order, np.argsort(cells, kind="stable"))
