"""Error models: how a simulated teacher turns two hidden utilities into a verdict.

A simulated teacher knows the true utilities ``ja = J(a)`` and ``jb = J(b)`` of the two
demonstrations it is shown and answers through one of these models. Each model is a small frozen
dataclass holding its parameters (checked at construction: a ValueError names the parameter, the
expected range and the value given) with three methods:

- ``prob(ja, jb, *, t=0, steps=None) -> (p_a, p_b, p_tie, p_skip)``: the exact probability of
  each verdict, in the order of `teachers.base.VERDICTS`, as float64 arrays of the broadcast
  shape of ``ja`` and ``jb`` (0-d for scalars). They sum to 1.
- ``sample(ja, jb, rng, *, t=0, steps=None) -> Verdict``: one answer for scalar utilities, drawn
  with the given ``np.random.Generator`` only, from the model's generative story (noise added to
  the utility difference, a coin flip, ...), so that sampling and ``prob`` are two independent
  descriptions of the same law.
- ``scaled(factor) -> ErrorModel``: the model that treats utilities ``factor * J`` the way this one
  treats ``J`` (parameters with units of utility are multiplied by ``factor``, inverse-utility
  ones such as B-Pref's ``beta`` divided). ``m.scaled(c).prob(c * ja, c * jb) == m.prob(ja, jb)``.

Two optional inputs exist for the models that need more than the two utilities; every model accepts
them and those that do not need them ignore them, so a caller can always pass them:

- ``t``: the teacher's query counter, ``0`` for its first query, ``1`` for the next, ... (an int
  or an integer array broadcasting with the utilities). Only `DriftingDelta` uses it.
- ``steps``: ``(steps_a, steps_b)``, the per-step utilities of the two demonstrations, arrays of
  shape ``(..., H_a)`` and ``(..., H_b)`` whose last-axis sums are ``ja`` and ``jb``. Only
  `BPref` uses them, to discount a myopic teacher's returns.

Utilities and all parameters with units of utility (``delta``, ``eps``, ``temperature``, B-Pref's
``utility_range``) are in the scenario's utility units; `teachers.competence` builds models from
specs written as fractions of a scenario's utility range.

The models, with ``z = ja - jb``:

========================  ============================================================  ======
model                     P(a)                                                          ties
========================  ============================================================  ======
`Oracle`                  1 if z > 0, 0 if z < 0                                        z = 0
`RandomTeacher`           1/2                                                           never
`GaussianNoise` (eps)     Phi(z / eps): a iff ja > jb + N(0, eps^2)                     never
`LuceShepard` (T)         exp(ja/T) / (exp(ja/T) + exp(jb/T)) = sigmoid(z / T)          never
`DeltaNoise` (delta)      clip(1/2 + z / (2 delta), 0, 1) (seed 1's P_N)                never
`DriftingDelta`           the same with delta_t changing with the query counter t       never
`BPref`                   Lee et al. 2021's simulated teachers (skip, equal, mistakes)  yes
========================  ============================================================  ======
"""

from __future__ import annotations

import math
import numbers
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import expit, ndtr

from teachers.base import Verdict

__all__ = [
    "BPREF_PRESETS",
    "BPref",
    "DeltaNoise",
    "DriftingDelta",
    "ErrorModel",
    "GaussianNoise",
    "LuceShepard",
    "Oracle",
    "Probs",
    "RandomTeacher",
    "Steps",
]

