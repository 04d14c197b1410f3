"""`tools/compare_info_gap.py`: a tiny run's records against what they must be, the pair counts
on hand-made records, and the bad arguments refused before any work."""

from __future__ import annotations

import json

import pytest

from tools import compare_info_gap as tool


def _rec(task: int, greedy: float, volume: float, se: float = 0.0, exact: bool = False):
    return tool.GapRecord(
        task, "scot", 1, "prior", True, greedy, volume, se, exact, *(0.5,) * 5, 1, 1
    )


def test_pair_agreement_counts_by_hand():
    # one demonstration set (task 0) with four candidates, and one of a single candidate
    recs = [
        _rec(0, 0.1, 0.2, se=0.01),
        _rec(0, 0.5, 0.6, se=0.01),  # vs 1st: both larger (same, both diffs >= 0.1: large)
        _rec(0, 0.55, 0.05, se=0.01),  # vs 1st: opposite, large; vs 2nd: opposite, not large
        _rec(0, 0.1, 0.21, se=0.01),  # vs 1st: greedy tie; vs 2nd: same, large; vs 3rd: opposite
        _rec(1, 0.3, 0.3),
    ]
    counts = tool.pair_agreement(recs)
    assert counts == {
        "same": 2,
        "opposite": 3,
        "unresolved": 0,
        "volume_tie": 0,
        "greedy_tie": 1,
        "same_large": 2,
        "opposite_large": 2,
    }
    # within 2 combined SE: unresolved; both exact and equal: a volume tie
    assert (
        tool.pair_agreement([_rec(0, 0.1, 0.50, se=0.05), _rec(0, 0.4, 0.6, se=0.05)])["unresolved"]
        == 1
    )
    assert (
        tool.pair_agreement([_rec(0, 0.1, 1.0, exact=True), _rec(0, 0.4, 1.0, exact=True)])[
            "volume_tie"
        ]
        == 1
    )


@pytest.mark.timeout(120)
def test_tiny_run_records_both_gaps(tmp_path):
    args = tool.Args(
        seeds=1,
        size=4,
        features=3,
        demos=(1,),
        prior=2,
        posterior=2,
        n_volume=400,
        plain_check=2,
        samples=20,
        burn=10,
        thin=1,
        out=str(tmp_path / "cmp"),
    )
    report = tool.main(args)
    assert report.gaps and {r.source for r in report.gaps} >= {"star"}
    for r in report.gaps:
        assert 0.0 <= r.volume <= 1.0 and 0.0 <= r.greedy <= 3.1416
        assert r.se >= 0.0 and (r.se == 0.0 if r.exact else True)
    # SCOT's own demonstrations under the true reward: both gaps are exactly 0
    star = [r for r in report.gaps if r.source == "star" and r.teacher == "scot"]
    assert star and all(r.greedy == 0.0 and r.volume == 0.0 for r in star)
    data = json.loads((tmp_path / "cmp" / "results.json").read_text())
    assert len(data["gaps"]) == len(report.gaps)
    assert (tmp_path / "cmp" / "table.md").read_text().strip()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"teachers": ("oracle",)}, "--teachers must be some of"),
        ({"kind": "overlap"}, "--kind must be one of"),
        ({"measure": "l2"}, "--measure must be one of"),
        ({"demos": ()}, "--demos needs at least one"),
        ({"size": 2, "demos": (5,)}, "--demos must be <= the number of states 4, got [5]"),
        ({"seeds": 1, "bio_tasks": 2}, "--bio-tasks must be <= --seeds 1, got 2"),
    ],
)
def test_bad_arguments_are_refused_up_front(overrides, message):
    with pytest.raises(ValueError) as err:
        tool.check_args(tool.Args(**overrides))
    assert message in str(err.value)
