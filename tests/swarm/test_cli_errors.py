"""The `swarm` command at its boundaries: bad input and unreachable hubs give one clear line
(exit status 2 for bad input, 1 when the work cannot be done), never a traceback, and no run
directory is overwritten or left empty."""

from __future__ import annotations

import json

import pytest

from protocol.config import merged_zenoh_config, read_users_file, session_config
from swarm.cli import _bind_bare_rerun_modes, main
from swarm.nodes.run import free_endpoint
from swarm.plots import curves, read_runs, write_metrics_csv
from swarm.viz import check_display, next_recording_path, recording_sessions


def test_bare_rerun_modes_do_not_swallow_the_scenario(capsys):
    assert _bind_bare_rerun_modes(["demo", "--rerun", "none", "maze"]) == [
        "demo",
        "--rerun=none",
        "maze",
    ]
    # modes with an optional value are left alone
    assert _bind_bare_rerun_modes(["--rerun", "save", "x.rrd"]) == ["--rerun", "save", "x.rrd"]
    assert main(["demo", "--rerun", "none", "maze", "--steps", "3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scenario"] == "maze"


def test_a_viewer_without_a_display_is_refused_up_front():
    with pytest.raises(ValueError, match="neither DISPLAY nor WAYLAND_DISPLAY is set"):
        check_display({}, "linux")
    check_display({"DISPLAY": ":0"}, "linux")
    check_display({"WAYLAND_DISPLAY": "wayland-0"}, "linux")
    check_display({}, "darwin")


def test_spawn_without_a_display_is_a_clear_error(capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["demo", "maze", "--steps", "2", "--rerun", "spawn"]) == 2
    assert "the Rerun viewer needs a display" in capsys.readouterr().err


def test_view_without_a_display_is_a_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    (tmp_path / "recording.rrd").write_bytes(b"")
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "needs a display" in err and f"open {tmp_path / 'recording.rrd'} on a machine" in err
    assert "--rerun save" not in err  # a flag `swarm view` does not take


def test_recording_sessions_are_numbered_after_the_first(tmp_path):
    assert next_recording_path(tmp_path) == tmp_path / "recording.rrd"
    (tmp_path / "recording.rrd").write_bytes(b"")
    assert next_recording_path(tmp_path) == tmp_path / "recording-2.rrd"
    for k in (2, 10, 3):
        (tmp_path / f"recording-{k}.rrd").write_bytes(b"")
    (tmp_path / "recording-x.rrd").write_bytes(b"")  # not a session
    assert [p.name for p in recording_sessions(tmp_path)] == [
        "recording.rrd",
        "recording-2.rrd",
        "recording-3.rrd",
        "recording-10.rrd",
    ]
    assert next_recording_path(tmp_path) == tmp_path / "recording-11.rrd"


def test_seed_must_be_a_non_negative_integer(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["learn", "maze", "--seed", "-1"])
    assert exc.value.code == 2
    assert "--seed: expected a seed in [0, 2**63), got -1" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["run", "robots", "learn"])
@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--descriptor", "grid"], "--descriptor: invalid choice: 'grid' (choose from"),
        (["--occupancy-smooth", "-1"], "--occupancy-smooth: expected a number of grid cells in"),
        (["--occupancy-smooth", "nan"], "--occupancy-smooth: expected a number of grid cells in"),
        (
            ["--occupancy-smooth", "1e308"],
            "expected a number of grid cells in [0, 100], got 1e+308",
        ),
        (["--occupancy-smooth", "two"], "--occupancy-smooth: expected a number of grid cells, got"),
    ],
)
def test_descriptor_flags_refuse_bad_values(capsys, command, flags, message):
    with pytest.raises(SystemExit) as exc:
        main([command, *(["maze"] if command != "robots" else []), *flags])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("command", ["run", "learn"])
def test_a_blur_without_the_occupancy_histogram_is_refused(tmp_path, capsys, command):
    out = tmp_path / "r"
    assert main([command, "maze", "--occupancy-smooth", "2", "--out", str(out)]) == 2
    assert (
        "--occupancy-smooth 2 blurs the occupancy histogram, which --descriptor sensorimotor "
        "does not hold: add --descriptor occupancy or both"
    ) in capsys.readouterr().err
    assert not out.exists()


