"""The compiled 3-vector dot products are numpy's, to the bit (vfix._numpy_dot)."""

from __future__ import annotations

import numpy as np
from numba import njit

from vfix._numpy_dot import dot3, einsum_dot3


@njit  # not cached: a change in vfix._numpy_dot must be seen
def _dots(a, b, out):
    for i in range(a.shape[0]):
        out[i] = dot3(a[i, 0], a[i, 1], a[i, 2], b[i, 0], b[i, 1], b[i, 2])


@njit  # not cached, as above
def _einsum_dots(a, b, out):
    for i in range(a.shape[0]):
        out[i] = einsum_dot3(a[i, 0], a[i, 1], a[i, 2], b[i, 0], b[i, 1], b[i, 2])


def test_dot3_is_numpys_dot_and_norm_to_the_bit():
    rng = np.random.default_rng(11)
    n = 20_000
    scale = 10.0 ** rng.uniform(-6, 3, (n, 1))  # from micrometres to kilometres
    a, b = rng.normal(size=(n, 3)) * scale, rng.normal(size=(n, 3))
    out = np.empty(n)
    _dots(a, b, out)
    np.testing.assert_array_equal(out, [x @ y for x, y in zip(a, b, strict=True)])
    _dots(a, a, out)
    np.testing.assert_array_equal(np.sqrt(out), [np.linalg.norm(x) for x in a])
    sums = a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]
    assert np.mean(sums != [x @ y for x, y in zip(a, b, strict=True)]) > 0.1  # not trivial


def test_einsum_dot3_is_numpys_einsum_to_the_bit():
    rng = np.random.default_rng(12)
    n = 20_000
    scale = 10.0 ** rng.uniform(-6, 3, (n, 1))
    a, b = rng.normal(size=(n, 3)) * scale, rng.normal(size=(n, 3))
    out = np.empty(n)
    _einsum_dots(a, b, out)
    np.testing.assert_array_equal(out, np.einsum("ij,ij->i", a, b))
    # The (points, faces) reduction of the hull distance, each point against 100 faces.
    grid, faces = a[:4000].reshape(40, 100, 3), b[:100]
    _einsum_dots(a[:4000], np.tile(faces, (40, 1)), out[:4000])
    np.testing.assert_array_equal(out[:4000], np.einsum("pfk,fk->pf", grid, faces).ravel())
    _dots(a, b, out)
    assert np.mean(out != np.einsum("ij,ij->i", a, b)) > 0.1  # another order than dot3's