Probs = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""``(p_a, p_b, p_tie, p_skip)``, float64 arrays of one shape."""

Steps = tuple[ArrayLike, ArrayLike]
"""``(steps_a, steps_b)``: per-step utilities, shapes ``(..., H_a)`` and ``(..., H_b)``."""


# --- validation helpers -------------------------------------------------------------------------
def _param(obj: object, name: str, expected: str, ok: Callable[[float], bool]) -> None:
    """Check a real-valued field of a frozen dataclass and store it as a float."""
    value = getattr(obj, name)
    if (
        isinstance(value, bool)
        or not isinstance(value, numbers.Real)
        or not ok(float(value))  # NaN fails every comparison, so it fails here
    ):
        raise ValueError(f"{type(obj).__name__}: {name} must be {expected}, got {value!r}")
    object.__setattr__(obj, name, float(value))


def _finite_positive(x: float) -> bool:
    return math.isfinite(x) and x > 0


def _finite_nonnegative(x: float) -> bool:
    return math.isfinite(x) and x >= 0


def _unit_interval(x: float) -> bool:
    return 0.0 <= x <= 1.0


def _check_factor(factor: float) -> float:
    if isinstance(factor, bool) or not isinstance(factor, numbers.Real):
        raise ValueError(f"scale factor must be a finite number > 0, got {factor!r}")
    if not _finite_positive(float(factor)):
        raise ValueError(f"scale factor must be a finite number > 0, got {factor!r}")
    return float(factor)


def _pair(ja: ArrayLike, jb: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Both utilities as float64 arrays of their broadcast shape, checked finite."""
    a = np.asarray(ja, dtype=np.float64)
    b = np.asarray(jb, dtype=np.float64)
    try:
        a, b = np.broadcast_arrays(a, b)
    except ValueError:
        raise ValueError(
            f"ja and jb must broadcast together, got shapes {a.shape} and {b.shape}"
        ) from None
    bad = np.count_nonzero(~np.isfinite(a)) + np.count_nonzero(~np.isfinite(b))
    if bad:
        raise ValueError(f"utilities ja and jb must be finite, got {bad} non-finite values")
    return a, b


def _scalar_pair(ja: float, jb: float) -> tuple[float, float]:
    """Both utilities as finite Python floats (``sample`` answers one query)."""
    if np.ndim(ja) != 0 or np.ndim(jb) != 0:
        raise ValueError(
            f"sample takes scalar utilities, got shapes {np.shape(ja)} and {np.shape(jb)}"
        )
    try:
        a, b = float(ja), float(jb)
    except (TypeError, ValueError):
        raise ValueError(f"utilities must be numbers, got {ja!r} and {jb!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"utilities ja and jb must be finite, got {ja!r} and {jb!r}")
    return a, b


def _query_index(t: ArrayLike) -> np.ndarray:
    """The query counter as an int64 array, checked non-negative."""
    arr = np.asarray(t)
    if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"t must be a non-negative integer query index, got {t!r}")
    if arr.size and int(arr.min()) < 0:
        raise ValueError(f"t must be a non-negative integer query index, got {t!r}")
    return arr.astype(np.int64)


def _probs(p_a: ArrayLike, p_b: ArrayLike, p_tie: ArrayLike, p_skip: ArrayLike) -> Probs:
    arrays = np.broadcast_arrays(
        *(np.asarray(p, dtype=np.float64) for p in (p_a, p_b, p_tie, p_skip))
    )
    p_a, p_b, p_tie, p_skip = (np.array(p) for p in arrays)
    return p_a, p_b, p_tie, p_skip


def _delta_p(z: np.ndarray, delta: ArrayLike) -> np.ndarray:
    """Seed 1's P_N(z; delta) elementwise; at delta = 0 the step function, 1/2 at z = 0."""
    z, delta = np.broadcast_arrays(z, delta)
    safe = np.where(delta > 0, delta, 1.0)
    ramp = np.clip(0.5 + z / (2.0 * safe), 0.0, 1.0)
    step = np.where(z > 0, 1.0, np.where(z < 0, 0.0, 0.5))
    return np.where(delta > 0, ramp, step)


def _delta_sample(z: float, delta: float, rng: np.random.Generator) -> Verdict:
    """a iff z + U > 0 with U ~ Uniform[-delta, delta]: P(a) = clip(1/2 + z / (2 delta), 0, 1)."""
    u = rng.uniform(-delta, delta) if delta > 0 else 0.0
    if u > -z:  # z + u > 0, compared without adding a small u to a large z
        return "a"
    if u < -z:
        return "b"
    return "a" if rng.random() < 0.5 else "b"  # z + u == 0: only when delta = 0 and z = 0


