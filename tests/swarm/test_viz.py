from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

import scenarios
from protocol.demonstration import Demonstration
from scenarios.base import ROBOT_RADIUS
from swarm.env import SwarmEnv
from swarm.viz import (
    EnvLogger,
    Viz,
    blueprint,
    open_from_cli,
    open_viewer,
    robot_colors,
    state_colors,
)

RERUN = Path(sys.executable).parent / "rerun"


def read(path):
    """``(static, temporal)``: static components per entity, and per entity its rows sorted by
    time, each a dict of timelines and components (rerun's own reader)."""
    static: dict[str, dict] = defaultdict(dict)
    temporal: dict[str, list[dict]] = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        data = chunk.to_record_batch().to_pydict()
        data.pop("rerun.controls.RowId")
        for i in range(chunk.num_rows):
            row = {k: v[i] for k, v in data.items()}
            if chunk.is_static:
                static[chunk.entity_path].update(row)
            else:
                temporal[chunk.entity_path].append(row)
    for rows in temporal.values():
        rows.sort(key=lambda r: tuple(r.get(t) or 0 for t in ("query", "step", "demo_step")))
    return static, temporal


def pack(rgba):
    r, g, b, a = rgba
    return (r << 24) | (g << 16) | (b << 8) | a


def run_arena(path, seed, steps=12, every=3, batch_rows=None):
    """A short seeded run of the arena, logged; returns the env's poses and IR at logged steps."""
    env = SwarmEnv("arena", max_cycles=steps)
    viz = Viz.open("save", path=path, batch_rows=batch_rows)
    logger = EnvLogger(env, viz, every=every)
    rng = np.random.default_rng(seed)
    seen = {}
    env.reset_arrays(seed=seed)
    logger.after_reset()
    seen[0] = (env.positions, env.headings, env._last_ir.copy())
    for _ in range(steps):
        env.step_arrays(rng.uniform(-1, 1, (env.n, 2)))
        logger.after_step()
        if env.t % every == 0:
            seen[env.t] = (env.positions, env.headings, env._last_ir.copy())
    viz.log_learning(1, 0, 0.5, 0.25, 1)
    viz.log_teacher(1, "alice", 1, 0.0, {0: 0.9, 1: 0.8})
    viz.log_query_link(0, "alice", True)
    viz.log_query_link(0, "alice", False, verdict="a")
    viz.close()
    return env, seen


