"""The studentized range's upper tail, vectorised, for the Tukey tests of `hcsf power`.

scipy's ``studentized_range.sf`` runs a 2-D adaptive integral (``nquad``, absolute
tolerance 1e-11) per value: a third of a simulated study's time. Here the same integral,

    P(Q < q; k, ν) = ∫ f_s(s; ν) · k ∫ φ(z) [Φ(z) − Φ(z − q s)]^(k−1) dz ds,

with s = √(χ²_ν / ν), runs as one fixed Gauss–Legendre product rule for many q at once
(6 panels × 16 nodes in z over [−8.5, 8.5], 6 × 16 in s between the 1e-16 quantiles of
its distribution). It agrees with scipy (whose own absolute tolerance is 1e-11) to
1e-12 for k = 2 … 6 and ν = 9 … 500, and to 1e-10 at ν = 2 (tests/analysis/power/
test_tukey.py): far below anything a verdict at level .05 could tell apart. The report
(`hcsf analyze`) keeps scipy's.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import special
from scipy import stats as sps

__all__ = ["studentized_range_sf"]

_PANELS, _NODES = 6, 16
_Z_EDGE = 8.5
_TAIL = 1e-16


def _gauss_legendre(lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the composite rule on [lo, hi]."""
    x, w = np.polynomial.legendre.leggauss(_NODES)
    edges = np.linspace(lo, hi, _PANELS + 1)
    a, b = edges[:-1, None], edges[1:, None]
    return ((b - a) / 2 * x + (a + b) / 2).ravel(), ((b - a) / 2 * w).ravel()


@lru_cache(maxsize=1)
def _z_rule() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """z nodes, weights times φ(z), and Φ(z): the inner integral's fixed parts."""
    z, w = _gauss_legendre(-_Z_EDGE, _Z_EDGE)
    return z, w * np.exp(-z * z / 2) / np.sqrt(2 * np.pi), special.ndtr(z)


@lru_cache(maxsize=256)
def _s_rule(df: int) -> tuple[np.ndarray, np.ndarray]:
    """s nodes and weights times s's density (cached: every study of a size shares df)."""
    lo = np.sqrt(sps.chi2.ppf(_TAIL, df) / df)
    hi = np.sqrt(sps.chi2.isf(_TAIL, df) / df)
    s, w = _gauss_legendre(float(lo), float(hi))
    density = np.exp(np.log(2 * df * s) + sps.chi2.logpdf(df * s * s, df))
    return s, w * density


def studentized_range_sf(q: np.ndarray, k: int, df: int) -> np.ndarray:
    """P(Q ≥ q) for the studentized range of k means on df degrees of freedom, for an
    array of finite q ≥ 0 (clipped to [0, 1], as scipy's)."""
    q = np.asarray(q, dtype="float64")
    z, wz, cdf_z = _z_rule()
    s, ws = _s_rule(int(df))
    w = q[..., None] * s
    inner = (cdf_z - special.ndtr(z - w[..., None])) ** (k - 1)
    cdf = (k * (inner @ wz)) @ ws
    return np.clip(1.0 - cdf, 0.0, 1.0)
