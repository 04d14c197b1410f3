"""Plots for papers from run directories' ``metrics.csv``: learning curves, teacher error rates,
competence estimates.

``metrics.csv`` is in long format, one row per (seed, learner, teacher, robot, query):

===========================  =================================================================
column                       meaning
===========================  =================================================================
``scenario``                 scenario name
``learner``                  learner name (``april``, ``ibps``, ...)
``teacher``                  the teacher who answered that query, e.g. ``novice`` (in a
                             ``swarm learn`` run always the run's one teacher; in a
                             ``swarm run`` swarm, whichever of its teachers answered)
``seed``                     integer seed of the run
``robot``                    robot id (e.g. ``robot_0``)
``query``                    query counter (integer)
``true_utility``             hidden utility of the robot's current best after that query
``estimated_utility``        the robot's own estimate of it (empty or ``nan``: none)
``goal_met``                 1 if the current best meets the scenario's goal, else 0
``teacher_error_rate``       measured fraction of wrong answers of the teacher so far (or nan)
``deployed_true_utility``    optional: hidden utility of the controller the robot has
                             deployed after that query, with a safe deployment
                             (``swarm.safety.deploy``; ``--safe-deploy``)
``competence:<id>``          optional, any number of them: the robot's estimate of teacher
                             ``<id>``'s competence (e.g. estimated delta or P(correct))
===========================  =================================================================

A run's *teachers* are the teachers of all its rows joined by ``+`` (``t0-expert+t2-novice``):
learning curves and competence estimates are grouped by (scenario, learner, teachers), since in a
swarm every robot is taught by several teachers; the teacher error rate by the answering teacher.

Statistics: for each group and query, values are first averaged over the
robots of a seed, then summarized over seeds by the median and the 25% and 75% quartiles
(``numpy.percentile``, linear interpolation); NaN cells are left out. Figures are drawn on
matplotlib's ``Figure`` with the Agg canvas (no display, no pyplot state), 6.4 x 4.0 inches at 100
dpi per scenario panel.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "OPTIONAL_COLUMNS",
    "REQUIRED_COLUMNS",
    "Curve",
    "curves",
    "plot_runs",
    "read_metrics_csv",
    "read_runs",
    "write_metrics_csv",
]

#: Columns every ``metrics.csv`` has, in this order.
REQUIRED_COLUMNS = (
    "scenario",
    "learner",
    "teacher",
    "seed",
    "robot",
    "query",
    "true_utility",
    "estimated_utility",
    "goal_met",
    "teacher_error_rate",
)
#: Columns a ``metrics.csv`` may have after the required ones, in this order (floats).
OPTIONAL_COLUMNS = ("deployed_true_utility",)
COMPETENCE_PREFIX = "competence:"
_FLOAT_COLUMNS = ("true_utility", "estimated_utility", "teacher_error_rate")
_INT_COLUMNS = ("seed", "query")
_PANEL = (6.4, 4.0)
_DPI = 100


def _float(text: object, column: str, where: str) -> float:
    if text is None or (isinstance(text, str) and text.strip() == ""):
        return math.nan
    try:
        return float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{where}: column {column!r} must be a number, got {text!r}") from None


def _int(text: object, column: str, where: str) -> int:
    try:
        v = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{where}: column {column!r} must be an integer, got {text!r}") from None
    if not v.is_integer():
        raise ValueError(f"{where}: column {column!r} must be an integer, got {text!r}")
    return int(v)


def _bool(text: object, column: str, where: str) -> bool:
    if isinstance(text, bool):
        return text
    t = str(text).strip().lower()
    if t in ("1", "1.0", "true"):
        return True
    if t in ("0", "0.0", "false"):
        return False
    raise ValueError(f"{where}: column {column!r} must be 0/1 or true/false, got {text!r}")


def _normalize(row: Mapping[str, object], where: str) -> dict:
    out: dict = {}
    for c in ("scenario", "learner", "teacher", "robot"):
        v = row[c]
        if v is None or str(v) == "":
            raise ValueError(f"{where}: column {c!r} must not be empty")
        out[c] = str(v)
    for c in _INT_COLUMNS:
        out[c] = _int(row[c], c, where)
    for c in _FLOAT_COLUMNS:
        out[c] = _float(row[c], c, where)
    out["goal_met"] = _bool(row["goal_met"], "goal_met", where)
    for c, v in row.items():
        if c.startswith(COMPETENCE_PREFIX) or c in OPTIONAL_COLUMNS:
            out[c] = _float(v, c, where)
    return out


def _check_columns(columns: Iterable[str], where: str) -> list[str]:
    cols = list(columns)
    missing = [c for c in REQUIRED_COLUMNS if c not in cols]
    if missing:
        raise ValueError(f"{where}: missing column(s) {missing}; expected {list(REQUIRED_COLUMNS)}")
    unknown = [
        c
        for c in cols
        if c not in REQUIRED_COLUMNS
        and c not in OPTIONAL_COLUMNS
        and not c.startswith(COMPETENCE_PREFIX)
    ]
    if unknown:
        raise ValueError(
            f"{where}: unknown column(s) {unknown}; extra columns must be one of "
            f"{list(OPTIONAL_COLUMNS)} or named '{COMPETENCE_PREFIX}<teacher_id>'"
        )
    bad = [c for c in cols if c == COMPETENCE_PREFIX]
    if bad:
        raise ValueError(
            f"{where}: column {COMPETENCE_PREFIX!r} needs a teacher id after the colon"
        )
    return cols


def write_metrics_csv(rows: Sequence[Mapping[str, object]], path: str | Path) -> Path:
    """Write ``rows`` (dicts with the columns of the module docstring) as ``metrics.csv``.

    Columns are the required ones in order, then the optional ones any row has (in
    `OPTIONAL_COLUMNS` order), then the ``competence:<id>`` columns of any row, sorted; a row
    without one of them leaves the cell empty. NaN is written as an empty cell,
    ``goal_met`` as 0/1, floats with ``repr`` (they read back exactly).

    Raises:
        ValueError: on a row missing a required column, an unknown column, or a bad value.
    """
    extra: set[str] = set()
    optional: set[str] = set()
    clean = []
    for i, row in enumerate(rows):
        where = f"row {i}"
        _check_columns(list(row), where)
        extra.update(c for c in row if c.startswith(COMPETENCE_PREFIX))
        optional.update(c for c in row if c in OPTIONAL_COLUMNS)
        clean.append(_normalize(row, where))
    header = list(REQUIRED_COLUMNS) + [c for c in OPTIONAL_COLUMNS if c in optional] + sorted(extra)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)

    def cell(v: object) -> str:
        if isinstance(v, bool):
            return "1" if v else "0"
        if isinstance(v, float):
            return "" if math.isnan(v) else repr(v)
        return str(v)

    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in clean:
            w.writerow([cell(r.get(c, math.nan)) for c in header])
    return out


def read_metrics_csv(path: str | Path) -> list[dict]:
    """Read and validate a ``metrics.csv``; one dict per row with typed values (NaN for empty
    or ``nan`` cells, ``goal_met`` as bool).

    Raises:
        ValueError: naming the missing or unknown columns, or the row and column of a bad value.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"no metrics file at {p}")
    # utf-8-sig: a file saved by a spreadsheet may begin with a byte-order mark, which would
    # otherwise become part of the first column's name
    with open(p, newline="", encoding="utf-8-sig") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None:
            raise ValueError(f"{p}: empty file, expected a header with {list(REQUIRED_COLUMNS)}")
        _check_columns(reader.fieldnames, str(p))
        rows = []
        for i, row in enumerate(reader):
            if None in row:
                raise ValueError(f"{p} line {i + 2}: more cells than columns")
            if None in row.values():  # DictReader's filler for the cells a short row lacks
                raise ValueError(
                    f"{p} line {i + 2}: fewer cells than columns, expected "
                    f"{len(reader.fieldnames)}, got {sum(v is not None for v in row.values())}"
                )
            rows.append(_normalize(row, f"{p} line {i + 2}"))
    return rows