@pytest.mark.parametrize("batch_rows", [None, 1])
def test_recording_of_a_seeded_run_holds_the_envs_positions(tmp_path, batch_rows):
    path = tmp_path / "recording.rrd"
    env, seen = run_arena(path, seed=3, batch_rows=batch_rows)
    static, temporal = read(path)
    for entity in ("/world", "/world/arena/walls", "/world/arena/zones", "/world/teachers"):
        assert entity in static
    expected = {
        "/world/robots",
        "/world/robots/heading",
        "/world/robots/ir",
        "/world/robots/trails",
        "/world/zones/visits",
        "/world/links",
        "/learning/true_utility/robot_0",
        "/learning/estimated_utility/robot_0",
        "/learning/queries/robot_0",
        "/teachers/answers/alice",
        "/teachers/error_rate/alice",
        "/teachers/competence/alice/robot_0",
        "/teachers/competence/alice/robot_1",
        "/log/queries",
    }
    assert set(temporal) == expected
    robots = temporal["/world/robots"]
    assert [r["step"] for r in robots] == [0, 3, 6, 9, 12]
    assert static["/world/robots"]["Points2D:radii"] == [pytest.approx(ROBOT_RADIUS)]
    for row in robots:
        pos, head, ir = seen[row["step"]]
        np.testing.assert_array_equal(row["Points2D:positions"], pos.astype(np.float32))
    for row in temporal["/world/robots/heading"]:
        pos, head, _ = seen[row["step"]]
        unit = np.column_stack([np.cos(head), np.sin(head)])
        np.testing.assert_allclose(row["Arrows2D:vectors"], ROBOT_RADIUS * unit, atol=1e-7)
        np.testing.assert_array_equal(row["Arrows2D:origins"], pos.astype(np.float32))
    # each IR ray runs from the rim to the reading's distance: R + (1 - ir) * range from the centre
    for row in temporal["/world/robots/ir"]:
        pos, head, ir = seen[row["step"]]
        strips = np.asarray(row["LineStrips2D:strips"]).reshape(env.n, 8, 2, 2)
        d = np.linalg.norm(strips - pos[:, None, None, :], axis=-1)
        np.testing.assert_allclose(d[..., 0], ROBOT_RADIUS, atol=1e-6)
        np.testing.assert_allclose(d[..., 1], ROBOT_RADIUS + (1 - ir) * 0.1, atol=1e-6)
        hit = np.where(ir.reshape(-1) > 0, pack((220, 30, 30, 255)), pack((170, 170, 255, 120)))
        assert row["LineStrips2D:colors"] == hit.tolist()
    # a trail segment joins the previous logged position to the current one
    trails = temporal["/world/robots/trails"]
    assert [r["step"] for r in trails] == [3, 6, 9, 12]
    for row in trails:
        s = row["step"]
        strips = np.asarray(row["LineStrips2D:strips"])
        np.testing.assert_array_equal(strips[:, 0], seen[s - 3][0].astype(np.float32))
        np.testing.assert_array_equal(strips[:, 1], seen[s][0].astype(np.float32))
    # learning curves are stamped with the query and the last logged step
    (tu,) = temporal["/learning/true_utility/robot_0"]
    assert (tu["query"], tu["step"], tu["Scalars:scalars"]) == (1, 12, [0.5])
    (c1,) = temporal["/teachers/competence/alice/robot_1"]
    assert c1["Scalars:scalars"] == [pytest.approx(0.8)]
    assert static["/learning/true_utility/robot_0"]["SeriesLines:names"] == ["robot_0"]


def test_identical_seeded_runs_give_identical_recordings(tmp_path):
    a, b, c = tmp_path / "a.rrd", tmp_path / "b.rrd", tmp_path / "c.rrd"
    run_arena(a, seed=5, steps=40, every=1)
    run_arena(b, seed=5, steps=40, every=1)
    run_arena(c, seed=6, steps=40, every=1)
    env = {**os.environ, "CI": "1"}  # the rerun CLI writes no analytics files under CI

    def compare(x, y):
        return subprocess.run(
            [str(RERUN), "rrd", "compare", str(x), str(y)], env=env, capture_output=True, timeout=60
        ).returncode

    assert compare(a, b) == 0
    assert compare(a, c) != 0  # the check can fail: another seed moves the robots elsewhere


def test_episodes_follow_each_other_on_the_step_timeline(tmp_path):
    env = SwarmEnv("maze", max_cycles=4)
    viz = Viz.open("save", path=tmp_path / "r.rrd")
    logger = EnvLogger(env, viz, every=2, ir=False)
    for seed in (0, 1):
        if seed == 1:  # colour by learner state from the second episode on
            logger.colors = state_colors([0.7], lo=0.0, hi=1.0)
        env.reset_arrays(seed=seed)
        logger.after_reset()
        for _ in range(4):
            env.step_arrays(np.zeros((1, 2)))
            logger.after_step()
    viz.close()
    _, temporal = read(tmp_path / "r.rrd")
    robots = temporal["/world/robots"]
    assert [r["step"] for r in robots] == [0, 2, 4, 5, 7, 9]
    first = pack((31, 119, 180, 255))  # robot 0's palette colour
    # viridis at 0.7: 0.8 of the way from (33, 145, 140) at 0.5 to (94, 201, 98) at 0.75
    state = pack((82, 190, 106, 255))
    assert [r["Points2D:colors"] for r in robots] == [[first]] * 3 + [[state]] * 3
    # no trail segment jumps from the end of episode 0 to the start of episode 1
    assert [r["step"] for r in temporal["/world/robots/trails"]] == [2, 4, 7, 9]
    assert "/world/robots/ir" not in temporal


