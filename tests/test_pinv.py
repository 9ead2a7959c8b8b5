"""The pseudo-inverse replica (impactctl.pinv): np.linalg.pinv's bits, without its per-call wrapping."""

import numpy as np
import pytest

from impactctl.pinv import pinv


def _matrices(rng: np.random.Generator) -> list[np.ndarray]:
    out = []
    for k in range(6000):
        m, n = [(3, 7), (3, 7), (3, 7), (6, 7), (3, 3), (7, 3), (2, 5)][k % 7]
        a = rng.normal(size=(m, n)) * 10.0 ** rng.uniform(-4, 4)
        if k % 5 == 0:
            a[:, 0] = 2.0 * a[:, 1]  # rank deficient: a singular value at rounding level, cut off
        if k % 11 == 0:
            a[0] = 0.0  # an exact zero singular value
        if k % 13 == 0:
            a = np.asfortranarray(a)
        if k % 17 == 0:
            a = a[:, ::-1]  # not contiguous
        out.append(a)
    return out + [np.zeros((3, 7)), np.eye(3)]


def test_the_bits_of_np_linalg_pinv():
    for a in _matrices(np.random.default_rng(7)):
        assert pinv(a).tobytes() == np.linalg.pinv(a).tobytes()


def test_a_decomposition_that_fails_raises_as_numpy_does():
    with pytest.raises(np.linalg.LinAlgError):
        pinv(np.full((3, 7), np.nan))
