"""Interactive Bayesian Policy Search (IBPS): a particle posterior over utility weights.

Seed 1 ("Robotic modelling of the teacher's values and mistakes", sections "Proposed model",
"Identifying the expert's error model", "IBPS", "Active policy selection").

The utility of a policy is linear in its behavioral descriptor, ``J_w(pi) = <w, phi(pi)>``, and the
robot holds a posterior ``p(w | U_t)`` over ``w in R^d`` given the ordering constraints ``U_t`` the
teacher produced. The teacher is modelled as fallible: with ``z = J(pi) - J(pi')``,

    P_N(pi > pi' | z, delta) = 0                    if z < -delta,
                               z / (2 delta) + 1/2  if |z| <= delta,
                               1                    if z > delta,

and the robot does not know delta: it assumes delta uniform on ``[0, M]`` (``M`` is the robot's
``M_A``; the simulated teacher's own noise ``M_E`` is never seen by the learner). Integrating delta
out gives the likelihood of one answer (:func:`likelihood`):

    P_N(z) = 1/2 + (z / 2M) (1 + ln(M / z))   for 0 <= z < M,
    P_N(z) = 1                                for z >= M,
    P_N(-z) = 1 - P_N(z).

The posterior is a weighted particle set (sequential importance sampling): each answer multiplies
every particle's weight by the likelihood of that answer under the particle's ``w``; when the
effective sample size falls below ``ess_threshold * n_particles`` the set is resampled (systematic
resampling) and rejuvenated by a few random-walk Metropolis-Hastings moves whose target is the full
current posterior (prior times the likelihood of every constraint seen so far), so duplicates spread
out again.

Response models. The likelihood of one answer is a :class:`ResponseModel`: a function
``P(first preferred | z)``. :class:`UniformDeltaModel` is the seed's closed form above;
:class:`DeltaMixtureModel` is a mixture of the piecewise model over a grid of delta values plus a
"random teacher" component that answers 1/2 whatever ``z``. A robot that estimates each teacher's
competence (:mod:`swarm.learners.competence`) passes that teacher's current model with each answer,
so a teacher judged random barely moves the posterior and an expert's answers count fully.

Likelihood floor. Under the delta model an answer against a utility gap larger than ``M`` has
probability exactly 0, and one such answer (a gross mistake, or a teacher noisier than assumed)
would zero every particle that explains the rest of the data. The log-likelihood is therefore
computed as ``log(max(P, floor))`` with ``floor = 1e-12`` by default: a violated constraint costs
``ln(1e12) ~ 27.6`` nats instead of killing the particle, which keeps the filter alive while leaving
consistent particles overwhelmingly preferred. :func:`likelihood` itself is exact (no floor).

Ties and skips. A ``tie`` is treated as half a vote each way: its log-likelihood is
``0.5 log P(a > b | z) + 0.5 log P(b > a | z)``, which is largest (``ln 1/2``) at ``z = 0`` and
falls as ``|z|`` grows, so a tie tells the posterior that the two utilities are close, on the same
noise scale as the strict answers. A ``skip`` carries no information and changes nothing.

Scale. Only utility *differences compared with M* enter the likelihood, so the scale of ``w`` and
the noise level are confounded: ``(c w, c delta)`` explains the answers as well as ``(w, delta)``.
The prior (``prior``, ``prior_scale``) fixes the scale; with ``prior="sphere"`` it is fixed exactly
(``|w| = prior_scale``), which makes deltas estimated against this posterior comparable over time
and across teachers.

Query selection. :meth:`IBPS.epu` is the seed's expected posterior utility of a pair under the noisy
response model, estimated by importance sampling (the current particles reweighted by the likelihood
of each hypothetical answer, no resampling); :meth:`IBPS.eus` is the simpler expected utility of
selection under the noiseless response model, ``E_w[max(<w, phi_a>, <w, phi_b>)]``, which the seed
uses as its approximation of EPU. With a noiseless response model and no extra candidates the two
coincide.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, cast

import numpy as np

__all__ = [
    "DEFAULT_LIKELIHOOD_FLOOR",
    "IBPS",
    "DeltaMixtureModel",
    "ResponseModel",
    "UniformDeltaModel",
    "likelihood",
    "log_likelihood",
    "piecewise_likelihood",
]

DEFAULT_LIKELIHOOD_FLOOR = 1e-12
"""Smallest likelihood an answer can have in the log domain (see the module docstring)."""

_PRIORS = ("gaussian", "sphere", "ball")
_VERDICTS = ("a", "b", "tie", "skip")
# Columns of the (particles x constraints) matrix evaluated at once during rejuvenation: bounds the
# temporary memory to n_particles * 256 * 8 bytes (20 MB for 10,000 particles).
_COLUMN_BLOCK = 256
# Taylor coefficients of 1 - t + t ln t around t = 1 in eps = 1 - t: sum_k eps^k / (k (k - 1)).
_SERIES_K = np.arange(2, 18, dtype=np.float64)
_SERIES_COEF = 1.0 / (_SERIES_K * (_SERIES_K - 1.0))


# --------------------------------------------------------------------------------------------------
# Likelihoods
# --------------------------------------------------------------------------------------------------


def _check_M(M: float, name: str = "M") -> float:
    try:
        value = float(M)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite positive number, got {M!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite positive number, got {M!r}")
    return value


def _as_z(z: Any) -> np.ndarray:
    arr = np.asarray(z, dtype=np.float64)
    if np.isnan(arr).any():
        raise ValueError("z must not contain NaN")
    return arr


def _out(arr: np.ndarray, z: Any) -> np.ndarray | float:
    return float(arr) if np.ndim(z) == 0 else arr


def _lower_tail_uniform(t: np.ndarray) -> np.ndarray:
    """``P_N(-|z|)`` for the delta-uniform model as a function of ``t = |z| / M >= 0``.

    Equals ``(1 - t + t ln t) / 2`` for ``t < 1`` and 0 for ``t >= 1``. Near ``t = 1`` the direct
    expression cancels catastrophically, so a Taylor series in ``eps = 1 - t`` is used there (it
    keeps tiny probabilities accurate to a relative 1e-15, which matters in the log domain).

    Args:
        t: ``(...)`` non-negative float array (``inf`` allowed).

    Returns:
        ``(...)`` values in ``[0, 1/2]``.
    """
    t = np.asarray(t, dtype=np.float64)
    out = np.zeros(t.shape)  # t >= 1 (and inf): the answer cannot go against the gap
    inner = t < 1.0
    ti = t[inner]
    q = np.empty_like(ti)
    near = ti > 0.9
    tf = ti[~near]
    with np.errstate(divide="ignore", invalid="ignore"):
        q[~near] = np.where(tf > 0.0, 1.0 - tf + tf * np.log(tf), 1.0)  # z ln z -> 0 at z = 0
    eps = 1.0 - ti[near]
    series = np.zeros_like(eps)
    for c in _SERIES_COEF[::-1]:
        series = series * eps + c
    q[near] = series * eps * eps
    out[inner] = 0.5 * np.clip(q, 0.0, 1.0)
    return out


def piecewise_likelihood(z: Any, delta: float) -> np.ndarray | float:
    """The seed's piecewise-linear error model ``P_N(pi > pi' | z, delta)`` for one known delta.

    Args:
        z: utility difference(s) ``J(pi) - J(pi')``, any shape, no NaN (``inf`` allowed).
        delta: the teacher's indifference half-width, ``>= 0``. ``delta = 0`` is the noiseless
            teacher (a step, with ``P = 1/2`` exactly at ``z = 0``).

    Returns:
        ``P`` with the shape of ``z`` (a float for scalar ``z``), in ``[0, 1]``.

    Raises:
        ValueError: on NaN in ``z`` or a negative or non-finite ``delta``.
    """
    arr = _as_z(z)
    d = float(delta)
    if not (math.isfinite(d) and d >= 0.0):
        raise ValueError(f"delta must be a finite number >= 0, got {delta!r}")
    if d == 0.0:
        out = np.where(arr > 0.0, 1.0, np.where(arr < 0.0, 0.0, 0.5))
    else:
        with np.errstate(over="ignore"):
            out = np.clip(arr / (2.0 * d) + 0.5, 0.0, 1.0)
    return _out(out, z)


def likelihood(z: Any, M: float) -> np.ndarray | float:
    """``P_N(pi > pi' | z)`` with delta integrated out under a uniform prior on ``[0, M]``.

    ``1/2 + (z / 2M)(1 + ln(M / z))`` for ``0 <= z < M``, 1 for ``z >= M``, ``1 - P_N(-z)`` for
    ``z < 0``; the limit ``z ln z -> 0`` gives exactly 1/2 at ``z = 0``. Safe for tiny (denormal)
    and huge (``1e300``, ``inf``) arguments.

    Args:
        z: utility difference(s) ``J(pi) - J(pi')``, any shape, no NaN.
        M: upper end of the uniform prior on delta (the robot's ``M_A``), finite and ``> 0``.

    Returns:
        ``P`` with the shape of ``z`` (a float for scalar ``z``), in ``[0, 1]``.

    Raises:
        ValueError: on NaN in ``z`` or ``M`` not a finite positive number.
    """
    m = _check_M(M)
    arr = _as_z(z)
    with np.errstate(over="ignore"):
        lo = _lower_tail_uniform(np.abs(arr) / m)
    return _out(np.where(arr < 0.0, lo, 1.0 - lo), z)


def log_likelihood(z: Any, M: float, floor: float = DEFAULT_LIKELIHOOD_FLOOR) -> np.ndarray | float:
    """``log(max(P_N(z), floor))``: the log-likelihood used for particle weights.

    The floor keeps weights finite when an answer contradicts a particle by more than ``M`` (where
    ``P_N`` is exactly 0); see the module docstring.

    Args:
        z: utility difference(s), any shape, no NaN.
        M: as in :func:`likelihood`.
        floor: smallest likelihood, in ``(0, 1/2]``.

    Returns:
        Log-likelihood with the shape of ``z``, in ``[log(floor), 0]``.
    """
    m = _check_M(M)
    f = _check_floor(floor)
    arr = _as_z(z)
    with np.errstate(over="ignore"):
        lo = _lower_tail_uniform(np.abs(arr) / m)
    return _out(_log_from_lower(lo, arr < 0.0, f), z)


def _check_floor(floor: object) -> float:
    if isinstance(floor, bool) or not isinstance(floor, int | float | np.integer | np.floating):
        raise ValueError(f"floor must be a number in (0, 0.5], got {floor!r}")
    f = float(floor)
    if not (0.0 < f <= 0.5):
        raise ValueError(f"floor must be in (0, 0.5], got {floor!r}")
    return f


def _log_from_lower(lo: np.ndarray, negative: np.ndarray, floor: float) -> np.ndarray:
    """Floored log of ``P(first preferred)`` given the lower tail ``lo = P(-|z|)``."""
    return np.log(np.maximum(np.where(negative, lo, 1.0 - lo), floor))


def _log_tie_from_lower(lo: np.ndarray, floor: float) -> np.ndarray:
    """Half a vote each way: ``0.5 log P(a > b) + 0.5 log P(b > a)``."""
    return 0.5 * (np.log(np.maximum(lo, floor)) + np.log(np.maximum(1.0 - lo, floor)))


# --------------------------------------------------------------------------------------------------
# Response models
# --------------------------------------------------------------------------------------------------


class ResponseModel(ABC):
    """A symmetric model of a teacher's answer: ``P(first preferred | z)``, ``P(-z) = 1 - P(z)``.

    Subclasses define the lower tail ``P(first preferred | z = -a)`` for ``a = |z| >= 0`` (values in
    ``[0, 1/2]``, 1/2 at ``a = 0``), batched over models that share a :meth:`batch_key`, so that the
    rejuvenation step can evaluate many constraints answered under different models in one pass.
    """

    @abstractmethod
    def batch_key(self) -> tuple:
        """Hashable key: models with equal keys can be evaluated together by :meth:`batch_lower`."""

    @classmethod
    @abstractmethod
    def batch_lower(cls, models: Sequence[ResponseModel], a: np.ndarray) -> np.ndarray:
        """Lower tails of several models at once.

        Args:
            models: ``k`` models of this class sharing one :meth:`batch_key`.
            a: ``(n, k)`` non-negative ``|z|``; column ``j`` is evaluated under ``models[j]``.

        Returns:
            ``(n, k)`` values in ``[0, 1/2]``.
        """

    def lower(self, a: np.ndarray) -> np.ndarray:
        """Lower tail ``P(first preferred | z = -a)`` for ``a >= 0`` of any shape."""
        a = np.asarray(a, dtype=np.float64)
        return type(self).batch_lower([self], a.reshape(-1, 1)).reshape(a.shape)

    def prob(self, z: Any) -> np.ndarray | float:
        """``P(first preferred | z)``, any shape, values in ``[0, 1]``."""
        arr = _as_z(z)
        lo = self.lower(np.abs(arr))
        return _out(np.where(arr < 0.0, lo, 1.0 - lo), z)

    def log_prob(self, z: Any, floor: float = DEFAULT_LIKELIHOOD_FLOOR) -> np.ndarray | float:
        """``log(max(P(first preferred | z), floor))``."""
        arr = _as_z(z)
        return _out(_log_from_lower(self.lower(np.abs(arr)), arr < 0.0, _check_floor(floor)), z)

    def log_prob_tie(self, z: Any, floor: float = DEFAULT_LIKELIHOOD_FLOOR) -> np.ndarray | float:
        """Log pseudo-likelihood of a tie: half a vote each way (see the module docstring)."""
        arr = _as_z(z)
        return _out(_log_tie_from_lower(self.lower(np.abs(arr)), _check_floor(floor)), z)


class UniformDeltaModel(ResponseModel):
    """The seed's closed form: delta uniform on ``[0, M]`` integrated out (:func:`likelihood`).

    Attributes:
        M: upper end of the delta prior, in utility units.
    """

    def __init__(self, M: float) -> None:
        self.M = _check_M(M)

    def __repr__(self) -> str:
        return f"UniformDeltaModel(M={self.M!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, UniformDeltaModel) and other.M == self.M

    def __hash__(self) -> int:
        return hash(("UniformDeltaModel", self.M))

    @property
    def mean_delta(self) -> float:
        """Prior mean of delta, ``M / 2``."""
        return self.M / 2.0

    def batch_key(self) -> tuple:
        return ("uniform",)

    @classmethod
    def batch_lower(cls, models: Sequence[ResponseModel], a: np.ndarray) -> np.ndarray:
        # models sharing this class's batch_key are all of this class
        uniform = cast("Sequence[UniformDeltaModel]", models)
        ms = np.array([m.M for m in uniform], dtype=np.float64)
        with np.errstate(over="ignore"):
            return _lower_tail_uniform(a / ms[None, :])


class DeltaMixtureModel(ResponseModel):
    """A mixture of the piecewise model over a grid of deltas, plus a random-answer component.

    ``P(first preferred | z) = p_random / 2 + (1 - p_random) sum_g probs[g] P_N(z | deltas[g])``.

    This is how a robot passes a teacher's estimated competence to :meth:`IBPS.update`: the grid and
    probabilities are that teacher's delta posterior and ``p_random`` the posterior probability that
    it answers independently of the utilities. A single atom ``deltas=[d], probs=[1]`` is a teacher
    with a known delta; ``deltas=[0]`` is the noiseless teacher.

    Evaluation is exact and costs ``O(log G)`` per value: for ``a = |z| > 0`` the lower tail is
    ``(1/2) sum_{delta_g > a} probs[g] (1 - a / delta_g)``, read from suffix sums.

    Attributes:
        deltas: ``(G,)`` sorted grid of deltas, ``>= 0``, utility units.
        probs: ``(G,)`` probabilities on the grid, summing to 1.
        p_random: probability of the random-answer component, in ``[0, 1]``.
    """

    def __init__(self, deltas: Any, probs: Any, p_random: float = 0.0) -> None:
        d = np.asarray(deltas, dtype=np.float64).reshape(-1)
        p = np.asarray(probs, dtype=np.float64).reshape(-1)
        if d.size == 0 or d.shape != p.shape:
            raise ValueError(
                f"deltas and probs must be non-empty with equal shapes, got {d.shape} and {p.shape}"
            )
        if not (np.all(np.isfinite(d)) and np.all(d >= 0.0)):
            raise ValueError("deltas must be finite and >= 0")
        if not (np.all(np.isfinite(p)) and np.all(p >= 0.0) and p.sum() > 0.0):
            raise ValueError("probs must be finite, >= 0, with a positive sum")
        pr = float(p_random)
        if not (0.0 <= pr <= 1.0):
            raise ValueError(f"p_random must be in [0, 1], got {p_random!r}")
        order = np.argsort(d, kind="stable")
        self.deltas = d[order]
        self.probs = p[order] / p.sum()
        self.p_random = pr
        inv = np.divide(
            self.probs, self.deltas, out=np.zeros_like(self.probs), where=self.deltas > 0
        )
        # Suffix sums over g >= k (length G + 1, zero at G).
        self._s0 = np.concatenate([np.cumsum(self.probs[::-1])[::-1], [0.0]])
        self._s1 = np.concatenate([np.cumsum(inv[::-1])[::-1], [0.0]])

    def __repr__(self) -> str:
        return (
            f"DeltaMixtureModel(G={self.deltas.size}, mean_delta={self.mean_delta:.4g}, "
            f"p_random={self.p_random:.4g})"
        )

    @property
    def mean_delta(self) -> float:
        """Mean of delta under the delta component."""
        return float(self.probs @ self.deltas)

    def batch_key(self) -> tuple:
        return ("mixture", self.deltas.tobytes())

    @classmethod
    def batch_lower(cls, models: Sequence[ResponseModel], a: np.ndarray) -> np.ndarray:
        # models sharing this class's batch_key are all of this class, on one grid
        mixtures = cast("Sequence[DeltaMixtureModel]", models)
        grid = mixtures[0].deltas
        s0 = np.stack([m._s0 for m in mixtures])  # (k, G + 1)
        s1 = np.stack([m._s1 for m in mixtures])
        pr = np.array([m.p_random for m in mixtures])
        k = np.searchsorted(grid, a, side="right")  # first grid index with delta > a
        cols = np.arange(len(models))[None, :]
        with np.errstate(invalid="ignore"):
            mix = 0.5 * (s0[cols, k] - a * s1[cols, k])
        mix = np.where(k >= grid.size, 0.0, mix)  # a beyond the grid (also a = inf)
        mix = np.where(a <= 0.0, 0.5, np.clip(mix, 0.0, 0.5))
        return 0.5 * pr[None, :] + (1.0 - pr[None, :]) * mix


# --------------------------------------------------------------------------------------------------
# The particle posterior
# --------------------------------------------------------------------------------------------------


def _vector(x: Any, name: str, d: int | None) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1 or (d is not None and arr.shape[0] != d):
        want = "(d,)" if d is None else f"({d},)"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def _batch(x: Any, name: str, d: int) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != d:
        raise ValueError(f"{name} must have shape (k, {d}) or ({d},), got {np.shape(x)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def _logsumexp(x: np.ndarray) -> float:
    m = float(np.max(x))
    return m + math.log(float(np.sum(np.exp(x - m))))


class IBPS:
    """Particle posterior over utility weights ``w`` under the seed's noisy teacher model.

    Hyperparameters (stored as given; validated when the state is created):

    Args:
        n_particles: number of particles ``N``.
        M: the robot's assumption ``M_A`` on the teacher's noise: delta uniform on ``[0, M]``, in
            utility units (the same units as ``<w, phi>``). Used for answers given without an
            explicit response model.
        ess_threshold: resample when the effective sample size falls below this fraction of ``N``
            (0 never resamples, 1 resamples after every informative answer).
        n_rejuvenation_moves: random-walk Metropolis-Hastings moves after each resampling (0: none).
        prior: prior on ``w``: ``"gaussian"`` (isotropic ``N(0, prior_scale^2 I)``), ``"sphere"``
            (uniform on the sphere of radius ``prior_scale``; only the direction of ``w`` is
            learned) or ``"ball"`` (uniform in the ball of radius ``prior_scale``). The scale
            matters because the noise model compares utility gaps with ``M``.
        prior_scale: standard deviation (gaussian) or radius (sphere, ball) of the prior.
        likelihood_floor: floor on each answer's likelihood in the log domain (module docstring).
        step_scale: initial random-walk step, as a multiple of ``2.38 / sqrt(d)`` times the particle
            covariance's Cholesky factor; adapted between moves to keep acceptance in [0.15, 0.5].
        random_state: seed or ``np.random.Generator``; the only source of randomness.

    Attributes (after :meth:`initialize`, :meth:`fit` or the first :meth:`update`):
        particles_: ``(N, d)`` particle positions ``w``.
        log_weights_: ``(N,)`` normalized log weights (``logsumexp = 0``).
        loglik_: ``(N,)`` each particle's total log-likelihood over all constraints seen.
        ess_: effective sample size ``1 / sum(weights^2)``, in ``[1, N]``.
        n_resamples_: number of resampling steps so far.
        n_rejuvenations_: number of rejuvenation passes so far (of ``n_rejuvenation_moves`` each).
        acceptance_rate_: mean MH acceptance rate of the last rejuvenation pass (nan before any).
        n_updates_: number of answers incorporated (ties included, skips excluded).
        constraints_: ``(m, d)`` stored constraints ``phi_winner - phi_loser`` (``phi_a - phi_b``
            for ties).
        is_tie_: ``(m,)`` bool, which constraints are ties.
        response_models_: the ``m`` response models the answers were given under.
        n_features_in_: ``d``.
        rng_: the generator in use.
    """

    def __init__(
        self,
        n_particles: int = 10_000,
        M: float = 1.0,
        ess_threshold: float = 0.5,
        n_rejuvenation_moves: int = 5,
        prior: str = "gaussian",
        prior_scale: float = 1.0,
        likelihood_floor: float = DEFAULT_LIKELIHOOD_FLOOR,
        step_scale: float = 1.0,
        random_state: int | np.random.Generator | None = None,
    ) -> None:
        self.n_particles = n_particles
        self.M = M
        self.ess_threshold = ess_threshold
        self.n_rejuvenation_moves = n_rejuvenation_moves
        self.prior = prior
        self.prior_scale = prior_scale
        self.likelihood_floor = likelihood_floor
        self.step_scale = step_scale
        self.random_state = random_state

    # ---------------------------------------------------------------- validation and state

    def _check_params(self) -> None:
        if isinstance(self.n_particles, bool) or not isinstance(self.n_particles, int | np.integer):
            raise ValueError(f"n_particles must be an int >= 2, got {self.n_particles!r}")
        if self.n_particles < 2:
            raise ValueError(f"n_particles must be an int >= 2, got {self.n_particles!r}")
        _check_M(self.M)
        ess = self.ess_threshold
        if (
            isinstance(ess, bool)
            or not isinstance(ess, int | float | np.integer | np.floating)
            or not 0.0 <= float(ess) <= 1.0
        ):
            raise ValueError(f"ess_threshold must be a number in [0, 1], got {ess!r}")
        moves = self.n_rejuvenation_moves
        if isinstance(moves, bool) or not isinstance(moves, int | np.integer) or moves < 0:
            raise ValueError(f"n_rejuvenation_moves must be an int >= 0, got {moves!r}")
        if self.prior not in _PRIORS:
            raise ValueError(f"prior must be one of {_PRIORS}, got {self.prior!r}")
        _check_M(self.prior_scale, "prior_scale")
        _check_floor(self.likelihood_floor)
        _check_M(self.step_scale, "step_scale")

    def _require_state(self) -> None:
        if not hasattr(self, "particles_"):
            raise ValueError(
                "IBPS has no posterior yet: call initialize(), fit() or update() first"
            )

    @property
    def weights_(self) -> np.ndarray:
        """``(N,)`` normalized particle weights."""
        self._require_state()
        return np.exp(self.log_weights_)

    @property
    def mean_(self) -> np.ndarray:
        """``(d,)`` posterior mean of ``w``."""
        return self.weights_ @ self.particles_

    def sample_prior(self, n: int, d: int, rng: np.random.Generator) -> np.ndarray:
        """Draw ``(n, d)`` points from the prior on ``w``."""
        self._check_params()
        s = float(self.prior_scale)
        g = rng.standard_normal((n, d))
        if self.prior == "gaussian":
            return s * g
        direction = g / np.linalg.norm(g, axis=1, keepdims=True)
        if self.prior == "sphere":
            return s * direction
        return s * direction * rng.random((n, 1)) ** (1.0 / d)

    def log_prior(self, w: np.ndarray) -> np.ndarray:
        """Unnormalized log prior at ``(n, d)`` points, ``(n,)`` (``-inf`` outside the ball)."""
        s = float(self.prior_scale)
        sq = np.einsum("ij,ij->i", w, w)
        if self.prior == "gaussian":
            return -0.5 * sq / (s * s)
        if self.prior == "ball":
            return np.where(sq <= s * s, 0.0, -np.inf)
        return np.zeros(w.shape[0])

    def initialize(self, d: int | None = None, particles: Any = None, weights: Any = None) -> IBPS:
        """Reset the posterior: particles from the prior, or the given ones.

        Args:
            d: descriptor dimension (required when ``particles`` is None).
            particles: optional ``(N', d)`` starting particles (e.g. merged from a neighbour); then
                ``N'`` replaces ``n_particles`` for this posterior.
            weights: optional ``(N',)`` non-negative weights for ``particles`` (normalized here).

        Returns:
            self, with no constraints.
        """
        self._check_params()
        self.rng_ = np.random.default_rng(self.random_state)
        if particles is None:
            if weights is not None:
                raise ValueError("weights given without particles")
            if isinstance(d, bool) or not isinstance(d, int | np.integer) or d < 1:
                raise ValueError(f"d must be an int >= 1, got {d!r}")
            if self.prior == "sphere" and d < 2:
                raise ValueError(f"the sphere prior needs d >= 2, got {d}")
            pts = self.sample_prior(int(self.n_particles), int(d), self.rng_)
        else:
            pts = np.array(particles, dtype=np.float64)
            if pts.ndim != 2 or pts.shape[0] < 2 or (d is not None and pts.shape[1] != d):
                want = f"(N, {d})" if d is not None else "(N, d) with N >= 2"
                raise ValueError(f"particles must have shape {want}, got {pts.shape}")
            if not np.all(np.isfinite(pts)):
                raise ValueError("particles must be finite (no NaN or inf)")
        n, dim = pts.shape
        if weights is None:
            lw = np.full(n, -math.log(n))
        else:
            w = np.asarray(weights, dtype=np.float64)
            if w.shape != (n,):
                raise ValueError(f"weights must have shape ({n},), got {w.shape}")
            if not (np.all(np.isfinite(w)) and np.all(w >= 0.0) and w.sum() > 0.0):
                raise ValueError("weights must be finite, >= 0, with a positive sum")
            with np.errstate(divide="ignore"):
                lw = np.log(w / w.sum())
        self.particles_ = pts
        self.log_weights_ = lw
        self.loglik_ = np.zeros(n)
        self.ess_ = self._ess()
        self.n_resamples_ = 0
        self.n_rejuvenations_ = 0
        self.acceptance_rate_ = float("nan")
        self.n_updates_ = 0
        self.n_features_in_ = dim
        self.constraints_ = np.zeros((0, dim))
        self.is_tie_ = np.zeros(0, dtype=bool)
        self.response_models_: list[ResponseModel] = []
        self._default_model = UniformDeltaModel(self.M)
        return self

    def _ess(self) -> float:
        w = np.exp(self.log_weights_)
        return float(1.0 / np.sum(w * w))

    # ---------------------------------------------------------------- learning

    def fit(
        self,
        descriptors: Any,
        preferences: Any,
        ties: Any = None,
        response_models: ResponseModel | Sequence[ResponseModel | None] | None = None,
    ) -> IBPS:
        """Posterior from scratch given an archive of descriptors and its constraints.

        Answers are incorporated one by one, preferences first and then ties, exactly as repeated
        :meth:`update` / :meth:`update_tie` calls would (resampling and rejuvenating on the way).

        Args:
            descriptors: ``(n, d)`` descriptors ``phi`` of the archive's policies.
            preferences: ``(m, 2)`` int indices into ``descriptors``: row ``[i, j]`` means
                ``pi_i > pi_j`` (winner, loser).
            ties: optional ``(k, 2)`` int index pairs judged equal.
            response_models: None (every answer under ``UniformDeltaModel(M)``), one model for all,
                or a sequence of ``m + k`` models (None entries mean the default), preferences
                first.

        Returns:
            self.
        """
        self._check_params()
        phi = np.asarray(descriptors, dtype=np.float64)
        if phi.ndim != 2 or phi.shape[0] < 1 or phi.shape[1] < 1:
            raise ValueError(f"descriptors must have shape (n, d), got {phi.shape}")
        if not np.all(np.isfinite(phi)):
            raise ValueError("descriptors must be finite (no NaN or inf)")
        pref = self._index_pairs(preferences, "preferences", phi.shape[0])
        tie = self._index_pairs(ties, "ties", phi.shape[0])
        total = pref.shape[0] + tie.shape[0]
        if response_models is None or isinstance(response_models, ResponseModel):
            models: list[ResponseModel | None] = [response_models] * total
        else:
            models = list(response_models)
            if len(models) != total:
                raise ValueError(
                    f"response_models must have {total} entries (preferences then ties), "
                    f"got {len(models)}"
                )
        self.initialize(d=phi.shape[1])
        for r, (i, j) in enumerate(pref):
            self._incorporate(phi[i] - phi[j], False, models[r])
        for r, (i, j) in enumerate(tie):
            self._incorporate(phi[i] - phi[j], True, models[pref.shape[0] + r])
        return self

    @staticmethod
    def _index_pairs(x: Any, name: str, n: int) -> np.ndarray:
        if x is None:
            return np.zeros((0, 2), dtype=np.int64)
        arr = np.asarray(x)
        if arr.size == 0:
            return np.zeros((0, 2), dtype=np.int64)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise ValueError(f"{name} must have shape (m, 2), got {arr.shape}")
        if not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(f"{name} must hold integer indices, got dtype {arr.dtype}")
        if arr.min() < 0 or arr.max() >= n:
            raise ValueError(f"{name} indices must be in [0, {n}), got [{arr.min()}, {arr.max()}]")
        return arr.astype(np.int64)

    def update(
        self, phi_winner: Any, phi_loser: Any, response_model: ResponseModel | None = None
    ) -> IBPS:
        """Incorporate one strict answer ``pi_winner > pi_loser``.

        Args:
            phi_winner: ``(d,)`` descriptor of the preferred policy.
            phi_loser: ``(d,)`` descriptor of the other.
            response_model: the answering teacher's model (e.g. from
                :meth:`swarm.learners.competence.CompetenceEstimator.response_model`); None means
                ``UniformDeltaModel(M)``.

        Returns:
            self (creating the prior posterior first if there is none).
        """
        diff = self._pair_diff(phi_winner, phi_loser, "phi_winner", "phi_loser")
        self._incorporate(diff, False, response_model)
        return self

    def update_tie(
        self, phi_a: Any, phi_b: Any, response_model: ResponseModel | None = None
    ) -> IBPS:
        """Incorporate one tie between ``phi_a`` and ``phi_b`` (half a vote each way)."""
        diff = self._pair_diff(phi_a, phi_b, "phi_a", "phi_b")
        self._incorporate(diff, True, response_model)
        return self

    def update_answer(
        self,
        phi_a: Any,
        phi_b: Any,
        verdict: str,
        response_model: ResponseModel | None = None,
    ) -> IBPS:
        """Incorporate a protocol verdict on ``(a, b)``: ``a``, ``b``, ``tie`` or ``skip``."""
        if verdict not in _VERDICTS:
            raise ValueError(f"verdict must be one of {_VERDICTS}, got {verdict!r}")
        if verdict == "a":
            return self.update(phi_a, phi_b, response_model)
        if verdict == "b":
            return self.update(phi_b, phi_a, response_model)
        if verdict == "tie":
            return self.update_tie(phi_a, phi_b, response_model)
        self._pair_diff(phi_a, phi_b, "phi_a", "phi_b")  # a skip still validates its input
        return self

    def _pair_diff(self, x: Any, y: Any, nx: str, ny: str) -> np.ndarray:
        d = self.n_features_in_ if hasattr(self, "particles_") else None
        a = _vector(x, nx, d)
        b = _vector(y, ny, a.shape[0])
        if d is None:
            self.initialize(d=a.shape[0])
        return a - b

    def _incorporate(self, diff: np.ndarray, tie: bool, model: ResponseModel | None) -> None:
        if model is None:
            model = self._default_model
        elif not isinstance(model, ResponseModel):
            raise ValueError(f"response_model must be a ResponseModel or None, got {model!r}")
        floor = float(self.likelihood_floor)
        z = self.particles_ @ diff
        lo = model.lower(np.abs(z))
        ll = _log_tie_from_lower(lo, floor) if tie else _log_from_lower(lo, z < 0.0, floor)
        lw = self.log_weights_ + ll
        self.log_weights_ = lw - _logsumexp(lw)
        self.loglik_ = self.loglik_ + ll
        self.constraints_ = np.concatenate([self.constraints_, diff[None, :]])
        self.is_tie_ = np.append(self.is_tie_, tie)
        self.response_models_.append(model)
        self.n_updates_ += 1
        self.ess_ = self._ess()
        if self.ess_ < float(self.ess_threshold) * self.particles_.shape[0]:
            self.resample()

    # ---------------------------------------------------------------- resampling and rejuvenation

    def resample(self) -> IBPS:
        """Systematic resampling, then rejuvenation if ``n_rejuvenation_moves > 0``.

        Called automatically when the ESS drops below the threshold; public for callers that want
        an equally weighted set (e.g. before sending particles to a neighbour).
        """
        self._require_state()
        n = self.particles_.shape[0]
        cdf = np.cumsum(np.exp(self.log_weights_))
        cdf[-1] = 1.0
        u = (self.rng_.random() + np.arange(n)) / n
        idx = np.minimum(np.searchsorted(cdf, u, side="right"), n - 1)
        self.particles_ = self.particles_[idx]
        self.loglik_ = self.loglik_[idx]
        self.log_weights_ = np.full(n, -math.log(n))
        self.ess_ = float(n)
        self.n_resamples_ += 1
        if self.n_rejuvenation_moves > 0:
            self._rejuvenate()
        return self

    def constraint_loglik(self, w: Any) -> np.ndarray:
        """Total log-likelihood of all stored constraints at ``(n, d)`` points ``w``, ``(n,)``."""
        self._require_state()
        w = np.asarray(w, dtype=np.float64)
        out = np.zeros(w.shape[0])
        m = self.constraints_.shape[0]
        if m == 0:
            return out
        floor = float(self.likelihood_floor)
        groups: dict[tuple, list[int]] = {}
        for j, model in enumerate(self.response_models_):
            key = (type(model), model.batch_key(), bool(self.is_tie_[j]))
            groups.setdefault(key, []).append(j)
        for (cls, _, tie), cols in groups.items():
            for start in range(0, len(cols), _COLUMN_BLOCK):
                block = np.asarray(cols[start : start + _COLUMN_BLOCK])
                z = w @ self.constraints_[block].T  # (n, b)
                lo = cls.batch_lower([self.response_models_[j] for j in block], np.abs(z))
                if tie:
                    ll = _log_tie_from_lower(lo, floor)
                else:
                    ll = _log_from_lower(lo, z < 0.0, floor)
                out += ll.sum(axis=1)
        return out

    def log_target(self, w: Any) -> np.ndarray:
        """Unnormalized log posterior ``log p(w) + sum_j log P(answer_j | w)`` at ``(n, d)`` w."""
        w = np.asarray(w, dtype=np.float64)
        return self.log_prior(w) + self.constraint_loglik(w)

    def _rejuvenate(self) -> None:
        x = self.particles_
        n, d = x.shape
        if self.prior == "sphere":
            # Isotropic proposals keep the projected random walk symmetric on the sphere.
            chol = math.sqrt(float(np.mean(np.var(x, axis=0))) + 1e-12) * np.eye(d)
        else:
            cov = np.atleast_2d(np.cov(x, rowvar=False))
            cov = cov + (1e-10 * (np.trace(cov) / d) + 1e-12) * np.eye(d)
            try:
                chol = np.linalg.cholesky(cov)
            except np.linalg.LinAlgError:
                chol = np.diag(np.sqrt(np.maximum(np.diag(cov), 1e-12)))
        scale = float(self.step_scale) * 2.38 / math.sqrt(d)
        current = self.log_prior(x) + self.loglik_
        loglik = self.loglik_.copy()
        rates = []
        for _ in range(int(self.n_rejuvenation_moves)):
            prop = x + scale * (self.rng_.standard_normal((n, d)) @ chol.T)
            if self.prior == "sphere":
                prop *= float(self.prior_scale) / np.linalg.norm(prop, axis=1, keepdims=True)
            prop_ll = self.constraint_loglik(prop)
            prop_target = self.log_prior(prop) + prop_ll
            with np.errstate(invalid="ignore"):
                accept = np.log(self.rng_.random(n)) < prop_target - current
            x = np.where(accept[:, None], prop, x)
            current = np.where(accept, prop_target, current)
            loglik = np.where(accept, prop_ll, loglik)
            rate = float(np.mean(accept))
            rates.append(rate)
            if rate < 0.15:
                scale *= 0.6
            elif rate > 0.5:
                scale *= 1.5
        self.particles_ = x
        self.loglik_ = loglik
        self.acceptance_rate_ = float(np.mean(rates))
        self.n_rejuvenations_ += 1

    # ---------------------------------------------------------------- query selection

    def expected_utility(self, phi: Any) -> np.ndarray:
        """Posterior mean utility ``EU(pi) = E_w[<w, phi(pi)>]`` of ``(k, d)`` descriptors."""
        self._require_state()
        return _batch(phi, "phi", self.n_features_in_) @ self.mean_

    def prob_prefer(
        self, phi_a: Any, phi_b: Any, response_model: ResponseModel | None = None
    ) -> np.ndarray:
        """Predictive ``P(pi_a > pi_b | U) = sum_i weight_i F(<w_i, phi_a - phi_b>)``.

        Args:
            phi_a: ``(k, d)`` or ``(d,)``.
            phi_b: ``(k, d)`` or ``(d,)`` (broadcast against ``phi_a``).
            response_model: the teacher's model; None means ``UniformDeltaModel(M)``.

        Returns:
            ``(k,)`` probabilities.
        """
        ua, ub = self._pair_utilities(phi_a, phi_b)
        model = self._model(response_model)
        return self.weights_ @ model.prob(ua - ub)

    def _model(self, response_model: ResponseModel | None) -> ResponseModel:
        if response_model is None:
            return self._default_model
        if not isinstance(response_model, ResponseModel):
            raise ValueError(
                f"response_model must be a ResponseModel or None, got {response_model!r}"
            )
        return response_model

    def _pair_utilities(self, phi_a: Any, phi_b: Any) -> tuple[np.ndarray, np.ndarray]:
        """Per-particle utilities ``(N, k)`` of both sides of ``k`` pairs."""
        self._require_state()
        d = self.n_features_in_
        a = _batch(phi_a, "phi_a", d)
        b = _batch(phi_b, "phi_b", d)
        if a.shape[0] != b.shape[0]:
            if a.shape[0] == 1:
                a = np.broadcast_to(a, b.shape)
            elif b.shape[0] == 1:
                b = np.broadcast_to(b, a.shape)
            else:
                raise ValueError(
                    f"phi_a and phi_b must have the same number of rows (or one), "
                    f"got {a.shape[0]} and {b.shape[0]}"
                )
        return self.particles_ @ a.T, self.particles_ @ b.T

    def epu(
        self,
        phi_a: Any,
        phi_b: Any,
        candidates_for_max: Any = None,
        response_model: ResponseModel | None = None,
    ) -> np.ndarray:
        """Expected posterior utility of asking about each pair, by importance sampling.

        ``EPU_N({a, b}) = P(a > b | U) EU*(U + {a > b}) + P(a < b | U) EU*(U + {a < b})`` with
        ``EU*(U) = max_c E_w[<w, phi_c> | U]`` over ``candidates_for_max`` plus the pair itself. The
        hypothetical posteriors reuse the current particles, reweighted by the likelihood of each
        answer: ``P(a > b | U) EU*(U + {a > b}) = max_c sum_i weight_i F(z_i) <w_i, phi_c>``.

        Args:
            phi_a: ``(k, d)`` or ``(d,)``.
            phi_b: ``(k, d)`` or ``(d,)``.
            candidates_for_max: optional ``(C, d)`` descriptors (e.g. the archive).
            response_model: the teacher's model; None means ``UniformDeltaModel(M)``.

        Returns:
            ``(k,)`` EPU values, in utility units.
        """
        ua, ub = self._pair_utilities(phi_a, phi_b)
        model = self._model(response_model)
        f = model.prob(ua - ub)  # (N, k)
        w = self.weights_[:, None]
        plus, minus = w * f, w * (1.0 - f)
        best_plus = np.maximum(np.sum(plus * ua, axis=0), np.sum(plus * ub, axis=0))
        best_minus = np.maximum(np.sum(minus * ua, axis=0), np.sum(minus * ub, axis=0))
        if candidates_for_max is not None:
            cand = np.asarray(candidates_for_max, dtype=np.float64)
            if cand.ndim != 2 or cand.shape[1] != self.n_features_in_ or cand.shape[0] == 0:
                raise ValueError(
                    f"candidates_for_max must have shape (C, {self.n_features_in_}), "
                    f"got {cand.shape}"
                )
            if not np.all(np.isfinite(cand)):
                raise ValueError("candidates_for_max must be finite (no NaN or inf)")
            uc = self.particles_ @ cand.T  # (N, C)
            best_plus = np.maximum(best_plus, np.max(plus.T @ uc, axis=1))
            best_minus = np.maximum(best_minus, np.max(minus.T @ uc, axis=1))
        return best_plus + best_minus

    def eus(self, phi_a: Any, phi_b: Any) -> np.ndarray:
        """Expected utility of selection under the noiseless response model.

        ``EUS({a, b}) = E_w[<w, phi_a> 1(a > b | w)] + E_w[<w, phi_b> 1(b > a | w)]
        = E_w[max(<w, phi_a>, <w, phi_b>)]``: the seed's approximation of EPU.

        Args:
            phi_a: ``(k, d)`` or ``(d,)``.
            phi_b: ``(k, d)`` or ``(d,)``.

        Returns:
            ``(k,)`` EUS values.
        """
        ua, ub = self._pair_utilities(phi_a, phi_b)
        return self.weights_ @ np.maximum(ua, ub)