@pytest.mark.parametrize("name", scenarios.names())
def test_arena_geometry_is_logged_once_as_static_data(tmp_path, name):
    sc = scenarios.get(name)
    path = tmp_path / f"{name}.rrd"
    with Viz.open("save", path=path) as viz:
        viz.log_arena(sc)
        viz.log_arena(sc, copy_offset=(10.0, 0.0), copy=1)
    static, temporal = read(path)
    assert not temporal
    assert static["/world"]["Transform3D:scale"] == [[1.0, -1.0, 1.0]]
    walls = np.asarray(static["/world/arena/walls"]["LineStrips2D:strips"])
    np.testing.assert_allclose(walls.reshape(-1, 4), sc.walls(), atol=1e-6)
    moved = np.asarray(static["/world/arena_copy1/walls"]["LineStrips2D:strips"])
    np.testing.assert_allclose(moved.reshape(-1, 4), sc.walls() + [10, 0, 10, 0], atol=1e-5)

    def rects(entity):
        d = static[entity]
        c, h = np.asarray(d["Boxes2D:centers"]), np.asarray(d["Boxes2D:half_sizes"])
        return np.hstack([c - h, c + h])

    for kind, rect in (("obstacles", sc.obstacles()), ("zones", sc.zones())):
        if len(rect):
            np.testing.assert_allclose(rects(f"/world/arena/{kind}"), rect, atol=1e-6)
        else:
            assert f"/world/arena/{kind}" not in static
    if name == "maze":
        np.testing.assert_allclose(rects("/world/arena/exit"), [sc.exit_region()], atol=1e-6)
        assert static["/world/arena/exit"]["Boxes2D:labels"] == ["exit"]
    else:
        assert "/world/arena/exit" not in static
    if len(sc.static_robots()):
        np.testing.assert_allclose(
            static["/world/arena/static_robots"]["Points2D:positions"],
            sc.static_robots(),
            atol=1e-6,
        )
    else:
        assert "/world/arena/static_robots" not in static


def test_zone_visits_colour_occupied_visited_and_never(tmp_path):
    sc = scenarios.get("arena")  # zone 0 = [0, 0.3]^2 ... zone 4 = [0.35, 0.65]^2
    path = tmp_path / "z.rrd"
    with Viz.open("save", path=path) as viz:
        viz.log_arena(sc)
        viz.log_robots(0, [[0.1, 0.1], [0.15, 0.2]], [0.0, 1.0])  # both in zone 0
        viz.log_robots(1, [[0.5, 0.5], [0.5, 0.45]], [0.0, 1.0])  # both in zone 4
    _, temporal = read(path)
    occ, vis, never = pack((0, 150, 0, 255)), pack((120, 190, 120, 255)), pack((190, 190, 190, 255))
    r0, r1 = temporal["/world/zones/visits"]
    assert r0["Boxes2D:colors"] == [occ, never, never, never, never]
    assert r0["Boxes2D:labels"] == ["2 here"] + ["never visited"] * 4
    assert r1["Boxes2D:colors"] == [vis, never, never, never, occ]
    assert r1["Boxes2D:labels"] == ["visited"] + ["never visited"] * 3 + ["2 here"]


