"""Deneubourg pick-up and deposit probabilities (paper section 2.3, Fig. 3).

``p_pu(s) = (k1 / (k1 + s))**2`` decreases with the cluster size ``s``, so small
clusters are targeted for pick-up; ``p_de(s) = (s / (k2 + s))**2`` increases, so
large clusters are preferred for deposit.  The paper uses ``k1 = 1`` and
``k2 = 8``.  As in the original, a negative constant means "always": the
probability is 1.  A constant of exactly 0 is rejected (0/0 at ``s = 0``).

CacheCons' probabilistic cache-selection variants (REFERENCE section 4,
CacheCons step 4) reuse the deposit form:

* ``PROB_ABSOLUTE``: ``(s / (40 + s))**2``.
* ``PROB_RELATIVE``: ``(d / (8 + d))**2`` with ``d = s - remembered``.
  **Bug 3 fixed:** the original evaluates the formula for any ``d``; it is
  >= 1 for ``-8 < d <= -4``, infinite at ``d = -8`` and above 1 below that,
  so clusters *smaller* than the remembered cache were accepted.  Here the
  probability is 0 whenever ``d <= 0``.

Every function accepts scalars or arrays (broadcasting) and returns a Python
float for scalar input, else a float64 array.
"""

from __future__ import annotations

import math

import numpy as np

K1_DEFAULT = 1.0
"""Pick-up constant of the paper (Fig. 3, left)."""
K2_DEFAULT = 8.0
"""Deposit constant of the paper (Fig. 3, right)."""
K_ABSOLUTE_DEFAULT = 40.0
"""Constant of CacheCons' PROB_ABSOLUTE cache selection."""
K_RELATIVE_DEFAULT = 8.0
"""Constant of CacheCons' PROB_RELATIVE cache selection."""

ArrayLike = float | int | np.ndarray


def _check_k(k: float, name: str) -> float:
    k = float(k)
    if not math.isfinite(k) or k == 0.0:
        raise ValueError(
            f"{name} must be finite and non-zero (negative means probability 1), got {k}"
        )
    return k


def _check_size(size: ArrayLike, name: str) -> np.ndarray:
    s = np.asarray(size, dtype=float)
    bad = ~np.isfinite(s) | (s < 0)
    if np.any(bad):
        raise ValueError(f"{name} must be finite and >= 0, got {s[bad].ravel()[0]}")
    return s


def _saturating(s: np.ndarray, k: float) -> np.ndarray:
    """``(s / (k + s))**2``, or 1 everywhere for a negative ``k`` (the original's rule)."""
    return np.ones_like(s) if k < 0 else (s / (k + s)) ** 2


def _out(p: np.ndarray, *inputs: ArrayLike) -> float | np.ndarray:
    if all(np.ndim(x) == 0 for x in inputs):
        return float(p)
    return p


def _plain_size(size: ArrayLike, name: str) -> float | None:
    """``size`` as a checked float when it is a plain Python int or float, else None.

    The scalar fast path: behaviours ask for one probability per step (about one
    robot in two at 64 robots), and going through a 0-d array (``asarray``, two
    ``np.any`` checks, ``np.ndim``) costs some 10 us where plain float arithmetic
    costs well under one.  The arithmetic is the same IEEE operations in the same
    order: numpy's float64 scalar ``**`` and Python's ``**`` both call C ``pow``
    (``tests/test_fast_paths.py`` checks the two paths bit for bit).
    """
    if type(size) is not float and type(size) is not int:
        return None
    s = float(size)
    if not (math.isfinite(s) and s >= 0.0):
        raise ValueError(f"{name} must be finite and >= 0, got {s}")
    return s


def _plain_saturating(s: float, k: float) -> float:
    """:func:`_saturating` of plain floats (see :func:`_plain_size`)."""
    return 1.0 if k < 0 else (s / (k + s)) ** 2