# --- the models ---------------------------------------------------------------------------------
class ErrorModel(ABC):
    """A teacher's error model: verdict probabilities given the two true utilities.

    See the module docstring for the contract of ``prob``, ``sample`` and ``scaled`` and for the
    optional ``t`` (query counter) and ``steps`` (per-step utilities) inputs.
    """

    @abstractmethod
    def prob(
        self, ja: ArrayLike, jb: ArrayLike, *, t: ArrayLike = 0, steps: Steps | None = None
    ) -> Probs:
        """Exact ``(p_a, p_b, p_tie, p_skip)`` for utilities ``ja``, ``jb`` (broadcast)."""

    @abstractmethod
    def sample(
        self,
        ja: float,
        jb: float,
        rng: np.random.Generator,
        *,
        t: int = 0,
        steps: Steps | None = None,
    ) -> Verdict:
        """One verdict for the scalar utilities ``ja``, ``jb``, drawn with ``rng``."""

    @abstractmethod
    def scaled(self, factor: float) -> ErrorModel:
        """The same teacher for utilities multiplied by ``factor`` (> 0)."""


@dataclass(frozen=True)
class Oracle(ErrorModel):
    """The noiseless teacher: ``a`` if ja > jb, ``b`` if jb > ja, ``tie`` if they are equal."""

    def prob(
        self, ja: ArrayLike, jb: ArrayLike, *, t: ArrayLike = 0, steps: Steps | None = None
    ) -> Probs:
        a, b = _pair(ja, jb)
        return _probs(a > b, b > a, a == b, 0.0)

    def sample(
        self,
        ja: float,
        jb: float,
        rng: np.random.Generator,
        *,
        t: int = 0,
        steps: Steps | None = None,
    ) -> Verdict:
        a, b = _scalar_pair(ja, jb)
        return "a" if a > b else "b" if b > a else "tie"

    def scaled(self, factor: float) -> Oracle:
        _check_factor(factor)
        return self


@dataclass(frozen=True)
class RandomTeacher(ErrorModel):
    """The incompetent teacher: ``a`` or ``b`` with probability 1/2 each, whatever J says.

    It is `DeltaNoise` in the limit delta -> infinity; it never ties or skips.
    """

    def prob(
        self, ja: ArrayLike, jb: ArrayLike, *, t: ArrayLike = 0, steps: Steps | None = None
    ) -> Probs:
        a, _ = _pair(ja, jb)
        return _probs(np.full(a.shape, 0.5), 0.5, 0.0, 0.0)

    def sample(
        self,
        ja: float,
        jb: float,
        rng: np.random.Generator,
        *,
        t: int = 0,
        steps: Steps | None = None,
    ) -> Verdict:
        _scalar_pair(ja, jb)
        return "a" if rng.random() < 0.5 else "b"

    def scaled(self, factor: float) -> RandomTeacher:
        _check_factor(factor)
        return self


@dataclass(frozen=True)
class GaussianNoise(ErrorModel):
    """Prefers ``a`` when ``J(a) > J(b) + N(0, eps^2)``: P(a) = Phi((ja - jb) / eps).

    Attributes:
        eps: standard deviation of the noise on the utility difference, utility units, > 0
            (for eps = 0 use `Oracle`).
    """

    eps: float

    def __post_init__(self) -> None:
        _param(self, "eps", "a finite number > 0", _finite_positive)

    def prob(
        self, ja: ArrayLike, jb: ArrayLike, *, t: ArrayLike = 0, steps: Steps | None = None
    ) -> Probs:
        a, b = _pair(ja, jb)
        z = a - b
        # both tails from ndtr rather than 1 - p, which loses them to rounding
        return _probs(ndtr(z / self.eps), ndtr(-z / self.eps), 0.0, 0.0)

    def sample(
        self,
        ja: float,
        jb: float,
        rng: np.random.Generator,
        *,
        t: int = 0,
        steps: Steps | None = None,
    ) -> Verdict:
        a, b = _scalar_pair(ja, jb)
        return "a" if a - b > rng.normal(0.0, self.eps) else "b"

    def scaled(self, factor: float) -> GaussianNoise:
        return GaussianNoise(self.eps * _check_factor(factor))


