"""Behavioral descriptors: trajectory -> quantized sensori-motor states -> normalized histogram.

A ``Codebook`` holds d sensori-motor states: k-means centroids of (observation, action) vectors
gathered from rollouts of random controllers in a scenario. It is fitted once per scenario
configuration, deterministic given a seed, and cached on disk (``$SWARM_TUTOR_CACHE`` or
``~/.cache/swarm-tutor``). One codebook serves every robot of a swarm, so their descriptors are
comparable. A demonstration's descriptor is the fraction of (robot, step) samples nearest to each
state; it sums to 1.

Also: ``occupancy_histogram``, the spatial counterpart (fraction of time in each cell of a grid),
and ``smooth_occupancy``, the same blurred by a Gaussian kernel over the grid.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
from scipy.cluster.vq import kmeans2

from scenarios.base import Scenario

__all__ = [
    "MAX_OCCUPANCY_SMOOTH",
    "Codebook",
    "cache_dir",
    "check_blur",
    "codebook_for",
    "occupancy_histogram",
    "smooth_occupancy",
]


def cache_dir() -> Path:
    """Directory for on-disk caches (codebooks)."""
    root = os.environ.get("SWARM_TUTOR_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "swarm-tutor"


class Codebook:
    """d sensori-motor states of a scenario.

    Attributes:
        centroids: ``(d, m)`` states, m = observation size + 2 (the wheel commands).
    """

    def __init__(self, centroids: np.ndarray) -> None:
        c = np.asarray(centroids, dtype=np.float64)
        if c.ndim != 2 or c.shape[0] < 1 or not np.all(np.isfinite(c)):
            raise ValueError(f"centroids must be a finite (d, m) array, got shape {c.shape}")
        self.centroids = c
        self._c2 = (c * c).sum(1)

    @property
    def size(self) -> int:
        """d, the number of states (the descriptor's dimension)."""
        return int(self.centroids.shape[0])

    @property
    def width(self) -> int:
        """m, the length of one sensori-motor vector."""
        return int(self.centroids.shape[1])

    def assign(self, vectors: np.ndarray) -> np.ndarray:
        """Index of the nearest state for each row of ``vectors (N, m)`` -> ``(N,)``."""
        v = np.asarray(vectors, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != self.width:
            raise ValueError(f"vectors must have shape (N, {self.width}), got {v.shape}")
        d2 = self._c2[None, :] - 2.0 * v @ self.centroids.T
        return d2.argmin(axis=1)

    def histogram(self, sensors: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Descriptor ``(d,)`` of a rollout from its logs ``sensors (T, n, k)``, ``actions (T, n, 2)``:
        the fraction of (step, robot) samples in each state, pooled over robots."""
        s = np.asarray(sensors, dtype=np.float64)
        a = np.asarray(actions, dtype=np.float64)
        if s.ndim != 3 or a.shape != s.shape[:2] + (2,):
            raise ValueError(
                f"sensors (T, n, k) and actions (T, n, 2) expected, got {s.shape} and {a.shape}"
            )
        if s.shape[0] == 0 or s.shape[1] == 0:
            raise ValueError(
                f"a descriptor needs at least one step of one robot, got sensors of shape {s.shape}"
            )
        v = np.concatenate([s, a], axis=2).reshape(-1, s.shape[2] + 2)
        counts = np.bincount(self.assign(v), minlength=self.size).astype(np.float64)
        return counts / counts.sum()

    @classmethod
    def fit(cls, vectors: np.ndarray, d: int, seed: int = 0) -> Codebook:
        """k-means (k-means++ start) on ``vectors (N, m)``; deterministic given ``seed``."""
        v = np.asarray(vectors, dtype=np.float64)
        if len(v) < d:
            raise ValueError(f"need at least d={d} vectors to fit a codebook, got {len(v)}")
        rng = np.random.default_rng(seed)
        centroids, _ = kmeans2(v, d, minit="++", seed=rng, iter=30)
        return cls(centroids)

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}.npz")
        np.savez(tmp, centroids=self.centroids)
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path) -> Codebook:
        with np.load(path) as data:
            return cls(data["centroids"])


def _fit_vectors(scenario: Scenario, seed: int, rollouts: int, max_vectors: int) -> np.ndarray:
    # imported here: rollout imports this module
    from swarm.controllers import Controller
    from swarm.env import observation_size
    from swarm.rollout import Rollouts

    rng = np.random.default_rng(seed)
    controller = Controller(observation_size(scenario), hidden=8)
    thetas = np.stack([controller.init(rng, scale=2.0) for _ in range(rollouts)])
    runner = Rollouts(scenario, controller, codebook=None)
    demos = runner.run(thetas, seed=seed)
    parts = []
    for d in demos:
        assert d.sensors is not None and d.actions is not None  # Rollouts records logs by default
        parts.append(
            np.concatenate([d.sensors, d.actions], axis=2).reshape(-1, d.sensors.shape[2] + 2)
        )
    v = np.concatenate(parts)
    if len(v) > max_vectors:
        v = v[rng.choice(len(v), size=max_vectors, replace=False)]
    return v


_SIMULATOR_VERSION = "sim2"
"""Part of a cached codebook's key: changed whenever the simulator's readings change (sim2: an IR
ray whose origin is beyond a wall the robot sank into reads 1, no longer 0), so that a codebook
fitted on other readings is not reused."""


def codebook_for(
    scenario: Scenario,
    seed: int = 0,
    rollouts: int = 24,
    max_vectors: int = 20_000,
    cache: bool = True,
) -> Codebook:
    """The scenario's codebook of ``scenario.codebook_size`` states, fitted on random-controller
    rollouts and cached on disk under a key naming the exact configuration, the seed and the
    simulator's version (`_SIMULATOR_VERSION`)."""
    key = f"{_SIMULATOR_VERSION}|{scenario.key}|{seed}|{rollouts}|{max_vectors}"
    digest = hashlib.sha1(key.encode()).hexdigest()[:16]
    path = cache_dir() / "codebooks" / f"{scenario.name}-{digest}.npz"
    if cache and path.exists():
        return Codebook.load(path)
    # a swarm's robots share one controller: fit on a small version to keep it cheap
    probe = (
        scenario.replace(n_robots=min(scenario.n_robots, 8))
        if scenario.name == "swarm"
        else scenario
    )
    book = Codebook.fit(
        _fit_vectors(probe, seed, rollouts, max_vectors), scenario.codebook_size, seed
    )
    if cache:
        book.save(path)
    return book


def occupancy_histogram(
    tracks: np.ndarray, bounds: tuple[float, float, float, float], bins: tuple[int, int] = (8, 8)
) -> np.ndarray:
    """Fraction of (robot, step) samples in each cell of a ``bins`` grid over ``bounds``, flattened
    to ``(bins[0] * bins[1],)`` (row-major in y, then x); sums to 1."""
    t = np.asarray(tracks, dtype=np.float64)
    if t.ndim != 3 or t.shape[2] < 2:
        raise ValueError(f"tracks must have shape (n_robots, steps, 3), got {t.shape}")
    x0, y0, x1, y1 = bounds
    xy = t[:, :, :2].reshape(-1, 2)
    h, _, _ = np.histogram2d(
        xy[:, 1], xy[:, 0], bins=(bins[1], bins[0]), range=[[y0, y1], [x0, x1]]
    )
    return (h / max(h.sum(), 1.0)).ravel()


MAX_OCCUPANCY_SMOOTH = 100.0
"""The largest blur [cells] `smooth_occupancy` takes: far beyond any grid here (8 x 6 by default),
where the blurred histogram is flat; scipy's kernel has 6 sigma + 1 taps, so an unbounded sigma
could exhaust memory or overflow."""


def check_blur(name: str, sigma: object) -> float:
    """``sigma`` as a float, if it is an occupancy blur [cells] in ``[0, MAX_OCCUPANCY_SMOOTH]``
    (a Python or numpy number, not a bool); else a ValueError naming ``name``."""
    if not (
        isinstance(sigma, int | float | np.integer | np.floating)
        and not isinstance(sigma, bool)
        and 0 <= sigma <= MAX_OCCUPANCY_SMOOTH
    ):
        raise ValueError(
            f"{name} must be a number of cells in [0, {MAX_OCCUPANCY_SMOOTH:g}], got {sigma!r}"
        )
    return float(sigma)


def smooth_occupancy(h: np.ndarray, bins: tuple[int, int], sigma: float) -> np.ndarray:
    """An occupancy histogram blurred by a Gaussian kernel of ``sigma`` cells, renormalized.

    A linear utility on the blurred histogram, ``<w, G h> = <G w, h>``, has weights that vary
    smoothly over the floor: a cell next to cells a teacher preferred gets part of their value,
    so the model ranks a policy that goes one cell further than any shown before above one
    that does not (a Euclidean prior: it knows nothing of walls). Mass blurred past the grid's
    edge is dropped before renormalizing.

    Args:
        h: ``(bins[0] * bins[1],)`` histogram as `occupancy_histogram` returns it (row-major in
            y, then x), sums to 1.
        bins: its grid ``(x cells, y cells)``.
        sigma: kernel standard deviation [cells], >= 0 (0: ``h`` unchanged); truncated at 3
            sigma.

    Returns:
        ``(bins[0] * bins[1],)``, sums to 1.
    """
    from scipy.ndimage import gaussian_filter

    nx, ny = int(bins[0]), int(bins[1])
    a = np.asarray(h, dtype=np.float64)
    if a.shape != (nx * ny,):
        raise ValueError(f"h must have shape {(nx * ny,)} for bins {bins}, got {a.shape}")
    sigma = check_blur("sigma", sigma)
    if sigma == 0:
        return a.copy()
    g = gaussian_filter(a.reshape(ny, nx), sigma=float(sigma), mode="constant", truncate=3.0)
    total = g.sum()
    return (g / total).ravel() if total > 0 else a.copy()
