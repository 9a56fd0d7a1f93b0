"""fusion.components: the connected components regions() labels, numbered as scipy's
connected_components numbers them (by each component's smallest node)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from sonard.mapping.fusion import components, regions


def _scipy(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    g = coo_matrix((np.ones(a.size), (a, b)), shape=(n, n))
    return np.asarray(connected_components(g, directed=False)[1])


def test_components_equal_scipy_on_random_graphs_and_chains() -> None:
    rng = np.random.default_rng(7)
    for t in range(400):
        n = int(rng.integers(1, 60))
        if t % 2:  # a long chain in random order: many propagation rounds
            perm = rng.permutation(n)
            a, b = perm[:-1].astype(np.intp), perm[1:].astype(np.intp)
        else:
            e = int(rng.integers(0, 2 * n))
            a = rng.integers(0, n, e).astype(np.intp)
            b = rng.integers(0, n, e).astype(np.intp)
        np.testing.assert_array_equal(components(n, a, b), _scipy(n, a, b))


def test_components_without_edges_are_singletons() -> None:
    none = np.zeros(0, dtype=np.intp)
    np.testing.assert_array_equal(components(4, none, none), [0, 1, 2, 3])


def test_regions_link_collinear_pieces_and_separate_far_ones() -> None:
    ends = np.array([
        [[0.0, 0.0], [1.0, 0.0]],
        [[1.1, 0.0], [2.0, 0.0]],  # 0.1 m after the first: linked
        [[8.0, 5.0], [9.0, 5.0]],  # far away: its own region
    ])
    labels = regions(ends, 0.3)
    assert labels[0] == labels[1] != labels[2]
    assert labels.tolist() == [0, 0, 1]


def test_regions_dense_and_tree_links_give_the_same_labels(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Small neighbourhoods take every pair's distance at once, large ones the k-d tree: the
    same links (the same hypot per pair), so the same labels — on random maps with rounded
    coordinates (pairs exactly at the link distance) and shared end points."""
    from sonard.mapping import fusion

    rng = np.random.default_rng(3)
    for t in range(600):
        n = int(rng.integers(2, 40))
        ends = np.round(rng.uniform(0.0, 4.0, (n, 2, 2)), int(rng.integers(1, 4)))
        if t % 3 == 0:
            ends[1:, 0] = ends[:-1, 1]
        link = float(rng.choice([0.1, 0.25, 0.3, 0.5]))
        monkeypatch.setattr(fusion, "_DENSE_NODES", 10**9)
        dense = regions(ends, link)
        monkeypatch.setattr(fusion, "_DENSE_NODES", 0)
        np.testing.assert_array_equal(dense, regions(ends, link))
