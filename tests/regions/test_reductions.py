"""Region reductions against the straightforward computations they replace."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from rlseg_core.regions.reductions import components, connected_groups


def _scipy_groups(n, edges):
    edges = np.asarray(edges).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


@pytest.mark.parametrize("seed", range(6))
def test_connected_groups_number_components_as_scipy_does(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 300))
    edges = rng.integers(0, n, size=(int(rng.integers(0, 2 * n)), 2))
    np.testing.assert_array_equal(connected_groups(n, edges), _scipy_groups(n, edges))
    # a long path in shuffled order: many rounds of propagation
    order = rng.permutation(n)
    path = np.stack([order[:-1], order[1:]], axis=1)
    assert (connected_groups(n, path) == 0).all()


def test_components_of_real_masks_match_scipy(train_features):
    for features in train_features[:5]:
        e = features.edges
        for cid in (1, 2, 5):
            mask = features.label_hist.argmax(axis=1) == cid
            comp = components(features, mask)
            keep = mask[e[:, 0]] & mask[e[:, 1]]
            groups = _scipy_groups(features.n_regions, e[keep])
            assert (comp[~mask] == -1).all()
            if mask.any():
                expected = np.unique(groups[mask], return_inverse=True)[1]
                np.testing.assert_array_equal(comp[mask], expected)