@dataclass(frozen=True)
class LuceShepard(ErrorModel):
    """Luce-Shepard choice, i.e. Bradley-Terry: P(a) = exp(ja/T) / (exp(ja/T) + exp(jb/T)).

    Computed as sigmoid((ja - jb) / T), the same quantity without the exponentials of large
    utilities (J = 1e6 with T = 1 would overflow them). Sampling adds the difference of two Gumbel
    variables, a Logistic(0, 1) draw, to (ja - jb) / T.

    Attributes:
        temperature: T, utility units, > 0. Small T approaches `Oracle` on strict orders, large T
            approaches `RandomTeacher`.
    """

    temperature: float

    def __post_init__(self) -> None:
        _param(self, "temperature", "a finite number > 0", _finite_positive)

    def prob(
        self, ja: ArrayLike, jb: ArrayLike, *, t: ArrayLike = 0, steps: Steps | None = None
    ) -> Probs:
        a, b = _pair(ja, jb)
        x = (a - b) / self.temperature
        return _probs(expit(x), expit(-x), 0.0, 0.0)

    def sample(
        self,
        ja: float,
        jb: float,
        rng: np.random.Generator,
        *,
        t: int = 0,
        steps: Steps | None = None,
    ) -> Verdict:
        a, b = _scalar_pair(ja, jb)
        return "a" if (a - b) / self.temperature + rng.logistic() > 0 else "b"

    def scaled(self, factor: float) -> LuceShepard:
        return LuceShepard(self.temperature * _check_factor(factor))


@dataclass(frozen=True)
class DeltaNoise(ErrorModel):
    """Seed 1's teacher: with z = ja - jb, P(a) = 0 for z < -delta, 1/2 + z / (2 delta) for
    |z| <= delta, 1 for z > delta.

    Equivalently the teacher compares ``z + U`` with 0 for U ~ Uniform[-delta, delta], which is
    how it samples. delta = 0 is the oracle on strict orders; at exactly equal utilities this
    model tosses a coin for every delta (the limit of its formula) rather than answering ``tie``.
    It never ties or skips.

    Attributes:
        delta: half-width of the confusion band, utility units, >= 0. Large delta = less
            competent teacher.
    """

    delta: float

    def __post_init__(self) -> None:
        _param(self, "delta", "a finite number >= 0", _finite_nonnegative)

    def prob(
        self, ja: ArrayLike, jb: ArrayLike, *, t: ArrayLike = 0, steps: Steps | None = None
    ) -> Probs:
        a, b = _pair(ja, jb)
        z = a - b
        return _probs(_delta_p(z, self.delta), _delta_p(-z, self.delta), 0.0, 0.0)

    def sample(
        self,
        ja: float,
        jb: float,
        rng: np.random.Generator,
        *,
        t: int = 0,
        steps: Steps | None = None,
    ) -> Verdict:
        a, b = _scalar_pair(ja, jb)
        return _delta_sample(a - b, self.delta, rng)

    def scaled(self, factor: float) -> DeltaNoise:
        return DeltaNoise(self.delta * _check_factor(factor))