def pick_up_probability(size: ArrayLike, *, k1: float = K1_DEFAULT) -> float | np.ndarray:
    """Return ``(k1 / (k1 + size))**2``, the probability of targeting a cluster for pick-up.

    Parameters
    ----------
    size : float or array of float
        Cluster size(s), >= 0.
    k1 : float
        Pick-up constant; a negative value gives probability 1 (default 1).

    Returns
    -------
    float or ndarray of float64
        In [0, 1]; 1 at ``size = 0``.

    Examples
    --------
    >>> pick_up_probability(1)
    0.25
    >>> pick_up_probability(np.array([0, 1, 3])).tolist()
    [1.0, 0.25, 0.0625]
    >>> pick_up_probability(5, k1=-1)
    1.0
    """
    plain = _plain_size(size, "size")
    if plain is not None:
        kp = _check_k(k1, "k1")
        return 1.0 if kp < 0 else (kp / (kp + plain)) ** 2
    s = _check_size(size, "size")
    k = _check_k(k1, "k1")
    p = np.ones_like(s) if k < 0 else (k / (k + s)) ** 2
    return _out(p, size)


def deposit_probability(size: ArrayLike, *, k2: float = K2_DEFAULT) -> float | np.ndarray:
    """Return ``(size / (k2 + size))**2``, the probability of targeting a cluster for deposit.

    Parameters
    ----------
    size : float or array of float
        Cluster size(s), >= 0.
    k2 : float
        Deposit constant; a negative value gives probability 1 (default 8).

    Returns
    -------
    float or ndarray of float64
        In [0, 1); 0 at ``size = 0``.

    Examples
    --------
    >>> deposit_probability(8)
    0.25
    >>> deposit_probability(0, k2=-1)
    1.0
    """
    plain = _plain_size(size, "size")
    if plain is not None:
        return _plain_saturating(plain, _check_k(k2, "k2"))
    return _out(_saturating(_check_size(size, "size"), _check_k(k2, "k2")), size)


def absolute_cache_probability(
    size: ArrayLike, *, k: float = K_ABSOLUTE_DEFAULT
) -> float | np.ndarray:
    """PROB_ABSOLUTE cache selection: ``(size / (k + size))**2`` with ``k = 40``.

    Parameters
    ----------
    size : float or array of float
        Size of the candidate cluster(s), >= 0.
    k : float
        Constant (``K_ABSOLUTE``); a negative value gives probability 1.

    Returns
    -------
    float or ndarray of float64

    Examples
    --------
    >>> absolute_cache_probability(40)
    0.25
    """
    plain = _plain_size(size, "size")
    if plain is not None:
        return _plain_saturating(plain, _check_k(k, "k"))
    return _out(_saturating(_check_size(size, "size"), _check_k(k, "k")), size)


def relative_cache_probability(
    size: ArrayLike, remembered_size: ArrayLike, *, k: float = K_RELATIVE_DEFAULT
) -> float | np.ndarray:
    """PROB_RELATIVE cache selection: ``(d / (k + d))**2`` for ``d = size - remembered > 0``.

    Bug 3 fixed: the probability is 0 for ``d <= 0`` (the original's formula
    reaches 1 or more for ``-k < d <= -k/2`` and is infinite at ``d = -k``).

    Parameters
    ----------
    size : float or array of float
        Size of the candidate cluster(s), >= 0.
    remembered_size : float or array of float
        Remembered size(s) of the current cache of that colour, >= 0; broadcast
        against ``size``.
    k : float
        Constant (``K_RELATIVE``, default 8); a negative value gives probability 1
        for every ``d > 0`` (and still 0 for ``d <= 0``).

    Returns
    -------
    float or ndarray of float64
        In [0, 1).

    Examples
    --------
    >>> relative_cache_probability(12, 4)
    0.25
    >>> relative_cache_probability(1, 6)  # the original gives (-5/3)**2 = 2.8
    0.0
    """
    s = _check_size(size, "size")
    m = _check_size(remembered_size, "remembered_size")
    kk = _check_k(k, "k")
    d = s - m
    positive = d > 0
    p = np.where(positive, _saturating(np.where(positive, d, 0.0), kk), 0.0)
    return _out(p, size, remembered_size)