def test_best_paths_place_learner_robots_and_their_query_links(tmp_path):
    """A swarm of learners (swarm run): robot i is drawn by its best's tracks; its links start
    where its first track ends, found by its label; a robot with no best draws no link."""
    path = tmp_path / "b.rrd"
    r0 = np.array([[[0.1, 0.1, 0.0], [0.2, 0.1, 0.0], [0.3, 0.2, 0.0]]])  # 1 body, 3 rows
    r2 = np.array([[[0.5, 0.5], [0.6, 0.6]], [[0.4, 0.4], [0.4, 0.3]]])  # 2 bodies, x/y only
    with Viz.open("save", path=path) as viz:
        viz.log_arena(scenarios.get("arena"))  # bounds [0, 1]^2
        viz.log_query_link("r0", "alice", True, query_index=1)  # before any best is drawn
        viz.log_query_link("r1", "alice", True)
        viz.log_best_paths(2, [r0, None, r2], labels=["r0", "r1", "r2"])
        viz.log_query_link("r2", "bob", True)  # a second teacher: markers at y 0.75, 0.25
        with pytest.raises(ValueError, match=re.escape("paths[0] must have shape")):
            viz.log_best_paths(3, [np.zeros((3, 2))])
        with pytest.raises(ValueError, match="one entry per path"):
            viz.log_best_paths(3, [r0], labels=["r0", "r1"])
    _, temporal = read(path)
    (best,) = temporal["/world/best"]
    assert best["query"] == 2 and len(best["LineStrips2D:strips"]) == 3
    np.testing.assert_allclose(best["LineStrips2D:strips"][0], r0[0, :, :2])
    np.testing.assert_allclose(best["LineStrips2D:strips"][2], r2[1])
    (ends,) = temporal["/world/best/ends"]
    np.testing.assert_allclose(ends["Points2D:positions"], [[0.3, 0.2], [0.6, 0.6]])
    assert ends["Points2D:labels"] == ["r0", "r2"]
    links = [r["LineStrips2D:strips"] for r in temporal["/world/links"]]
    assert links[0] == links[1] == []  # r0 and r1 have no place yet
    np.testing.assert_allclose(links[2], [[[0.3, 0.2], [1.15, 0.5]]])  # r0 -> alice
    np.testing.assert_allclose(links[3], [[[0.3, 0.2], [1.15, 0.75]], [[0.6, 0.6], [1.15, 0.25]]])
    texts = [r["TextLog:text"][0] for r in temporal["/log/queries"]]
    assert texts[0] == "query 1: r0 -> alice"


def test_query_links_follow_robots_to_the_teacher_marker(tmp_path):
    path = tmp_path / "l.rrd"
    with Viz.open("save", path=path) as viz:
        viz.log_arena(
            scenarios.get("arena")
        )  # bounds [0, 1]^2: one teacher's marker at (1.15, 0.5)
        viz.log_robots(7, [[0.1, 0.1], [0.2, 0.3]], [0.0, 0.0])
        viz.log_query_link(1, "alice", True, query_index=4)
        viz.log_robots(8, [[0.1, 0.1], [0.25, 0.3]], [0.0, 0.0])
        viz.log_query_link("robot_1", "alice", False, verdict="b")
        with pytest.raises(ValueError, match=re.escape("no open query link robot_1 -> alice")):
            viz.log_query_link(1, "alice", False)
    static, temporal = read(path)
    np.testing.assert_allclose(static["/world/teachers"]["Points2D:positions"], [[1.15, 0.5]])
    assert static["/world/teachers"]["Points2D:labels"] == ["alice"]
    links = temporal["/world/links"]
    assert [(r["step"], r["query"]) for r in links] == [(7, 4), (8, 4), (8, 4)]
    np.testing.assert_allclose(links[0]["LineStrips2D:strips"], [[[0.2, 0.3], [1.15, 0.5]]])
    np.testing.assert_allclose(links[1]["LineStrips2D:strips"], [[[0.25, 0.3], [1.15, 0.5]]])
    assert links[2]["LineStrips2D:strips"] == []  # closed
    texts = [r["TextLog:text"][0] for r in temporal["/log/queries"]]
    assert texts == ["query 4: robot_1 -> alice", "query 4: robot_1 <- alice: b"]