@dataclass(frozen=True)
class DriftingDelta(ErrorModel):
    """`DeltaNoise` whose delta changes along the teacher's queries (seed 1: "delta can vary
    along time", against a single hidden delta*).

    At query ``t`` (the teacher's query counter, 0 for its first query):

        delta_t = clip(delta0 + rate * t + walk_sd * S_t, 0, delta_max),
        S_0 = 0,  S_t = X_0 + ... + X_{t-1},  X_i ~ N(0, 1) iid.

    ``rate > 0`` is a teacher who tires, ``rate < 0`` one who learns the task; ``walk_sd > 0``
    adds a Gaussian random walk. The walk is a fixed path drawn from its own generator
    ``np.random.default_rng(seed)`` (not from the rng passed to ``sample``), so delta_t is a
    deterministic function of ``t`` and ``prob`` stays exact; the path is cached and extended on
    demand, and the same ``seed`` always gives the same path whatever order ``t`` is asked in.

    Attributes:
        delta0: delta at t = 0, utility units, finite, in [0, delta_max].
        rate: drift of delta per query, utility units per query, finite, any sign.
        delta_max: upper clip of delta_t, utility units, > 0 (``inf`` allowed: no upper clip).
        walk_sd: standard deviation of one random-walk step, utility units, finite, >= 0.
        seed: seed of the random-walk path, an int >= 0 (unused when walk_sd = 0).
    """

    delta0: float
    rate: float = 0.0
    delta_max: float = math.inf
    walk_sd: float = 0.0
    seed: int = 0
    _walk_cache: dict[str, np.ndarray] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        _param(self, "delta0", "a finite number >= 0", _finite_nonnegative)
        _param(self, "rate", "a finite number", math.isfinite)
        _param(
            self,
            "delta_max",
            f"a number >= delta0 = {self.delta0!r} and > 0 (inf allowed)",
            lambda x: x > 0 and x >= self.delta0,
        )
        _param(self, "walk_sd", "a finite number >= 0", _finite_nonnegative)
        if isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral):
            raise ValueError(f"DriftingDelta: seed must be an int >= 0, got {self.seed!r}")
        if self.seed < 0:
            raise ValueError(f"DriftingDelta: seed must be an int >= 0, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))

    def _walk(self, t: np.ndarray) -> np.ndarray:
        """S_t for every entry of ``t``, from the cached path (extended by doubling)."""
        need = int(t.max()) + 1 if t.size else 1
        path = self._walk_cache.get("path")
        if path is None or path.size < need:
            size = max(need, 2 * (0 if path is None else path.size), 1024)
            # standard_normal(n)[:m] == standard_normal(m): a longer path extends a shorter one
            x = np.random.default_rng(self.seed).standard_normal(size - 1)
            path = np.concatenate([[0.0], np.cumsum(x)])
            self._walk_cache["path"] = path
        return path[t]

    def delta_at(self, t: ArrayLike) -> np.ndarray:
        """delta_t for the query counter(s) ``t`` (int or integer array), utility units."""
        ts = _query_index(t)
        delta = self.delta0 + self.rate * ts.astype(np.float64)
        if self.walk_sd > 0:
            delta = delta + self.walk_sd * self._walk(ts)
        return np.clip(delta, 0.0, self.delta_max)

    def prob(
        self, ja: ArrayLike, jb: ArrayLike, *, t: ArrayLike = 0, steps: Steps | None = None
    ) -> Probs:
        a, b = _pair(ja, jb)
        delta = self.delta_at(t)
        z = a - b
        return _probs(_delta_p(z, delta), _delta_p(-z, delta), 0.0, 0.0)

    def sample(
        self,
        ja: float,
        jb: float,
        rng: np.random.Generator,
        *,
        t: int = 0,
        steps: Steps | None = None,
    ) -> Verdict:
        a, b = _scalar_pair(ja, jb)
        if np.ndim(t) != 0:
            raise ValueError(f"sample takes a scalar query index t, got shape {np.shape(t)}")
        return _delta_sample(a - b, float(self.delta_at(t)), rng)

    def scaled(self, factor: float) -> DriftingDelta:
        c = _check_factor(factor)
        return DriftingDelta(
            delta0=self.delta0 * c,
            rate=self.rate * c,
            delta_max=self.delta_max * c,
            walk_sd=self.walk_sd * c,
            seed=self.seed,
        )


@dataclass(frozen=True)
class BPref(ErrorModel):
    """The simulated teachers of B-Pref (Lee, Smith, Dragan, Abbeel 2021, "B-Pref: Benchmarking
    Preference-Based Reinforcement Learning"), as ``RewardModel.get_label`` in the reference code
    (rll-research/BPref, ``reward_model.py``) labels one pair of segments, on our returns J:

    1. skip: if ``skip_threshold = utility_range * eps_skip`` is > 0 and
       ``max(ja, jb) <= skip_threshold``, answer ``skip`` (the reference keeps a query only when
       the larger return is strictly above the threshold; it compares absolute returns, so J is
       measured from 0, the bottom of every scenario's utility range here).
    2. equal: if ``|ja - jb| < equal_threshold = utility_range * eps_equal``, answer ``tie``.
       Skip and equal use the undiscounted returns, as the reference does.
    3. label, on the discounted returns ``da``, ``db`` (below): if ``beta > 0``, Bradley-Terry,
       ``a`` with probability sigmoid(beta * (da - db)); if ``beta <= 0``, deterministic: ``a`` iff
       ``da >= db`` (the reference's ``1 * (sum_1 < sum_2)`` gives exactly equal returns to the
       first segment; with ``eps_equal > 0`` such a pair is a tie anyway).
    4. mistake: with probability ``eps_mistake`` the label of step 3 is flipped. Ties and skips
       are never flipped (the reference overwrites equal labels after flipping).

    Myopia: the reference discounts a segment's per-step rewards so that the last step weighs 1
    and step k of H weighs ``gamma ** (H - 1 - k)`` (recent steps count more). Our demonstrations
    carry a scalar utility; when per-step utilities are given (``steps=(steps_a, steps_b)``, each
    summing to its J, e.g. through ``SimulatedTeacher(step_utility=...)``) they are discounted
    that way. Without them the label uses J itself, so ``gamma`` has no effect: a myopic teacher
    without per-step utilities is the B-Pref oracle.

    The margin: the reference multiplies eps_skip and eps_equal by a margin, the mean true episode
    return scaled to the segment length, re-estimated as training goes. Here the margin is the
    fixed ``utility_range`` (max - min of the scenario's utility). The reference's training loop
    (``train_PEBBLE.py``, after the first reward update) passes ``new_margin * eps`` to
    ``set_teacher_thres_*``, which multiplies by eps again, so its thresholds there are
    ``margin * eps ** 2``: an accident, not the published model. Here the threshold is
    ``utility_range * eps``, unsquared.

    Attributes:
        beta: rationality, 1 / utility units; > 0 stochastic (Bradley-Terry), <= 0 deterministic.
        gamma: discount of the myopic teacher, in (0, 1]; 1 = not myopic.
        eps_mistake: probability of flipping the label, in [0, 1].
        eps_skip: skip threshold as a fraction of ``utility_range``, in [0, 1].
        eps_equal: tie threshold as a fraction of ``utility_range``, in [0, 1].
        utility_range: the margin, utility units, > 0.
    """

    beta: float = -1.0
    gamma: float = 1.0
    eps_mistake: float = 0.0
    eps_skip: float = 0.0
    eps_equal: float = 0.0
    utility_range: float = 1.0

    def __post_init__(self) -> None:
        _param(self, "beta", "a finite number", math.isfinite)
        _param(self, "gamma", "in (0, 1]", lambda x: 0.0 < x <= 1.0)
        _param(self, "eps_mistake", "in [0, 1]", _unit_interval)
        _param(self, "eps_skip", "in [0, 1]", _unit_interval)
        _param(self, "eps_equal", "in [0, 1]", _unit_interval)
        _param(self, "utility_range", "a finite number > 0", _finite_positive)

    @property
    def skip_threshold(self) -> float:
        """``utility_range * eps_skip``, utility units (0: never skips)."""
        return self.utility_range * self.eps_skip

    @property
    def equal_threshold(self) -> float:
        """``utility_range * eps_equal``, utility units (0: never ties)."""
        return self.utility_range * self.eps_equal

    def _discount(self, name: str, j: np.ndarray, per_step: ArrayLike) -> np.ndarray:
        s = np.asarray(per_step, dtype=np.float64)
        if s.ndim == 0 or s.shape[-1] == 0:
            raise ValueError(f"{name} must have shape (..., H) with H >= 1, got {s.shape}")
        if not np.all(np.isfinite(s)):
            raise ValueError(f"{name} must be finite")
        total = s.sum(axis=-1)
        try:
            consistent = np.allclose(total, j, rtol=1e-9, atol=1e-9 * self.utility_range)
        except ValueError:
            raise ValueError(
                f"{name} must have shape (..., H) broadcasting with the utilities {j.shape}, "
                f"got {s.shape}"
            ) from None
        if not consistent:
            raise ValueError(
                f"{name} must sum to its utility along the last axis, got sums {total} "
                f"for utilities {j}"
            )
        h = s.shape[-1]
        weights = self.gamma ** np.arange(h - 1, -1, -1, dtype=np.float64)
        return s @ weights

    def _returns(
        self, a: np.ndarray, b: np.ndarray, steps: Steps | None
    ) -> tuple[np.ndarray, np.ndarray]:
        if steps is None:
            return a, b
        if len(steps) != 2:
            raise ValueError(f"steps must be a pair (steps_a, steps_b), got {len(steps)} items")
        da = self._discount("steps_a", a, steps[0])
        db = self._discount("steps_b", b, steps[1])
        da, db, _ = np.broadcast_arrays(da, db, a)
        return da, db

    def prob(
        self, ja: ArrayLike, jb: ArrayLike, *, t: ArrayLike = 0, steps: Steps | None = None
    ) -> Probs:
        a, b = _pair(ja, jb)
        da, db = self._returns(a, b, steps)
        thr_skip = self.skip_threshold
        skip = (np.maximum(a, b) <= thr_skip) & (thr_skip > 0)
        equal = ~skip & (np.abs(a - b) < self.equal_threshold)
        if self.beta > 0:
            q_a = expit(self.beta * (da - db))
            q_b = expit(self.beta * (db - da))
        else:
            q_a = (da >= db).astype(np.float64)
            q_b = 1.0 - q_a
        m = self.eps_mistake
        answer = ~(skip | equal)
        p_a = np.where(answer, (1.0 - m) * q_a + m * q_b, 0.0)
        p_b = np.where(answer, (1.0 - m) * q_b + m * q_a, 0.0)
        return _probs(p_a, p_b, equal, skip)

    def sample(
        self,
        ja: float,
        jb: float,
        rng: np.random.Generator,
        *,
        t: int = 0,
        steps: Steps | None = None,
    ) -> Verdict:
        a, b = _scalar_pair(ja, jb)
        if self.skip_threshold > 0 and max(a, b) <= self.skip_threshold:
            return "skip"
        if abs(a - b) < self.equal_threshold:
            return "tie"
        da, db = (float(r) for r in self._returns(np.asarray(a), np.asarray(b), steps))
        if self.beta > 0:
            first = bool(rng.random() < expit(self.beta * (da - db)))
        else:
            first = da >= db
        if self.eps_mistake > 0 and rng.random() < self.eps_mistake:
            first = not first
        return "a" if first else "b"

    def scaled(self, factor: float) -> BPref:
        c = _check_factor(factor)
        return BPref(
            beta=self.beta / c if self.beta > 0 else self.beta,
            gamma=self.gamma,
            eps_mistake=self.eps_mistake,
            eps_skip=self.eps_skip,
            eps_equal=self.eps_equal,
            utility_range=self.utility_range * c,
        )


BPREF_PRESETS: dict[str, BPref] = {
    # name: BPref(beta, gamma, eps_mistake, eps_skip, eps_equal), the six teachers of the paper,
    # on a utility range of 1 (use .scaled(utility_range) for another scale).
    "oracle": BPref(-1.0, 1.0, 0.0, 0.0, 0.0),
    "stochastic": BPref(1.0, 1.0, 0.0, 0.0, 0.0),
    "mistake": BPref(-1.0, 1.0, 0.1, 0.0, 0.0),
    "skip": BPref(-1.0, 1.0, 0.0, 0.1, 0.0),
    "equal": BPref(-1.0, 1.0, 0.0, 0.0, 0.1),
    "myopic": BPref(-1.0, 0.9, 0.0, 0.0, 0.0),
}
"""B-Pref's published teachers ("stochastic" is the reference scripts' "noisy"), with
``utility_range = 1``."""
