"""Spherical k-means of the cluster review."""

from __future__ import annotations

import numpy as np

from relabel.cluster import spherical_kmeans


def test_kmeans_seeding_survives_cosines_that_round_above_one():
    # unit vectors whose self-cosine rounds to 1 + 2e-16: as many clusters as points used to crash the
    # k-means++ seeding ("Probabilities are not non-negative"), e.g. `steer relabel SRC --review` on 6 episodes
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    assert (np.einsum("ij,ij->i", x, x) > 1.0).any()
    cents, assign = spherical_kmeans(x, 50)
    assert cents.shape == (50, 3) and sorted(set(assign.tolist())) == list(range(50))
    np.testing.assert_allclose(np.linalg.norm(cents, axis=1), 1.0)


def test_kmeans_separates_well_separated_directions():
    rng = np.random.default_rng(1)
    modes = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    x = np.repeat(modes, 20, axis=0) + rng.normal(0, 0.05, size=(60, 3))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    cents, assign = spherical_kmeans(x, 3)
    assert all(len(set(assign[i * 20 : (i + 1) * 20].tolist())) == 1 for i in range(3))
    assert len(set(assign.tolist())) == 3
    np.testing.assert_allclose(np.sort(np.abs(cents @ modes.T).max(axis=1)), 1.0, atol=0.01)