def test_query_pair_logs_both_demonstrations_side_by_side(tmp_path):
    sc = scenarios.get("arena")
    rng = np.random.default_rng(0)
    tracks_a = np.concatenate([rng.uniform(0.1, 0.9, (2, 4, 2)), rng.uniform(-3, 3, (2, 4, 1))], -1)
    tracks_b = tracks_a[:, ::-1].copy()
    demo = dict(scenario="arena", descriptor=np.full(4, 0.25), dt=0.1)
    a = Demonstration(policy="theta-a", tracks=tracks_a, **demo)
    b = Demonstration(policy="theta-b", tracks=tracks_b, **demo)
    short = Demonstration(policy="theta-c", tracks=tracks_a[:, :2], **demo)
    path = tmp_path / "q.rrd"
    with Viz.open("save", path=path, default_blueprint=blueprint(sc, layout="teach")) as viz:
        viz.log_query_pair(sc, a, b, query_index=2)
        viz.log_query_pair(sc, short, short, query_index=3)
    static, temporal = read(path)
    # the shorter demonstration of query 3 holds its last pose over demo steps 2 and 3
    later = [r for r in temporal["/query/a/robots"] if r["query"] == 3]
    assert [r["demo_step"] for r in later] == [0, 1, 2, 3]
    for r, t in zip(later, (0, 1, 1, 1), strict=True):
        np.testing.assert_allclose(r["Points2D:positions"], tracks_a[:, t, :2], atol=1e-6)
    temporal = {k: [r for r in rows if r.get("query") == 2] for k, rows in temporal.items()}
    for side, tracks in (("a", tracks_a), ("b", tracks_b)):
        assert f"/query/{side}/arena/zones" in static
        assert static[f"/query/{side}"]["Transform3D:scale"] == [[1.0, -1.0, 1.0]]
        (tr,) = temporal[f"/query/{side}/tracks"]
        assert (tr["query"], tr["demo_step"]) == (2, 0)
        np.testing.assert_allclose(tr["LineStrips2D:strips"], tracks[:, :, :2], atol=1e-6)
        rows = temporal[f"/query/{side}/robots"]
        assert [r["demo_step"] for r in rows] == [0, 1, 2, 3]
        assert {r["query"] for r in rows} == {2}
        for r in rows:
            np.testing.assert_allclose(
                r["Points2D:positions"], tracks[:, r["demo_step"], :2], atol=1e-6
            )
        heads = temporal[f"/query/{side}/robots/heading"]
        h = tracks[:, 3, 2]
        np.testing.assert_allclose(
            heads[3]["Arrows2D:vectors"],
            ROBOT_RADIUS * np.column_stack([np.cos(h), np.sin(h)]),
            atol=1e-7,
        )
    assert temporal["/query/a/info"][0]["TextDocument:text"][0].startswith("A: policy theta-a")
    (line,) = temporal["/log/queries"]
    assert line["TextLog:text"] == ["query 2: A = theta-a vs B = theta-b"]
    # the teach layout is stored in the file as a blueprint store
    assert len(RrdReader(path).blueprints()) == 1


def test_none_mode_logs_nothing(tmp_path):
    viz = Viz.open("none")
    assert not viz.enabled and viz.recording is None
    viz.log_robots(0, np.zeros((3, 2)), np.zeros(3))
    viz.log_learning(0, 0, 1.0, 1.0, 0)
    viz.close()
    assert list(tmp_path.iterdir()) == []
    assert not open_from_cli(None).enabled  # no run directory, no flag: nothing


def test_open_from_cli_defaults_to_saving_in_the_run_directory(tmp_path):
    viz = open_from_cli(None, run_dir=tmp_path)
    viz.log_robots(0, np.zeros((1, 2)), np.zeros(1))
    viz.close()
    assert viz.mode == "save" and viz.path == tmp_path / "recording.rrd"
    _, temporal = read(tmp_path / "recording.rrd")
    assert len(temporal["/world/robots"]) == 1
    other = open_from_cli(["save", str(tmp_path / "x" / "other.rrd")])
    other.close()
    assert (tmp_path / "x" / "other.rrd").is_file()
    # a recording given by name is not overwritten (as --out protects runs)
    kept = (tmp_path / "x" / "other.rrd").read_bytes()
    with pytest.raises(ValueError, match=r"--rerun save: '.*other.rrd' exists already"):
        open_from_cli(["save", str(tmp_path / "x" / "other.rrd")])
    assert (tmp_path / "x" / "other.rrd").read_bytes() == kept


def _listening(port):
    """Local addresses listening on ``port`` (Linux /proc/net/tcp, IPv4)."""
    out = []
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        f = line.split()
        addr, p = f[1].split(":")
        if int(p, 16) == port and f[3] == "0A":
            out.append(socket.inet_ntoa(bytes.fromhex(addr)[::-1]))
    return out


