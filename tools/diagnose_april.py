"""Where does APRIL lose queries: the preference model or the search? Two diagnostics.

Both use the hidden utility, which no learner ever sees; they say what limits a learner, they
are not learners.

``ceiling``: can *any* linear utility ``<w, phi>`` on a descriptor rank the candidates a
self-training step compares? Around each of ``bases`` random controllers per start seed, draw
``group`` perturbations with the self-training step ``sigma`` (one local candidate set) and roll
them out; fit ``w`` by ridge regression of the centred hidden utility on the centred descriptors
of half of the sets (far more information than any number of answers gives); report the median
Spearman rank correlation between ``<w, phi>`` and the hidden utility within each held-out set.

``run``: APRIL (or PPL) against a teacher, instrumented. For every self-training generation it
records the rank correlation, among that generation's candidates, of the acquisition (AEUS, or
``<w, phi>`` for PPL) and of the model's utility ``<w, phi>`` with the hidden utility, and the
share of candidates truly better than the current best. The ``oracle-acquisition`` arm runs the
same CMA-ES self-training ranked by the hidden utility itself: the queries the search needs when
the ranking is perfect, an upper bound on what a better preference model can buy.

    python tools/diagnose_april.py ceiling --scenario maze --descriptors sensorimotor occupancy
    python tools/diagnose_april.py run --scenario maze --arms april oracle-acquisition --seeds 12 13

One JSON object per result line, then a table.
"""

from __future__ import annotations

import argparse
import inspect
import json
import numbers
import os
from collections.abc import Sequence
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

import scenarios  # noqa: E402
from swarm.cli_args import (  # noqa: E402
    json_object,
    nonnegative_float,
    nonnegative_int,
    positive_float,
    positive_int,
)
from swarm.cli_args import seed as seed_type  # noqa: E402
from swarm.learners.april import APRIL  # noqa: E402
from swarm.learners.harness import learn  # noqa: E402
from swarm.learners.problem import (  # noqa: E402
    CODEBOOK_DESCRIPTORS,
    DESCRIPTORS,
    Candidate,
    PolicySearchProblem,
)

__all__ = [
    "ARMS",
    "InstrumentedAPRIL",
    "ceiling",
    "ceilings",
    "diagnose_run",
    "main",
    "rank_correlation",
]

#: arms of ``run``: APRIL, PPL, and self-training ranked by the hidden utility
ARMS = ("april", "ppl", "oracle-acquisition")


#: the keys ``--params`` may set: APRIL's hyperparameters
HYPERPARAMETERS = tuple(n for n in inspect.signature(APRIL.__init__).parameters if n != "self")


def _pair(bins: Sequence[int]) -> tuple[int, int]:
    """``occupancy_bins`` as the tuple the descriptors take (a list from JSON is taken too)."""
    nx, ny = bins
    return nx, ny