def _fake_run(d):
    d.mkdir()
    (d / "run.json").write_text(json.dumps({"config": {"scenario": "arena"}}))
    return d


def test_run_refuses_to_write_into_another_run(tmp_path, capsys):
    d = _fake_run(tmp_path / "old")
    before = (d / "run.json").read_text()
    assert main(["run", "maze", "--robots", "1", "--out", str(d)]) == 2
    err = capsys.readouterr().err
    assert "already holds a run (run.json)" in err and f"--resume {d}" in err
    assert (d / "run.json").read_text() == before
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["run", "--out", str(f)]) == 2
    assert "--out must be a directory" in capsys.readouterr().err
    learned = tmp_path / "learned"  # a `swarm learn --out` directory: no resume to suggest
    learned.mkdir()
    (learned / "metrics.csv").write_text("x")
    for command in (["run", "maze"], ["robots", "--connect", "tcp/127.0.0.1:1"]):
        assert main([*command, "--out", str(learned)]) == 2
        err = capsys.readouterr().err
        assert "holds results (metrics.csv) but no run.json, so it cannot be resumed" in err
        assert "--resume" not in err


@pytest.mark.parametrize(
    "content, message",
    [
        ("{not json", "is not the JSON a run writes"),
        ("[1, 2]", "must hold a JSON object with a 'config' object"),
        (json.dumps({"config": {"scenario": "arena"}}), "it was not written by a run"),
    ],
)
def test_resume_refuses_a_run_json_that_is_not_a_run(tmp_path, capsys, content, message):
    (tmp_path / "run.json").write_text(content)
    assert main(["run", "--resume", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(tmp_path / "run.json") in err


@pytest.mark.timeout(60)
def test_run_against_a_hub_nobody_runs_fails_fast_and_leaves_no_directory(tmp_path, capsys):
    out = tmp_path / "run"
    endpoint = free_endpoint()
    code = main(
        ["run", "--robots", "1", "--queries", "1", "--connect", endpoint, "--out", str(out)]
    )
    assert code == 1
    err = capsys.readouterr().err
    assert err.startswith("swarm run: error:") and "Traceback" not in err
    assert not out.exists()


def test_run_with_both_listen_and_connect_is_refused_before_any_file(tmp_path, capsys):
    out = tmp_path / "run"
    ep = free_endpoint()
    assert main(["run", "--listen", ep, "--connect", ep, "--out", str(out)]) == 2
    assert "give --listen (host the hub) or --connect (join a hub), not both" in (
        capsys.readouterr().err
    )
    assert not out.exists()  # no recording.rrd left behind


@pytest.mark.timeout(60)
def test_teacher_against_a_hub_nobody_runs_names_the_likely_causes(capsys):
    endpoint = free_endpoint()
    code = main(
        [
            "teach",
            "--connect",
            endpoint,
            "--id",
            "bot",
            "--simulated",
            "oracle",
            "--scenario",
            "maze",
            "--user",
            "bot",
            "--password",
            "pw",
        ]
    )
    assert code == 1
    err = capsys.readouterr().err
    assert f"cannot connect to {endpoint}" in err and "refused the credentials" in err
    assert "authenticates as" not in err  # its --id is its --user


@pytest.mark.timeout(60)
def test_a_teacher_whose_id_is_not_its_user_name_is_warned(capsys):
    argv = ["teach", "--connect", free_endpoint(), "--id", "bob", "--simulated", "oracle"]
    assert main([*argv, "--scenario", "maze", "--user", "alice", "--password", "pw"]) == 1
    assert (
        "this teacher authenticates as 'alice' but answers as 'bob'; under the access control"
    ) in capsys.readouterr().err


def test_router_role_ids_need_a_password_line(tmp_path, capsys):
    users = tmp_path / "users.txt"
    users.write_text("alice:pw1\nr0:pw2\n")
    assert read_users_file(users) == ["alice", "r0"]
    code = main(
        [
            "router",
            "--listen",
            free_endpoint(),
            "--users",
            str(users),
            "--teacher-ids",
            "alice,zed",
            "--robot-ids",
            "r0",
        ]
    )
    assert code == 2
    assert "no password for ['zed']" in capsys.readouterr().err
    users.write_text("alice\n")
    with pytest.raises(ValueError, match=r"users.txt:1: expected user:password"):
        read_users_file(users)


def test_a_zenoh_config_file_keeps_its_keys_under_the_flags(tmp_path):
    users = tmp_path / "users.txt"
    users.write_text("alice:pw1\n")
    f = tmp_path / "zenoh.json5"
    f.write_text('{transport: {link: {tls: {root_ca_certificate: "/etc/ca.pem"}}}, mode: "peer"}')
    flags = session_config(mode="router", listen=["tcp/127.0.0.1:7447"], users_file=users)
    config = merged_zenoh_config(f, flags)
    assert json.loads(config.get_json("transport/link/tls/root_ca_certificate")) == "/etc/ca.pem"
    assert json.loads(config.get_json("mode")) == "router"  # the flags win
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(config.get_json("transport/auth/usrpwd/dictionary_file")) == str(
        users.resolve()
    )
    with pytest.raises(ValueError, match="zenoh config file must exist"):
        merged_zenoh_config(tmp_path / "none.json5", flags)


def _row(robot, query, teacher, utility):
    return {
        "scenario": "arena",
        "learner": "april",
        "teacher": teacher,
        "seed": 0,
        "robot": robot,
        "query": query,
        "true_utility": utility,
        "estimated_utility": "",
        "goal_met": 0,
        "teacher_error_rate": 0.0,
    }


def test_a_swarm_run_is_one_learning_curve_not_one_per_answering_teacher(tmp_path):
    """Robot r0's answers came from t0 then t1, r1's from t1 then t0: one group, the run's
    teachers, whose value at each query is the mean over the run's robots."""
    d = tmp_path / "run"
    d.mkdir()
    write_metrics_csv(
        [
            _row("r0", 1, "t0", 0.2),
            _row("r1", 1, "t1", 0.4),
            _row("r0", 2, "t1", 1.0),
            _row("r1", 2, "t0", 0.0),
        ],
        d / "metrics.csv",
    )
    rows = read_runs([d])
    by_run = curves(rows, "true_utility", by=("scenario", "learner", "teachers"))
    assert list(by_run) == [("arena", "april", "t0+t1")]
    c = by_run[("arena", "april", "t0+t1")]
    assert list(c.query) == [1, 2]
    assert c.median.tolist() == pytest.approx([0.3, 0.5])
    # grouped by the answering teacher, the same rows would split into two wrong curves
    assert len(curves(rows, "true_utility")) == 2


@pytest.mark.timeout(120)
def test_resume_keeps_the_first_recording_and_says_which_flags_it_ignores(tmp_path, capsys):
    d = tmp_path / "run"
    tiny = [
        "--teachers",
        "oracle",
        "--set",
        "horizon=30",
        "--learner-params",
        "popsize=4,generations=1",
        "--deadline",
        "5",
    ]
    assert main(["run", "arena", "--robots", "1", "--queries", "2", *tiny, "--out", str(d)]) == 0
    first = (d / "recording.rrd").read_bytes()
    capsys.readouterr()
    changed = ["--teachers", "expert,novice", "--no-gossip", "--learner-params", "popsize=6"]
    changed += ["--deadline", "9", "maze"]
    same = ["--robots", "1", "--set", "horizon=30", "--swarm-id", "s0"]
    assert main(["run", "--resume", str(d), "--queries", "5", *same, *changed]) == 0
    err = capsys.readouterr().err
    for note in [
        "scenario maze (the run has arena)",
        "--queries 5 (the run has 2)",
        "--teachers expert,novice (the run has ['oracle'])",
        "--learner-params {'popsize': 6} (the run has {'popsize': 4, 'generations': 1})",
        "--deadline 9.0 (the run has 5.0)",
        "--no-gossip (the run's robots gossip)",
    ]:
        assert note in err
    for flag in ("--robots", "--set", "--swarm-id"):  # given, but the same as the run's
        assert flag not in err
    assert main(["run", "--resume", str(d), "--set", "horizon=40", "--swarm-id", "s9"]) == 0
    err = capsys.readouterr().err
    assert "--set {'horizon': 40} (the run has {'horizon': 30})" in err
    assert "--swarm-id s9 (the run has s0)" in err
    assert (d / "recording.rrd").read_bytes() == first
    assert (d / "recording-2.rrd").stat().st_size > 0


@pytest.mark.timeout(60)
def test_a_client_config_file_takes_the_flags_endpoint(tmp_path):
    """`swarm run --zenoh-config F` hosting its hub: the client joins that hub, not the file's."""
    from protocol.config import zenoh_config
    from protocol.zenoh_bus import ZenohBus
    from swarm.nodes.run import open_client

    hub = free_endpoint()
    f = tmp_path / "client.json5"
    f.write_text(
        '{mode: "client", connect: {endpoints: ["tcp/127.0.0.1:1"]}, '
        "scouting: {multicast: {enabled: false}}}"
    )
    router = ZenohBus(zenoh_config(mode="router", listen=[hub]))
    try:
        got = []
        router.subscribe("probe/**", lambda k, p: got.append(p))
        client = open_client(hub, zenoh_config_file=f)
        try:
            import time

            for _ in range(100):
                client.publish("probe/x", b"hello")
                if got:
                    break
                time.sleep(0.05)
            assert got and got[0] == b"hello"
        finally:
            client.close()
    finally:
        router.close()
    with pytest.raises(ValueError, match="got neither"):
        open_client(None)


def test_library_entry_points_name_a_bad_seed_grid_or_spec():
    from swarm.learners.harness import learn
    from swarm.viz import open_from_cli

    with pytest.raises(ValueError, match=r"seed must be an integer in \[0, 2\*\*63\), got -1"):
        learn("maze", "random", "oracle", 1, -1)
    with pytest.raises(ValueError, match="occupancy_bins must be two integers >= 1"):
        learn("maze", "random", "oracle", 1, 0, descriptor="occupancy", occupancy_bins=(0, 6))
    with pytest.raises(ValueError, match="got the string 'save x'"):
        open_from_cli("save x")


def test_default_run_directories_of_the_same_second_do_not_collide(tmp_path):
    from swarm.net_cli import _fresh_run_dir

    first = _fresh_run_dir("arena", tmp_path, stamp="20261214-120000")
    assert first == tmp_path / "20261214-120000-arena"
    first.mkdir()
    second = _fresh_run_dir("arena", tmp_path, stamp="20261214-120000")
    assert second == tmp_path / "20261214-120000-arena-2"
    second.mkdir()
    assert _fresh_run_dir("arena", tmp_path, stamp="20261214-120000").name.endswith("-arena-3")


def test_probability_argument_types():
    import argparse

    from swarm.cli_args import open_unit, unit

    assert open_unit("0.05") == 0.05 and unit("1") == 1.0
    for text in ("0", "1", "nan", "-0.1", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match=r"expected a number in \(0, 1\)"):
            open_unit(text)
    for text in ("0", "1.5", "nan", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match=r"expected a number in \(0, 1\]"):
            unit(text)


@pytest.mark.parametrize(
    "argv",
    [
        ["learn", "maze"],
        ["run", "maze", "--teachers", "oracle"],
        [
            "teach",
            "--id",
            "t",
            "--simulated",
            "oracle",
            "--scenario",
            "maze",
            "--connect",
            "tcp/127.0.0.1:1",
        ],
    ],
)
@pytest.mark.parametrize(
    ("option", "message"),
    [
        ("dt=fast", "option 'dt' of scenario 'maze' expects a number, got 'fast' (str)"),
        ("camera=False", "option 'camera' of scenario 'maze' expects true or false, got 'False'"),
        ("horizon=1.5", "option 'horizon' of scenario 'maze' expects an integer, got 1.5"),
    ],
)
def test_a_scenario_option_of_the_wrong_type_is_one_clear_line(
    tmp_path, capsys, argv, option, message
):
    out = ["--out", str(tmp_path / "r")] if argv[0] == "run" else []
    assert main([*argv, "--set", option, *out]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_robots_refuses_ids_with_first_or_a_count(tmp_path, capsys):
    out = tmp_path / "shard"
    for extra in (["--first", "3"], ["--robots", "2"]):
        argv = ["robots", "--connect", free_endpoint(), "--ids", "r5", *extra, "--out", str(out)]
        assert main(argv) == 2
        assert "give either --ids (the robots by name) or --first/--robots" in (
            capsys.readouterr().err
        )
    assert not out.exists()


@pytest.mark.timeout(60)
def test_a_config_file_that_turns_multicast_off_gets_no_scouting_warning(tmp_path, capsys):
    f = tmp_path / "client.json5"
    endpoint = free_endpoint()
    f.write_text(
        json.dumps(
            {
                "mode": "client",
                "connect": {"endpoints": [endpoint]},
                "scouting": {"multicast": {"enabled": False}},
            }
        )
    )
    assert main(["status", "--zenoh-config", str(f), "--timeout", "1"]) == 1  # nobody there
    err = capsys.readouterr().err
    assert "cannot connect" in err and "multicast scouting on" not in err


@pytest.mark.parametrize(
    ("text", "parsed"),
    [
        ("horizon=600,camera=true", {"horizon": 600, "camera": True}),
        ("target=[0.5,0.6],horizon=30", {"target": [0.5, 0.6], "horizon": 30}),
        ('a={"x": [1,2]},b="p,q",c=gaps', {"a": {"x": [1, 2]}, "b": "p,q", "c": "gaps"}),
        (" k=1 , ,", {"k": 1}),
    ],
)
def test_key_values_keeps_json_lists_and_quoted_commas_whole(text, parsed):
    from swarm.cli_args import key_values

    assert key_values(text) == parsed


def test_a_list_option_reaches_the_scenario_from_the_command_line(capsys):
    argv = ["learn", "docking", "--learner", "random", "--queries", "1", "--json"]
    assert main([*argv, "--set", "target=[0.5,0.6],horizon=20"]) == 0
    assert main([*argv, "--set", "target=[0.5]"]) == 2
    assert "option 'target' of scenario 'docking' expects 2 numbers" in capsys.readouterr().err


@pytest.mark.timeout(60)
def test_robots_against_a_hub_nobody_runs_leaves_nothing_that_refuses_the_retry(tmp_path, capsys):
    out = tmp_path / "shard"
    argv = ["robots", "--connect", free_endpoint(), "--robots", "1", "--out", str(out)]
    for _ in range(2):  # the same command again: still the hub's fault, not another run's
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert err.startswith("swarm robots: error: cannot connect") and "already holds" not in err
        assert not out.exists()


def _shard(tmp_path, **config):
    """A run directory as `swarm robots --out` writes it (its run.json only)."""
    from swarm.nodes.run import RunConfig

    d = tmp_path / "shard"
    d.mkdir()
    record = {"config": RunConfig(teachers=[], **config).to_json(), "plugins": []}
    (d / "run.json").write_text(json.dumps(record))
    return d


@pytest.mark.timeout(60)
def test_robots_resume_names_the_flags_it_ignores(tmp_path, capsys):
    d = _shard(tmp_path, scenario="arena", robots=1, robot_ids=["r3"], seed=4)
    same = ["--ids", "r3", "--seed", "4", "--swarm-id", "s0", "--scenario", "arena"]
    changed = ["--queries", "7", "--no-gossip", "--out", str(tmp_path / "elsewhere")]
    argv = ["robots", "--connect", free_endpoint(), "--resume", str(d), *same, *changed]
    assert main(argv) == 1  # nobody listens: the warning comes before the session
    err = capsys.readouterr().err
    assert f"swarm robots: --resume continues the run as recorded in {d}/run.json" in err
    for note in [
        "--queries 7 (the run has 20)",
        "--no-gossip (the run's robots gossip)",
        f"--out {tmp_path / 'elsewhere'} (the run's directory is {d})",
    ]:
        assert note in err
    for flag in ("--ids", "--seed", "--swarm-id", "--scenario"):  # given, as the run has them
        assert flag not in err
    argv = ["robots", "--connect", free_endpoint(), "--resume", str(d), "--robots", "2"]
    argv += ["--swarm-id", "s9", "--scenario", "maze"]
    assert main(argv) == 1
    err = capsys.readouterr().err
    for note in [
        "robots r0,r1 (the run has r3)",
        "--swarm-id s9 (the run has s0)",
        "--scenario maze (the run has arena)",
    ]:
        assert note in err


@pytest.mark.parametrize(
    ("flag", "value"), [("--id", "a/b"), ("--swarm-id", "s 1"), ("--swarm-id", "*")]
)
def test_teach_refuses_a_bad_id_before_it_connects(capsys, flag, value):
    ids = {"--id": "alice", "--swarm-id": "s0", flag: value}
    argv = ["teach", "--connect", free_endpoint(), "--rerun", "none"]
    argv += [x for k, v in ids.items() for x in (k, v)]
    assert main(argv) == 2  # bad input (2), not an unreachable hub (1)
    assert f"{flag} must match [A-Za-z0-9_-]{{1,64}}, got {value!r}" in capsys.readouterr().err


@pytest.mark.timeout(60)
def test_run_resume_names_an_out_it_ignores(tmp_path, capsys):
    d = _shard(tmp_path)
    other = tmp_path / "elsewhere"
    argv = ["run", "--resume", str(d), "--connect", free_endpoint(), "--rerun", "none"]
    assert main([*argv, "--out", str(other)]) == 1  # nobody listens
    assert f"--out {other} (the run's directory is {d})" in capsys.readouterr().err
    assert not other.exists()
    assert main([*argv, "--out", str(d)]) == 1  # the run's own directory is not ignored
    assert "ignored" not in capsys.readouterr().err


def test_learn_refuses_an_out_that_is_a_file_before_it_learns(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("not a run directory")
    argv = ["learn", "maze", "--queries", "1", "--rerun", "none", "--out", str(f)]
    assert main(argv) == 2  # bad input, refused up front (it was exit 1 after the whole run)
    assert f"--out must be a directory, got the file {str(f)!r}" in capsys.readouterr().err
    assert f.read_text() == "not a run directory"


@pytest.mark.parametrize(
    "argv",
    [
        ["learn", "maze"],
        ["run", "maze"],
        ["robots", "--connect", "tcp/127.0.0.1:1", "--out", "x"],
        ["teach", "--id", "t1", "--simulated", "expert", "--scenario", "maze"],
    ],
)
def test_repeated_key_value_flags_merge_and_a_key_given_twice_is_refused(argv, capsys):
    from swarm.cli import build_parser

    parser = build_parser()
    args = parser.parse_args([*argv, "--set", "horizon=50", "--set", "camera=true,n_ir=4"])
    assert args.set == {"horizon": 50, "camera": True, "n_ir": 4}
    if argv[0] != "teach":
        args = parser.parse_args(
            [*argv, "--learner-params", "C=100", "--learner-params", "sigma0=0.3"]
        )
        assert args.learner_params == {"C": 100, "sigma0": 0.3}
        args = parser.parse_args(
            [*argv, "--deploy-params", "sigma=1", "--deploy-params", "every=2"]
        )
        assert args.deploy_params == {"sigma": 1, "every": 2}
    for flags, message in (
        (
            ["--set", "horizon=50", "--set", "horizon=60"],
            "--set: horizon given twice (50, then 60)",
        ),
        (["--set", "horizon=50,horizon=60"], "horizon given twice, in 'horizon=50,horizon=60'"),
    ):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args([*argv, *flags])
        assert exc.value.code == 2 and message in capsys.readouterr().err
    # the parsers' defaults are not shared between parses
    assert parser.parse_args(argv).set in ({}, None)


def test_a_bare_item_after_a_key_value_hints_at_brackets(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["learn", "maze", "--safe-deploy", "--deploy-params", "fractions=1,0.5"])
    assert exc.value.code == 2
    assert "(a list in brackets: k=[1,0.5]), got '0.5'" in capsys.readouterr().err


def test_an_out_directory_that_cannot_be_made_is_named_before_any_work(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    for argv, message in (
        (["learn", "maze", "--out", str(afile / "sub")], "that can be created, got"),
        (["learn", "maze", "--out", "/proc/nope"], "that can be created, got '/proc/nope'"),
        (["plot", str(tmp_path), "--out", str(afile)], "must be a directory, got the file"),
        (["run", "maze", "--out", str(afile / "sub")], "that can be created, got"),
        (["robots", "--connect", "tcp/127.0.0.1:1", "--out", "/proc/nope"], "got '/proc/nope'"),
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "--out must be a directory" in err and message in err, err
    # a directory that can be made is checked without leaving it behind
    from swarm.cli_args import check_out_dir

    assert check_out_dir(tmp_path / "a" / "b" / "c") == tmp_path / "a" / "b" / "c"
    assert check_out_dir(tmp_path / "a" / "b" / "..")  # normalized: "a"
    # nor does a chain that fails partway (a name too long for the file system)
    with pytest.raises(ValueError, match="that can be created"):
        check_out_dir(tmp_path / "x" / "y" / ("z" * 300))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