def test_serve_binds_to_loopback_by_default_and_can_also_save(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    viz = Viz.open("serve", port=port, path=tmp_path / "copy.rrd")
    try:
        deadline = time.monotonic() + 10
        while not _listening(port) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert _listening(port) == ["127.0.0.1"]
        assert viz.uri == f"rerun+http://127.0.0.1:{port}/proxy"
        viz.log_robots(0, [[0.5, 0.25], [0.1, 0.2]], np.zeros(2))
        assert not viz._pending  # live sinks send each step at once
    finally:
        viz.close()
    _, temporal = read(tmp_path / "copy.rrd")
    (row,) = temporal["/world/robots"]
    assert row["Points2D:positions"] == [[0.5, 0.25], [pytest.approx(0.1), pytest.approx(0.2)]]


def test_bad_input_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match=re.escape("rerun mode must be one of")):
        Viz.open("show")
    with pytest.raises(ValueError, match=re.escape("rerun mode 'save' needs a path")):
        Viz.open("save")
    with pytest.raises(ValueError, match=re.escape("--rerun expects spawn | save [PATH]")):
        open_from_cli(["spawn", "now"])
    with pytest.raises(ValueError, match=re.escape("--rerun serve expects HOST or HOST:PORT")):
        open_from_cli(["serve", "localhost:http"])
    with pytest.raises(ValueError, match=re.escape("layout must be 'run' or 'teach'")):
        blueprint(layout="grid")
    with Viz.open("save", path=tmp_path / "e.rrd") as viz:
        with pytest.raises(
            ValueError, match=re.escape("positions must have shape (n, 2), got (3,)")
        ):
            viz.log_robots(0, np.zeros(3), np.zeros(3))
        with pytest.raises(ValueError, match=re.escape("headings must have shape (2,), got (3,)")):
            viz.log_robots(0, np.zeros((2, 2)), np.zeros(3))
        with pytest.raises(ValueError, match=re.escape("positions and headings must be finite")):
            viz.log_robots(0, [[np.nan, 0.0]], [0.0])
        with pytest.raises(ValueError, match=re.escape("ir needs ir_angles (k,) and ir_range")):
            viz.log_robots(0, np.zeros((1, 2)), np.zeros(1), ir=np.zeros((1, 8)))
        with pytest.raises(ValueError, match=re.escape("colors must have shape (1, 3) or (1, 4)")):
            viz.log_robots(0, np.zeros((1, 2)), np.zeros(1), colors=np.zeros((2, 3)))
        with pytest.raises(ValueError, match=re.escape("teacher id must be a non-negative int or")):
            viz.log_teacher(0, "a/b", 1, 0.0)
        with pytest.raises(ValueError, match=re.escape("true_utility must be finite, got inf")):
            viz.log_learning(0, 0, np.inf, 0.0, 1)
        with pytest.raises(ValueError, match=re.escape("query_index must be an integer >= 0")):
            viz.log_learning(-1, 0, 1.0, 0.0, 1)
        with pytest.raises(ValueError, match=re.escape("demo_a must be a Demonstration")):
            viz.log_query_pair(scenarios.get("maze"), None, None)


def test_open_viewer_needs_a_recording(tmp_path):
    with pytest.raises(
        ValueError, match=re.escape(f"no recording at {tmp_path / 'recording.rrd'}")
    ):
        open_viewer(tmp_path)


def test_colours():
    np.testing.assert_array_equal(
        state_colors([0.0, 0.5, 1.0]), [[68, 1, 84], [33, 145, 140], [253, 231, 37]]
    )
    np.testing.assert_array_equal(state_colors([2.0], lo=0.0, hi=4.0), [[33, 145, 140]])
    c = robot_colors(12)
    assert c.shape == (12, 3) and (c[10] == c[0]).all() and len({tuple(x) for x in c[:10]}) == 10


def test_viewer_is_found_beside_the_interpreter(monkeypatch):
    import os
    import shutil
    import sys
    from pathlib import Path

    from swarm.viz import _viewer_on_path

    monkeypatch.setenv("PATH", "/nonexistent")
    _viewer_on_path()
    beside = Path(sys.executable).parent
    if (beside / "rerun").exists():
        assert os.environ["PATH"].split(os.pathsep)[0] == str(beside)
        assert shutil.which("rerun") == str(beside / "rerun")
    else:  # an installation without the viewer: PATH is left alone
        assert os.environ["PATH"] == "/nonexistent"
