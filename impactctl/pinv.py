"""``np.linalg.pinv`` of a small real matrix without the wrapping that costs more than the decomposition.

For a 3 × 7 Jacobian, ``np.linalg.pinv`` spends ~40 µs, ~7 µs of it in LAPACK: the rest is its argument
handling, ``svd``'s error-state context and dispatch, and the reductions and ufuncs on three singular
values. :func:`pinv` calls the same LAPACK routine through the same gufunc (numpy's ``svd`` with
``full_matrices=False``) and repeats ``np.linalg.pinv``'s operations in their order — the cutoff
``rcond · max(s)`` (``rcond`` = 1e-15, its default), ``1 / s`` above it and 0 below, ``Vᵀ (s Uᵀ)`` — so its
result is the same to the last bit (tested against ``np.linalg.pinv`` on many matrices). Where the
decomposition fails it hands the matrix to ``np.linalg.pinv``, which raises as it would have.
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np


def _reduced_svd() -> Any:
    """The reduced-SVD gufunc ``np.linalg.svd(a, full_matrices=False)`` calls in recent NumPy 2 releases (2.4 has
    it; 1.26 and 2.0 name it by the matrix's shape, ``svd_m_s`` / ``svd_n_s``), from NumPy's private gufunc module,
    or None: then :func:`pinv` is ``np.linalg.pinv`` itself, the same result without the saving."""
    try:
        gufuncs = importlib.import_module("numpy.linalg._umath_linalg")
    except ImportError:  # pragma: no cover - every NumPy of the supported range has the module
        return None
    return getattr(gufuncs, "svd_s", None)


_SVD_S: Any = _reduced_svd()

__all__ = ["RCOND", "pinv"]

#: ``np.linalg.pinv``'s default relative cutoff of the singular values.
RCOND = 1e-15


def pinv(a: np.ndarray) -> np.ndarray:
    """``np.linalg.pinv(a)`` of a real float64 (m, n) matrix, bit for bit (module doc)."""
    if _SVD_S is None or a.ndim != 2 or a.dtype != np.float64 or 0 in a.shape:
        return np.asarray(np.linalg.pinv(a), dtype=float)
    try:
        with np.errstate(invalid="raise", over="ignore", divide="ignore", under="ignore"):
            u, s, vt = _SVD_S(a, signature="d->ddd")
    except FloatingPointError:  # no convergence (np.linalg.svd's LinAlgError): let numpy raise it
        return np.asarray(np.linalg.pinv(a), dtype=float)
    values = s.tolist()
    cutoff = RCOND * max(values)
    if min(values) > cutoff:  # every singular value is large (a Jacobian of full rank)
        s = 1.0 / s
    else:
        large = s > cutoff
        s = np.divide(1, s, where=large, out=s)
        s[~large] = 0
    out: np.ndarray = vt.T @ (s[:, None] * u.T)
    return out