@dataclass(frozen=True)
class Curve:
    """One summarized series: quartiles over seeds at each query.

    Attributes:
        query: ``(Q,)`` query counters, increasing.
        q25, median, q75: ``(Q,)`` the 25%, 50% and 75% percentiles over seeds (NaN where no seed
            has a value).
        n_seeds: ``(Q,)`` seeds with a value at each query.
    """

    query: np.ndarray
    q25: np.ndarray
    median: np.ndarray
    q75: np.ndarray
    n_seeds: np.ndarray


def curves(
    rows: Sequence[Mapping[str, object]],
    column: str,
    by: Sequence[str] = ("scenario", "learner", "teacher"),
) -> dict[tuple, Curve]:
    """Quartiles over seeds of ``column`` at each query, per group of ``by`` columns.

    Within a seed, the robots' values are averaged first (NaN left out); then the 25/50/75%
    percentiles over seeds are taken with ``np.percentile`` (linear interpolation).

    Returns:
        ``{group values: Curve}`` in sorted group order.
    """
    per: dict[tuple, dict[int, dict[int, list[float]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(list))
    )
    for i, r in enumerate(rows):
        if column not in r:
            continue
        key = tuple(r[b] for b in by)
        where = f"row {i}"
        query, seed = _int(r["query"], "query", where), _int(r["seed"], "seed", where)
        per[key][query][seed].append(_float(r[column], column, where))
    out = {}
    for key in sorted(per):
        qs = sorted(per[key])
        q25, med, q75, ns = [], [], [], []
        for q in qs:
            seed_means = []
            for vals in per[key][q].values():
                v = np.asarray(vals, dtype=np.float64)
                v = v[~np.isnan(v)]
                if v.size:
                    seed_means.append(v.mean())
            if seed_means:
                a, b, c = np.percentile(seed_means, [25, 50, 75])
            else:
                a = b = c = math.nan
            q25.append(a)
            med.append(b)
            q75.append(c)
            ns.append(len(seed_means))
        out[key] = Curve(
            np.asarray(qs), np.asarray(q25), np.asarray(med), np.asarray(q75), np.asarray(ns)
        )
    return out


def _figure(n_panels: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(_PANEL[0] * n_panels, _PANEL[1]), dpi=_DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, n_panels, squeeze=False)[0]
    return fig, axes


def _band(ax, c: Curve, label: str, color) -> None:
    ok = ~np.isnan(c.median)
    ax.plot(c.query[ok], c.median[ok], label=label, color=color, lw=1.6)
    ax.fill_between(c.query[ok], c.q25[ok], c.q75[ok], color=color, alpha=0.2, lw=0)


def _plot(
    path: Path,
    groups: dict[tuple, Curve],
    ylabel: str,
    title: str,
    label_of,
) -> Path:
    from matplotlib.ticker import MaxNLocator

    scen = sorted({k[0] for k in groups}) or ["(no data)"]
    fig, axes = _figure(len(scen))
    palette = [f"C{i}" for i in range(10)]
    for ax, s in zip(axes, scen, strict=True):
        keys = [k for k in groups if k[0] == s]
        for i, k in enumerate(keys):
            _band(ax, groups[k], label_of(k), palette[i % len(palette)])
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("queries")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{title}: {s}", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    return path


def _deployed_pairs(rows: Sequence[Mapping[str, object]]) -> dict[tuple, Curve]:
    """``{(*group, "best" | "deployed"): Curve}`` for the groups (`_BY_RUN`) with a deployed
    controller's utility; the best's curve is over the same rows (runs without a deployment
    pooled in the group are left out of both)."""
    deploying = [
        r
        for r in rows
        if not math.isnan(
            _float(r.get("deployed_true_utility"), "deployed_true_utility", "a metrics row")
        )
    ]
    best = curves(deploying, "true_utility", by=_BY_RUN)
    pairs: dict[tuple, Curve] = {}
    for k, c in curves(deploying, "deployed_true_utility", by=_BY_RUN).items():
        pairs[(*k, "best")] = best[k]
        pairs[(*k, "deployed")] = c
    return pairs


def read_runs(run_dirs: Sequence[str | Path]) -> list[dict]:
    """The ``metrics.csv`` rows of several run directories, each with a ``teachers`` key: the
    teachers of all that run's rows, sorted and joined by ``+``.

    Raises:
        ValueError: no directory, one without ``metrics.csv``, a malformed one, or no rows.
    """
    if not run_dirs:
        raise ValueError("plot_runs needs at least one run directory, got none")
    rows: list[dict] = []
    for d in run_dirs:
        p = Path(d)
        csv_path = p if p.suffix == ".csv" else p / "metrics.csv"
        if not csv_path.is_file():
            raise ValueError(f"no metrics.csv in {p}: expected a run directory of swarm learn/run")
        run_rows = read_metrics_csv(csv_path)
        teachers = "+".join(sorted({str(r["teacher"]) for r in run_rows}))
        for r in run_rows:
            r["teachers"] = teachers
        rows.extend(run_rows)
    if not rows:
        raise ValueError(f"no rows in the metrics of {[str(d) for d in run_dirs]}")
    return rows


#: groups of the learning-curve and competence plots: a run's teacher set, not the answering one
_BY_RUN = ("scenario", "learner", "teachers")


def plot_runs(run_dirs: Sequence[str | Path], out: str | Path) -> list[Path]:
    """Read ``metrics.csv`` of every run directory and write the paper figures under ``out``.

    Writes ``learning_curve.png`` (median hidden utility of the current best vs query, 25-75%
    band over seeds, one line per learner x the run's teachers), ``teacher_error_rate.png`` (the
    measured error rate of each answering teacher vs query), when some run has a
    ``deployed_true_utility`` column (a safe deployment), ``deployed.png`` (the best's and the
    deployed controller's hidden utility, two lines per learner x the run's teachers), and, when
    some run has ``competence:<id>`` columns, ``competence.png`` (each robot's competence
    estimate of each teacher, one line per learner x the run's teachers x estimated teacher).
    One panel per scenario. Runs with the same scenario, learner and teachers are pooled as seeds.

    Args:
        run_dirs: run directories, each holding ``metrics.csv`` (a path to a ``.csv`` file is
            taken as it is).
        out: output directory (created).

    Returns:
        The PNG paths written, in the order above.

    Raises:
        ValueError: when a run has no ``metrics.csv``, on a malformed one, or with no rows.
    """
    rows = read_runs(run_dirs)
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    written = [
        _plot(
            outdir / "learning_curve.png",
            curves(rows, "true_utility", by=_BY_RUN),
            "hidden utility of current best",
            "learning curve",
            lambda k: f"{k[1]} / {k[2]}",
        ),
        _plot(
            outdir / "teacher_error_rate.png",
            curves(rows, "teacher_error_rate"),
            "teacher error rate",
            "teacher error rate",
            lambda k: f"{k[1]} / {k[2]}",
        ),
    ]
    pairs = _deployed_pairs(rows)
    if pairs:
        written.append(
            _plot(
                outdir / "deployed.png",
                pairs,
                "hidden utility",
                "best and deployed (safe switches)",
                lambda k: f"{k[1]} / {k[2]}: {k[3]}",
            )
        )
    comp_cols = sorted({c for r in rows for c in r if c.startswith(COMPETENCE_PREFIX)})
    if comp_cols:
        groups: dict[tuple, Curve] = {}
        for col in comp_cols:
            tid = col[len(COMPETENCE_PREFIX) :]
            for k, c in curves(rows, col, by=_BY_RUN).items():
                if not np.all(np.isnan(c.median)):
                    groups[(*k, tid)] = c
        written.append(
            _plot(
                outdir / "competence.png",
                groups,
                "competence estimate",
                "competence estimates",
                lambda k: f"{k[1]} / {k[2]}: {k[3]}",
            )
        )
    return written
