"""Controllers: small neural networks mapping a robot's sensors to its two wheel speeds.

A ``Controller`` is the architecture; its weights are one flat vector ``theta`` of dimension
``D = (k + 1) h + (h + 1) 2`` (k inputs, h hidden tanh units, 2 tanh outputs). It is evaluated for
all robots at once: one matmul for a shared theta, one batched matmul when every robot has its own.

With ``sigma > 0`` the controller is stochastic: wheel commands are Gaussian around the network's
output with standard deviation ``sigma`` (before the simulator clips them to [-1, 1]), and
``log_prob`` gives the density of the commands actually drawn, which off-policy estimators need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarm.checks import check_count, check_number

__all__ = ["Controller"]


@dataclass(frozen=True)
class Controller:
    """An MLP policy architecture.

    Attributes:
        n_inputs: k, the observation size.
        hidden: h, hidden tanh units (0 makes it linear: inputs -> tanh outputs).
        sigma: standard deviation of the Gaussian wheel noise (0: deterministic).
    """

    n_inputs: int
    hidden: int = 8
    sigma: float = 0.0

    def __post_init__(self) -> None:
        # numpy numbers are numbers here; bool is not
        for name, low in (("n_inputs", 1), ("hidden", 0)):
            object.__setattr__(self, name, check_count(name, getattr(self, name), low))
        object.__setattr__(self, "sigma", check_number("sigma", self.sigma, strict=False))

    @property
    def dim(self) -> int:
        """D, the number of weights."""
        k, h = self.n_inputs, self.hidden
        return (k + 1) * h + (h + 1) * 2 if h else (k + 1) * 2

    def init(self, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
        """Random weights ``(D,)``: Gaussian, fan-in scaled."""
        k, h = self.n_inputs, self.hidden
        if not h:
            return rng.normal(0, scale / math.sqrt(k + 1), size=self.dim)
        w1 = rng.normal(0, scale / math.sqrt(k + 1), size=(k + 1) * h)
        w2 = rng.normal(0, scale / math.sqrt(h + 1), size=(h + 1) * 2)
        return np.concatenate([w1, w2])

    def _check_theta(self, theta: np.ndarray, n: int) -> np.ndarray:
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape == (self.dim,):
            return theta
        if theta.shape == (n, self.dim):
            return theta
        raise ValueError(
            f"theta must have shape {(self.dim,)} or {(n, self.dim)}, got {theta.shape}"
        )

    def mean(self, obs: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Deterministic wheel speeds ``(n, 2)`` in (-1, 1) for observations ``(n, k)``.

        ``theta`` is ``(D,)`` (shared by every robot) or ``(n, D)`` (one per robot).
        """
        obs = np.asarray(obs, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] != self.n_inputs:
            raise ValueError(f"obs must have shape (n, {self.n_inputs}), got {obs.shape}")
        n = obs.shape[0]
        theta = self._check_theta(theta, n)
        k, h = self.n_inputs, self.hidden
        if theta.ndim == 1:
            if not h:
                w = theta.reshape(k + 1, 2)
                return np.tanh(obs @ w[:k] + w[k])
            w1 = theta[: (k + 1) * h].reshape(k + 1, h)
            w2 = theta[(k + 1) * h :].reshape(h + 1, 2)
            z = np.tanh(obs @ w1[:k] + w1[k])
            return np.tanh(z @ w2[:h] + w2[h])
        # one parameter vector per robot: the same layers with a leading robot axis
        if not h:
            ws = theta.reshape(n, k + 1, 2)
            return np.tanh(np.einsum("nk,nko->no", obs, ws[:, :k]) + ws[:, k])
        w1s = theta[:, : (k + 1) * h].reshape(n, k + 1, h)
        w2s = theta[:, (k + 1) * h :].reshape(n, h + 1, 2)
        z = np.tanh(np.einsum("nk,nkh->nh", obs, w1s[:, :k]) + w1s[:, k])
        return np.tanh(np.einsum("nh,nho->no", z, w2s[:, :h]) + w2s[:, h])

    def act(
        self, obs: np.ndarray, theta: np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Wheel commands ``(n, 2)``: the mean plus Gaussian noise when ``sigma > 0`` (then ``rng``
        is required)."""
        mu = self.mean(obs, theta)
        if self.sigma == 0:
            return mu
        if rng is None:
            raise ValueError("a stochastic controller (sigma > 0) needs an rng to act")
        return mu + self.sigma * rng.standard_normal(mu.shape)

    def log_prob(self, obs: np.ndarray, actions: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Log-density ``(n,)`` of wheel commands ``actions (n, 2)`` (as drawn, before clipping)."""
        if self.sigma == 0:
            raise ValueError("log_prob needs a stochastic controller (sigma > 0)")
        mu = self.mean(obs, theta)
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != mu.shape:
            raise ValueError(f"actions must have shape {mu.shape}, got {actions.shape}")
        z = (actions - mu) / self.sigma
        return -0.5 * (z * z).sum(-1) - 2 * math.log(self.sigma) - math.log(2 * math.pi)
