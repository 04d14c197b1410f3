"""One-sided ``(1 - delta)`` lower confidence bounds on the mean of i.i.d. samples.

Seed 2: "determine a lower bound ``V_lb(pi_e, D)`` such that ``V(pi_e) >= V_lb`` with probability
``1 - delta``". Feed them the per-trajectory values of an unbiased estimator
(:func:`swarm.safety.ope.is_samples`, ``pdis_samples``, ``dr_samples``).

Exact (the guarantee holds for every ``n`` and every distribution meeting the assumption):

- :func:`chernoff_hoeffding_lower_bound`, samples in a known ``[a, b]``:
  ``mu >= mean(X) - (b - a) sqrt(ln(1 / delta) / (2 n))`` (the seed writes ``b`` for a range
  ``[0, b]``).
- :func:`thomas_lower_bound`, samples ``>= 0`` (no upper bound needed), Thomas, Theocharous &
  Ghavamzadeh, "High confidence off-policy evaluation", AAAI 2015, Theorem 1 with one threshold
  ``c``: with ``Y_i = min(X_i, c)``,
  ``mu >= mean(Y) - 7 c ln(2 / delta) / (3 (n - 1)) - sqrt(2 ln(2 / delta) var(Y) / n)``
  (``var`` the unbiased sample variance; the theorem's
  ``(1/n) sqrt(ln(2/delta) / (n - 1) sum_{i,j} (Y_i - Y_j)^2)`` is the same number). Truncating
  at ``c`` only lowers the mean, so the bound stays valid; ``c`` trades the bias of truncation
  against the range term. As in the paper, ``c`` is chosen on ``D_pre``, the first
  ``pre_fraction`` (1/20) of the samples, to maximize the bound predicted for ``D_post`` (the
  formula evaluated on ``D_pre``'s ``Y`` with ``n = |D_post|``); the bound is then computed on
  ``D_post`` only, so ``c`` is independent of the data it is applied to.

Approximate (asymptotically ``1 - delta``; can under-cover for small ``n`` or heavy tails, which is
exactly the importance-sampling regime):

- :func:`student_t_lower_bound`: ``mean - t_{1-delta, n-1} s / sqrt(n)``.
- :func:`bca_lower_bound`: the bias-corrected and accelerated bootstrap (Efron & Tibshirani 1993,
  14.3): ``z0 = Phi^-1(share of bootstrap means below the mean, ties counted half)``, acceleration
  ``a = sum d_i^3 / (6 (sum d_i^2)^{3/2})`` from the jackknife means ``theta_(i)``
  (``d_i = mean_j theta_(j) - theta_(i)``), ``alpha_1 = Phi(z0 + (z0 + z_delta) / (1 - a (z0 +
  z_delta)))``, and the bound is the ``alpha_1`` quantile of the bootstrap means (linear
  interpolation, as ``scipy.stats.bootstrap(method="BCa", alternative="greater")``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.special import ndtr, ndtri
from scipy.stats import t as student_t

from swarm.safety._checks import check_delta, check_int, check_rng

__all__ = [
    "BOUNDS",
    "bca_lower_bound",
    "bootstrap_means",
    "chernoff_hoeffding_lower_bound",
    "student_t_lower_bound",
    "thomas_lower_bound",
    "thomas_lower_bound_fixed_c",
]

_MAX_BATCH = 2_000_000  # resampled entries per chunk of the bootstrap, to bound memory


def _check_samples(x: np.ndarray, minimum: int = 2) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"samples must be a 1-d array, got shape {arr.shape}")
    if arr.size < minimum:
        raise ValueError(f"need at least {minimum} samples, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("samples must be finite")
    return arr


def chernoff_hoeffding_lower_bound(x: np.ndarray, delta: float, a: float, b: float) -> float:
    """Chernoff-Hoeffding: ``mean(X) - (b - a) sqrt(ln(1/delta) / (2 n))``; exact.

    Args:
        x: ``(n,)`` i.i.d. samples, every one in ``[a, b]``, ``n >= 1``.
        delta: failure probability in ``(0, 1)``.
        a: known lower end of the samples' range.
        b: known upper end, ``> a``.

    Raises:
        ValueError: on ``b <= a``, a sample outside ``[a, b]``, or a bad ``delta``.
    """
    arr = _check_samples(x, minimum=1)
    d = check_delta(delta)
    if not (math.isfinite(a) and math.isfinite(b) and b > a):
        raise ValueError(f"the range must be finite with b > a, got a={a!r}, b={b!r}")
    if arr.min() < a or arr.max() > b:
        raise ValueError(
            f"samples must lie in [a, b] = [{a!r}, {b!r}], got [{float(arr.min())!r}, {float(arr.max())!r}]"
        )
    return float(arr.mean() - (b - a) * math.sqrt(math.log(1.0 / d) / (2.0 * arr.size)))


def _thomas_formula(y: np.ndarray, c: float, n: int, log_term: float) -> float:
    """Theorem 1 with ``c_i = c`` for truncated samples ``y``, predicted for a sample size ``n``."""
    return float(
        y.mean()
        - 7.0 * c * log_term / (3.0 * (n - 1))
        - math.sqrt(2.0 * log_term * y.var(ddof=1) / n)
    )


def thomas_lower_bound_fixed_c(x: np.ndarray, delta: float, c: float, lower: float = 0.0) -> float:
    """Thomas et al. (2015), Theorem 1, with a threshold ``c`` fixed independently of ``x``; exact.

    ``mu >= mean(Y) - 7 c ln(2/delta) / (3 (n - 1)) - sqrt(2 ln(2/delta) var(Y) / n)``,
    ``Y_i = min(X_i - lower, c)``, plus ``lower``.

    Args:
        x: ``(n,)`` i.i.d. samples, every one ``>= lower``, ``n >= 2``.
        delta: failure probability in ``(0, 1)``.
        c: truncation threshold above ``lower``, ``> 0``.
        lower: a known lower bound of the samples (0 for importance-weighted non-negative
            returns).
    """
    arr = _check_samples(x)
    d = check_delta(delta)
    if not (math.isfinite(c) and c > 0.0):
        raise ValueError(f"c must be finite and > 0, got {c!r}")
    if not math.isfinite(lower):
        raise ValueError(f"lower must be finite, got {lower!r}")
    if arr.min() < lower:
        raise ValueError(f"samples must be >= lower = {lower!r}, got min {float(arr.min())!r}")
    y = np.minimum(arr - lower, c)
    return lower + _thomas_formula(y, c, arr.size, math.log(2.0 / d))


def thomas_lower_bound(
    x: np.ndarray, delta: float, lower: float = 0.0, pre_fraction: float = 0.05
) -> float:
    """Thomas et al. (2015) lower bound with ``c`` chosen on a split, as in the paper; exact.

    The first ``max(2, floor(pre_fraction n))`` samples (``D_pre``; a split by position is
    independent of the values only if the order of ``x`` is, e.g. the order of collection: a
    sorted ``x`` voids the guarantee) choose ``c`` among the distinct ``D_pre``
    values and a geometric grid up to their maximum, maximizing the bound predicted with
    ``n_post``; the bound is :func:`thomas_lower_bound_fixed_c` on the other samples (``D_post``).

    Args:
        x: ``(n,)`` i.i.d. samples, every one ``>= lower``; ``n >= 4`` (two per part).
        delta: failure probability in ``(0, 1)``.
        lower: known lower bound of the samples.
        pre_fraction: share of samples used to choose ``c``, in ``(0, 1)``.
    """
    arr = _check_samples(x, minimum=4)
    d = check_delta(delta)
    if not (0.0 < pre_fraction < 1.0):
        raise ValueError(f"pre_fraction must be in (0, 1), got {pre_fraction!r}")
    if not math.isfinite(lower):
        raise ValueError(f"lower must be finite, got {lower!r}")
    if arr.min() < lower:
        raise ValueError(f"samples must be >= lower = {lower!r}, got min {float(arr.min())!r}")
    n_pre = min(max(2, int(math.floor(pre_fraction * arr.size))), arr.size - 2)
    pre, post = arr[:n_pre] - lower, arr[n_pre:]
    log_term = math.log(2.0 / d)
    top = float(pre.max())
    if top <= 0.0:  # D_pre is all at the lower end: any c works equally on it; take a small one
        c_best = 1.0
    else:
        candidates = np.unique(np.concatenate([pre[pre > 0.0], np.geomspace(top * 1e-3, top, 64)]))
        ys = np.minimum(pre[None, :], candidates[:, None])  # (n_c, n_pre)
        values = (
            ys.mean(axis=1)
            - 7.0 * candidates * log_term / (3.0 * (post.size - 1))
            - np.sqrt(2.0 * log_term * ys.var(axis=1, ddof=1) / post.size)
        )
        c_best = float(candidates[int(np.argmax(values))])
    return thomas_lower_bound_fixed_c(post, d, c_best, lower)


def student_t_lower_bound(x: np.ndarray, delta: float) -> float:
    """Student-t: ``mean - t_{1-delta, n-1} s / sqrt(n)``; approximate (exact for normal samples)."""
    arr = _check_samples(x)
    d = check_delta(delta)
    n = arr.size
    return float(arr.mean() - student_t.ppf(1.0 - d, n - 1) * arr.std(ddof=1) / math.sqrt(n))


def bootstrap_means(x: np.ndarray, rng: np.random.Generator, n_resamples: int) -> np.ndarray:
    """``(n_resamples,)`` means of resamples of ``x`` drawn with replacement (chunked)."""
    arr = _check_samples(x)
    n_resamples = check_int("n_resamples", n_resamples, 1)
    check_rng(rng)
    n = arr.size
    out = np.empty(n_resamples)
    step = max(1, _MAX_BATCH // n)
    for start in range(0, n_resamples, step):
        stop = min(n_resamples, start + step)
        idx = rng.integers(0, n, size=(stop - start, n))
        out[start:stop] = arr[idx].mean(axis=1)
    return out


def bca_lower_bound(
    x: np.ndarray,
    delta: float,
    rng: np.random.Generator | None = None,
    n_resamples: int = 2000,
    means: np.ndarray | None = None,
) -> float:
    """BCa bootstrap lower bound on the mean; approximate.

    Args:
        x: ``(n,)`` samples, ``n >= 2``.
        delta: failure probability in ``(0, 1)``.
        rng: generator for the resamples (needed unless ``means`` is given).
        n_resamples: number of bootstrap resamples.
        means: precomputed bootstrap means of ``x`` (e.g. :func:`bootstrap_means`), to reuse or
            compare a bootstrap distribution; then ``rng`` and ``n_resamples`` are unused.

    Returns:
        The lower bound; the sample mean when every sample is equal (a degenerate bootstrap).
    """
    arr = _check_samples(x)
    d = check_delta(delta)
    if means is None:
        if rng is None:
            raise ValueError("bca_lower_bound needs rng (or precomputed means), got neither")
        theta_b = bootstrap_means(arr, rng, n_resamples)
    else:
        theta_b = _check_samples(means, minimum=1)
    theta_hat = float(arr.mean())
    dev = arr - theta_hat
    if not np.any(dev):
        return theta_hat
    share = (np.count_nonzero(theta_b < theta_hat) + np.count_nonzero(theta_b <= theta_hat)) / (
        2.0 * theta_b.size
    )
    z0 = float(ndtri(share))
    # jackknife: theta_(.) - theta_(i) = (x_i - mean) / (n - 1); the (n - 1) cancels in a
    a_hat = float(np.sum(dev**3) / (6.0 * np.sum(dev**2) ** 1.5))
    z = float(ndtri(d))
    num = z0 + z
    alpha_1 = float(ndtr(z0 + num / (1.0 - a_hat * num)))
    if not math.isfinite(alpha_1):  # z0 = -inf or +inf: every bootstrap mean on one side
        alpha_1 = 0.0 if share <= 0.5 else 1.0
    return float(np.quantile(theta_b, alpha_1))


BOUNDS: dict[str, Callable[..., float]] = {
    "ch": chernoff_hoeffding_lower_bound,
    "thomas": thomas_lower_bound,
    "t": student_t_lower_bound,
    "bca": bca_lower_bound,
}
"""Bound by name. Exact: ``ch`` (needs ``a``, ``b``) and ``thomas`` (needs ``lower``);
approximate: ``t`` and ``bca`` (needs ``rng``)."""
