from __future__ import annotations

import numpy as np
import pytest

import scenarios
from swarm.learners.problem import PolicySearchProblem
from swarm.learners.selftrain import self_train


@pytest.fixture(scope="module")
def setup():
    problem = PolicySearchProblem(scenarios.get("maze", horizon=40), seed=0)
    (incumbent,) = problem.evaluate(problem.random_thetas(np.random.default_rng(0), 1))
    return problem, incumbent


def test_returns_the_best_scoring_candidate_seen(setup):
    problem, incumbent = setup
    seen: list[tuple[np.ndarray, np.ndarray]] = []
    target = np.full(problem.descriptor_dim, 1.0 / problem.descriptor_dim)

    def acq(phis):
        s = -np.abs(phis - target).sum(axis=1)
        seen.append((phis, s))
        return s

    best = self_train(
        problem, incumbent, acq, np.random.default_rng(1), sigma0=0.5, popsize=5, generations=3
    )
    assert len(seen) == 3 and all(len(p) == 5 for p, _ in seen)
    all_scores = np.concatenate([s for _, s in seen])
    assert -np.abs(best.phi - target).sum() == pytest.approx(all_scores.max())


def test_duplicates_of_the_best_are_passed_over(setup):
    problem, incumbent = setup
    seen = []

    def likes_the_incumbent(phis):
        seen.append(phis)
        return -np.abs(phis - incumbent.phi).sum(axis=1)

    best = self_train(
        problem,
        incumbent,
        likes_the_incumbent,
        np.random.default_rng(2),
        sigma0=0.3,
        popsize=6,
        generations=2,
        min_change=0.05,
    )
    phis = np.concatenate(seen)
    differs = np.abs(phis - incumbent.phi).sum(axis=1) >= 0.05
    assert differs.any()
    # the closest candidate that still differs, not an exact duplicate
    d = np.abs(best.phi - incumbent.phi).sum()
    assert d >= 0.05
    assert d == pytest.approx(np.abs(phis[differs] - incumbent.phi).sum(axis=1).min())


def test_when_no_candidate_differs_the_best_scoring_one_is_returned(setup):
    # min_change = 10 exceeds any L1 distance between two histograms (at most 2): nothing
    # differs, so "passed over unless none differs" leaves the best-scoring candidate of all
    # (it used to return the first candidate of a generation, every fitness being the floor)
    problem, incumbent = setup
    seen = []
    target = np.full(problem.descriptor_dim, 1.0 / problem.descriptor_dim)

    def acq(phis):
        s = -np.abs(phis - target).sum(axis=1)
        seen.append(s)
        return s

    best = self_train(
        problem,
        incumbent,
        acq,
        np.random.default_rng(1),
        sigma0=0.5,
        popsize=5,
        generations=3,
        min_change=10.0,
    )
    scores = np.concatenate(seen)
    assert scores.max() > scores[0]  # the first candidate is not the answer by luck
    assert -np.abs(best.phi - target).sum() == pytest.approx(scores.max())


def test_no_scorable_candidate_is_an_error(setup):
    problem, incumbent = setup
    with pytest.raises(RuntimeError, match="no scorable candidate"):
        self_train(
            problem,
            incumbent,
            lambda p: np.full(len(p), np.nan),
            np.random.default_rng(3),
            sigma0=0.3,
            popsize=4,
            generations=1,
        )