def rank_correlation(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's rho of two (k,) arrays; nan when either is constant (nothing to rank)."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"need two (k,) arrays of one shape, got {x.shape} and {y.shape}")
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(spearmanr(x, y).statistic)


def ceiling(
    scenario: str,
    descriptor: str,
    codebook_size: int | None = None,
    occupancy_bins: tuple[int, int] = (8, 6),
    seeds: tuple[int, ...] = (12, 13, 15, 18),
    bases: int = 6,
    group: int = 48,
    sigma: float = 0.1,
    ridge: float = 1e-3,
    rng_seed: int = 5,
    scenario_overrides: dict | None = None,
) -> dict:
    """The ranking ceiling of a linear utility on ``descriptor`` (module docstring): the one row
    of `ceilings` for one ridge penalty."""
    return ceilings(
        scenario,
        descriptor,
        codebook_size,
        occupancy_bins,
        seeds,
        bases,
        group,
        sigma,
        (ridge,),
        rng_seed,
        scenario_overrides,
    )[0]


def ceilings(
    scenario: str,
    descriptor: str,
    codebook_size: int | None = None,
    occupancy_bins: tuple[int, int] = (8, 6),
    seeds: tuple[int, ...] = (12, 13, 15, 18),
    bases: int = 6,
    group: int = 48,
    sigma: float = 0.1,
    ridges: tuple[float, ...] = (1e-3,),
    rng_seed: int = 5,
    scenario_overrides: dict | None = None,
) -> list[dict]:
    """The ranking ceiling of a linear utility on ``descriptor`` for each ridge penalty, all
    fitted on one simulation of the candidate sets (module docstring).

    Args:
        scenario: scenario name.
        descriptor: one of ``DESCRIPTORS``.
        codebook_size: override of the scenario's number of sensori-motor states.
        occupancy_bins: grid of the occupancy histogram.
        seeds: start-pose seeds (one policy-search problem each).
        bases: random base controllers per seed.
        group: perturbations per base (one local candidate set), >= 3.
        sigma: perturbation step in weight space.
        ridges: ridge penalties of the fit, each a finite number > 0 (one row each).
        rng_seed: seeds the controllers and perturbations.
        scenario_overrides: scenario fields, e.g. ``{"camera": True, "landmarks": "gaps"}``.

    Returns:
        One dict per ridge, in order: ``descriptor``, ``d``, ``groups``, ``rho_held_out`` and
        ``rho_train`` (medians over the sets whose utilities differ), ``share_tied`` (sets whose
        utilities are all equal), ``controller_dim`` (D: the camera's inputs, for one, make it
        larger), ``ridge``.
    """
    if descriptor not in DESCRIPTORS:
        raise ValueError(f"descriptor must be one of {DESCRIPTORS}, got {descriptor!r}")
    if group < 3 or bases < 2:
        raise ValueError(f"need group >= 3 and bases >= 2, got group={group}, bases={bases}")
    for ridge in ridges:
        if isinstance(ridge, bool) or not (
            isinstance(ridge, numbers.Real) and np.isfinite(ridge) and ridge > 0
        ):
            raise ValueError(f"ridge must be a finite number > 0, got {ridge!r}")
    overrides = dict(scenario_overrides or {})
    if codebook_size is not None:
        overrides["codebook_size"] = codebook_size
    sc = scenarios.get(scenario, **overrides)
    rng = np.random.default_rng(rng_seed)
    sets: list[tuple[np.ndarray, np.ndarray]] = []
    for seed in seeds:
        pr = PolicySearchProblem(
            sc, seed=seed, descriptor=descriptor, occupancy_bins=_pair(occupancy_bins)
        )
        for base in pr.random_thetas(rng, bases):
            cands = pr.evaluate(base + sigma * rng.standard_normal((group, pr.dim)))
            sets.append(
                (np.stack([c.phi for c in cands]), np.array([sc.utility(c.demo) for c in cands]))
            )
    train, test = sets[::2], sets[1::2]
    X = np.vstack([phi - phi.mean(0) for phi, _ in train])
    y = np.concatenate([j - j.mean() for _, j in train])
    gram, xty = X.T @ X, X.T @ y

    def med(part: list[tuple[np.ndarray, np.ndarray]], w: np.ndarray) -> float:
        r = [rank_correlation(phi @ w, j) for phi, j in part]
        r = [v for v in r if np.isfinite(v)]
        return round(float(np.median(r)), 3) if r else float("nan")

    rows = []
    for ridge in ridges:
        w = np.linalg.solve(gram + ridge * np.eye(X.shape[1]), xty)
        rows.append(
            {
                "scenario": sc.name,
                "descriptor": descriptor,
                "d": int(X.shape[1]),
                "codebook_size": int(sc.codebook_size),
                "occupancy_bins": list(occupancy_bins),
                "groups": len(sets),
                "rho_held_out": med(test, w),
                "rho_train": med(train, w),
                "share_tied": round(float(np.mean([np.ptp(j) == 0 for _, j in sets])), 3),
                "scenario_overrides": dict(scenario_overrides or {}),
                "controller_dim": int(pr.dim),
                "ridge": float(ridge),
            }
        )
    return rows


class _Recorder:
    """A policy-search problem that remembers the candidates of its last ``evaluate``."""

    def __init__(self, problem: PolicySearchProblem) -> None:
        self._problem = problem
        self.last: list[Candidate] = []

    def evaluate(self, thetas: np.ndarray) -> list[Candidate]:
        self.last = self._problem.evaluate(thetas)
        return self.last


class InstrumentedAPRIL(APRIL):
    """APRIL (or PPL, ``active=False``) that records, per self-training generation, how its
    acquisition and its model rank the candidates against the hidden utility.

    Args:
        oracle_acquisition: rank the candidates by the hidden utility instead (the search's
            upper bound); the model is still fitted and measured.
        **params: APRIL's hyperparameters.

    Attributes (after a run):
        rho_acquisition_: per generation, Spearman's rho of the learner's acquisition (AEUS, or
            ``<w, phi>`` for PPL; measured in the oracle arm too, where it is not used).
        rho_model_: per generation, Spearman's rho of ``<w, phi>`` with the utility.
        share_better_: per generation, the share of candidates better than the current best.
        generation_query_: per generation, the number of answers received before it.
    """

    name = "april-diagnosed"

    def __init__(self, oracle_acquisition: bool = False, **params: Any) -> None:
        super().__init__(**params)
        self.oracle_acquisition = oracle_acquisition

    def _start(self) -> None:
        super()._start()
        self.rho_acquisition_: list[float] = []
        self.rho_model_: list[float] = []
        self.share_better_: list[float] = []
        self.generation_query_: list[int] = []

    def _challenger(self) -> Candidate:
        model = self._fit_model()
        sc = self.problem_.scenario
        rec = _Recorder(self.problem_)
        j_best = float(sc.utility(self._best().demo))

        def acquisition(phis: np.ndarray) -> np.ndarray:
            j = np.array([sc.utility(c.demo) for c in rec.last])
            score = self._score(model, phis)
            self.rho_acquisition_.append(rank_correlation(score, j))
            self.rho_model_.append(rank_correlation(model.expected_utility(phis), j))
            self.share_better_.append(float(np.mean(j > j_best)))
            self.generation_query_.append(self.n_queries_)
            return j if self.oracle_acquisition else score

        return self._self_train(rec, acquisition)


def _nanmedian(v: list[float]) -> float | None:
    v = [x for x in v if np.isfinite(x)]
    return round(float(np.median(v)), 3) if v else None


def diagnose_run(
    scenario: str,
    arm: str,
    seed: int,
    queries: int = 30,
    teacher: str = "oracle",
    descriptor: str = "sensorimotor",
    params: dict | None = None,
    scenario_overrides: dict | None = None,
    occupancy_bins: tuple[int, int] = (8, 6),
    occupancy_smooth: float = 0.0,
) -> dict:
    """One instrumented run (stops at the goal). Returns the queries to goal, the final hidden
    utility, the challengers' wins, and the medians of the per-generation measurements.
    ``scenario_overrides`` are scenario fields (e.g. ``{"horizon": 600}``)."""
    if arm not in ARMS:
        raise ValueError(f"unknown arm {arm!r}; expected one of {ARMS}")
    unknown = sorted(set(params or {}) - set(HYPERPARAMETERS))
    if unknown:
        raise ValueError(f"unknown APRIL hyperparameters {unknown}; valid: {list(HYPERPARAMETERS)}")
    lrn = InstrumentedAPRIL(
        oracle_acquisition=arm == "oracle-acquisition",
        **{"active": arm != "ppl", **(params or {})},
    )
    sc = scenarios.get(scenario, **(scenario_overrides or {}))
    r = learn(
        sc,
        lrn,
        teacher,
        queries,
        seed,
        stop_at_goal=True,
        descriptor=descriptor,
        occupancy_bins=_pair(occupancy_bins),
        occupancy_smooth=occupancy_smooth,
    )
    return {
        "scenario": r.scenario,
        "arm": arm,
        "descriptor": descriptor,
        "occupancy_smooth": occupancy_smooth,
        "params": params or {},
        "scenario_overrides": scenario_overrides or {},
        "teacher": teacher,
        "seed": seed,
        "queries": len(r.verdicts),
        "queries_to_goal": r.queries_to_goal,
        "final_utility": round(r.true_utility[-1], 4),
        "challenger_wins": r.verdicts.count("a"),
        "rho_acquisition": _nanmedian(lrn.rho_acquisition_),
        "rho_model": _nanmedian(lrn.rho_model_),
        "share_better": _nanmedian(lrn.share_better_),
    }


def _april_params(text: str) -> dict:
    """``--params``: a JSON object whose keys are APRIL hyperparameters."""
    v = json_object(text)
    unknown = sorted(set(v) - set(HYPERPARAMETERS))
    if unknown:
        raise argparse.ArgumentTypeError(
            f"unknown APRIL hyperparameters {unknown}; valid: {', '.join(HYPERPARAMETERS)}"
        )
    return v


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("ceiling", help="the best linear utility's local ranking, per descriptor")
    c.add_argument("--scenario", default="maze")
    c.add_argument("--descriptors", nargs="+", default=list(DESCRIPTORS), choices=DESCRIPTORS)
    c.add_argument(
        "--codebook-sizes",
        nargs="+",
        type=nonnegative_int,
        default=[0],
        help="sensori-motor codebook sizes (0: the scenario's default)",
    )
    c.add_argument("--occupancy-bins", nargs=2, type=positive_int, default=[8, 6])
    c.add_argument("--seeds", nargs="+", type=seed_type, default=[12, 13, 15, 18])
    c.add_argument("--bases", type=positive_int, default=6)
    c.add_argument("--group", type=positive_int, default=48)
    c.add_argument(
        "--ridges",
        nargs="+",
        type=positive_float,
        default=[1e-3],
        help="ridge penalties of the fit (one row per penalty)",
    )
    c.add_argument(
        "--scenario-overrides",
        type=json_object,
        default={},
        help='e.g. \'{"camera": true, "landmarks": "gaps"}\'',
    )
    r = sub.add_parser("run", help="instrumented APRIL / PPL / oracle-acquisition runs")
    r.add_argument("--scenario", default="maze")
    r.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS)
    r.add_argument("--seeds", nargs="+", type=seed_type, default=[12, 13, 14, 15, 16, 17, 18])
    r.add_argument("--queries", type=positive_int, default=30)
    r.add_argument("--teacher", default="oracle")
    r.add_argument("--descriptor", default="sensorimotor", choices=DESCRIPTORS)
    r.add_argument(
        "--params",
        type=_april_params,
        default={},
        help="APRIL hyperparameters as JSON, e.g. '{\"C\": 100}'",
    )
    r.add_argument(
        "--scenario-overrides", type=json_object, default={}, help="e.g. '{\"horizon\": 600}'"
    )
    r.add_argument("--occupancy-bins", nargs=2, type=positive_int, default=[8, 6])
    r.add_argument(
        "--occupancy-smooth",
        type=nonnegative_float,
        default=0.0,
        help="blur of the occupancy grid [cells]",
    )
    a = p.parse_args(argv)
    if a.cmd == "ceiling":
        rows = []
        for desc in a.descriptors:
            for size in a.codebook_sizes if desc in CODEBOOK_DESCRIPTORS else [0]:
                for row in ceilings(
                    a.scenario,
                    desc,
                    size or None,
                    tuple(a.occupancy_bins),
                    tuple(a.seeds),
                    a.bases,
                    a.group,
                    ridges=tuple(a.ridges),
                    scenario_overrides=a.scenario_overrides,
                ):
                    print(json.dumps(row), flush=True)
                    rows.append(row)
        print(
            "\n| descriptor | d | ridge | held-out rho | train rho |"
            "\n| --- | ---: | ---: | ---: | ---: |"
        )
        for row in rows:
            print(
                f"| {row['descriptor']} | {row['d']} | {row['ridge']:g} | {row['rho_held_out']} "
                f"| {row['rho_train']} |"
            )
        return 0
    rows = []
    for arm in a.arms:
        for seed in a.seeds:
            row = diagnose_run(
                a.scenario,
                arm,
                seed,
                a.queries,
                a.teacher,
                a.descriptor,
                a.params,
                a.scenario_overrides,
                tuple(a.occupancy_bins),
                a.occupancy_smooth,
            )
            print(json.dumps(row), flush=True)
            rows.append(row)
    print(
        "\n| arm | reached | queries to goal (median, censored at budget + 1) | wins | "
        "rho acquisition | rho model | share better |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: |"
    )
    for arm in a.arms:
        rs = [x for x in rows if x["arm"] == arm]
        q = [x["queries_to_goal"] or a.queries + 1 for x in rs]
        cols = [
            np.median([x[k] for x in rs if x[k] is not None] or [np.nan])
            for k in ("challenger_wins", "rho_acquisition", "rho_model", "share_better")
        ]
        print(
            f"| {arm} | {sum(x['queries_to_goal'] is not None for x in rs)}/{len(rs)} | "
            f"{np.median(q):g} | " + " | ".join(f"{v:.3g}" for v in cols) + " |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
