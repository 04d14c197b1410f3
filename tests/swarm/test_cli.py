from __future__ import annotations

import json

import pytest

from swarm.cli import main


def test_scenarios_lists_one_line_each(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in lines] == ["arena", "docking", "maze", "swarm"]


def test_demo_json_and_run_dir(capsys, tmp_path):
    assert (
        main(
            [
                "demo",
                "swarm",
                "--robots",
                "12",
                "--steps",
                "30",
                "--seed",
                "3",
                "--json",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["robots"] == 12 and out["steps"] == 30 and out["seed"] == 3
    assert set(out["utilities"]) == {"coverage", "aggregation"}
    run = tmp_path / out["run_dir"].split("/")[-1]
    assert json.loads((run / "summary.json").read_text())["utilities"] == out["utilities"]
    assert (run / "frame.png").stat().st_size > 1000
    # same seed, same summary
    assert main(["demo", "swarm", "--robots", "12", "--steps", "30", "--seed", "3", "--json"]) == 0
    again = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert again["utilities"] == out["utilities"]


def test_demo_unknown_scenario_lists_names(capsys):
    assert main(["demo", "mazee"]) == 2
    assert "expected one of ['arena', 'docking', 'maze', 'swarm']" in capsys.readouterr().err


def test_demo_takes_scenario_overrides(capsys):
    assert main(["demo", "maze", "--set", "horizon=25,corridors=2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["steps"] == 25  # the overridden horizon is the default length
    assert main(["demo", "maze", "--set", "corridors=2.5"]) == 2
    assert "option 'corridors' of scenario 'maze' expects an integer" in capsys.readouterr().err


def test_demo_bad_robot_count():
    with pytest.raises(SystemExit) as exc:
        main(["demo", "maze", "--robots", "0"])
    assert exc.value.code == 2


def test_demo_and_learn_write_recordings_and_plots(tmp_path, capsys):
    from rerun.chunk import RrdReader

    assert (
        main(["demo", "arena", "--steps", "20", "--out", str(tmp_path / "d"), "--rerun-every", "2"])
        == 0
    )
    (run,) = (tmp_path / "d").iterdir()
    paths = {c.entity_path for c in RrdReader(run / "recording.rrd").stream().to_chunks()}
    assert any(p.startswith("/world") for p in paths)
    out = tmp_path / "l"
    assert (
        main(
            [
                "learn",
                "maze",
                "--learner",
                "random",
                "--teacher",
                "delta=0.1",
                "--queries",
                "3",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert (out / "recording.rrd").stat().st_size > 0
    metrics = (out / "metrics.csv").read_text()
    capsys.readouterr()
    # a second run into the same directory is refused before any work: nothing is overwritten
    again = ["learn", "maze", "--learner", "random", "--queries", "2", "--out", str(out)]
    assert main(again) == 2
    assert "already holds a run's metrics.csv: choose another --out" in capsys.readouterr().err
    assert (out / "metrics.csv").read_text() == metrics
    assert sorted(p.name for p in out.iterdir()) == [
        "learning_curve.png",
        "metrics.csv",
        "recording.rrd",
    ]
    assert main(["plot", str(out), "--out", str(tmp_path / "plots")]) == 0
    assert (tmp_path / "plots" / "learning_curve.png").exists()
    capsys.readouterr()
    assert main(["view", str(tmp_path / "nowhere")]) == 2
    assert "no recording at" in capsys.readouterr().err
    assert main(["demo", "maze", "--steps", "2", "--rerun", "bogus"]) == 2


def test_learn_takes_learner_params_scenario_overrides_and_the_occupancy_blur(capsys):
    import scenarios
    from swarm.learners.harness import learn

    argv = ["learn", "maze", "--learner", "april", "--queries", "2", "--descriptor", "occupancy"]
    argv += ["--occupancy-smooth", "2", "--learner-params", "C=100,popsize=4,generations=1"]
    assert main([*argv, "--set", "horizon=40", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    # the same run through the harness, the options given directly
    same = dict(learner_params={"C": 100, "popsize": 4, "generations": 1}, descriptor="occupancy")
    maze = scenarios.get("maze", horizon=40)
    ref = learn(maze, "april", "oracle", 2, 0, occupancy_smooth=2.0, **same)
    assert out["true_utility"] == ref.true_utility
    plain = learn(maze, "april", "oracle", 2, 0, **same)
    # the blur changed the model (the first estimate is undefined: no model yet)
    assert out["estimated_utility"][1] == pytest.approx(ref.estimated_utility[1])
    assert out["estimated_utility"][1] != pytest.approx(plain.estimated_utility[1])


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--learner-params", "bogus=1"], "bad hyperparameters for learner 'april'"),
        # checked before any rollout, not when the model is first fitted
        (["--learner-params", "C=abc"], "C must be a finite number > 0, got 'abc'"),
        (["--learner-params", "C=-5"], "C must be a finite number > 0, got -5"),
        (["--learner", "novelty", "--learner-params", "k=0"], "k must be an integer >= 1"),
        (["--learner", "expert-only", "--learner-params", "sigma0=true"], "sigma0 must be"),
        (["--set", "horizon=-1"], "horizon must be an integer >= 1, got -1"),
    ],
)
def test_learn_refuses_bad_params_and_overrides(capsys, extra, message):
    assert main(["learn", "maze", "--queries", "1", *extra]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("command", "shown"),
    [
        (
            ["learn"],
            [
                "--teacher TEACHER     teacher spec (see above) (default: oracle)",
                "\nbpref-stochastic or its alias bpref-noisy, bpref-mistake,",  # its own lines
            ],
        ),
        (["run"], ["scenario name (default: arena)", "number of robots (default: 4)"]),
        (["plot"], ["(default: plots)"]),
    ],
)
def test_help_names_the_defaults(capsys, command, shown):
    with pytest.raises(SystemExit) as exc:
        main([*command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for text in shown:
        assert text in out
    for nothing in ("None", "False", "{}", "[]", "''"):
        assert f"(default: {nothing})" not in out


def test_the_defaults_formatter_adds_a_default_once_and_never_an_empty_one():
    import argparse

    from swarm.cli_args import DefaultsHelpFormatter

    p = argparse.ArgumentParser(prog="x", formatter_class=DefaultsHelpFormatter)
    p.add_argument("--n", type=int, default=3, help="count")
    p.add_argument("--m", type=int, default=5, help="count (at most %(default)s)")
    p.add_argument("--opts", default={}, help="options")
    p.add_argument("--flag", action="store_true", help="a switch")
    p.add_argument("--name", default=None, help="a name")
    text = " ".join(p.format_help().split())
    assert "count (default: 3)" in text
    assert "count (at most 5)" in text and "(at most 5) (default" not in text
    for bare in ("options", "a switch", "a name"):
        assert f"{bare} (default" not in text


def test_learn_with_a_safe_deployment_reports_it_in_its_json(tmp_path, capsys):
    argv = ["learn", "arena", "--queries", "2", "--set", "horizon=30", "--json"]
    argv += ["--learner-params", "popsize=4,generations=1", "--safe-deploy"]
    argv += ["--rerun", "save", str(tmp_path / "r.rrd")]
    assert main([*argv, "--deploy-params", "episodes=20,steps=3,bound=t"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["deploy_params"]["episodes"] == 20 and out["deploy_params"]["bound"] == "t"
    assert [r["query"] for r in out["deploy_records"]] == [1, 2]
    assert len(out["deployed_true_utility"]) == 2
    # the recording has the deployed controller's hidden utility after each query
    from rerun.chunk import RrdReader

    logged = [
        v[0]
        for c in RrdReader(tmp_path / "r.rrd").stream().to_chunks()
        if not c.is_static and c.entity_path == "/learning/deployed_utility/robot_0"
        for v in c.to_record_batch().to_pydict()["Scalars:scalars"]
    ]
    assert logged == pytest.approx(out["deployed_true_utility"])


def test_learn_with_weight_noise_deploys_on_the_blurred_occupancy_histogram(capsys):
    argv = ["learn", "arena", "--queries", "2", "--set", "horizon=30", "--json"]
    argv += ["--learner-params", "popsize=4,generations=1", "--safe-deploy"]
    argv += ["--descriptor", "occupancy", "--occupancy-smooth", "1"]
    assert main([*argv, "--deploy-params", "noise=parameter,episodes=20,bound=t"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["deploy_params"]["noise"] == "parameter"
    assert [r["query"] for r in out["deploy_records"]] == [1, 2]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--deploy-params", "episodes=20"], "--deploy-params needs --safe-deploy"),
        (["--safe-deploy", "--descriptor", "occupancy"], "needs the sensorimotor descriptor"),
        (
            ["--safe-deploy", "--descriptor", "parametric", "--deploy-params", "noise=parameter"],
            "noise=parameter needs a histogram descriptor",
        ),
        (["--safe-deploy", "--deploy-params", "noise=params"], "noise must be one of"),
        (["--safe-deploy", "--deploy-params", "bogus=1"], "unknown deployment parameter(s)"),
        (["--safe-deploy", "--deploy-params", "sigma=0"], "sigma must be a finite number > 0"),
        (["--safe-deploy", "--learner", "novelty"], "'novelty' has no utility model"),
    ],
)
def test_learn_refuses_a_deployment_it_cannot_run(capsys, extra, message):
    assert main(["learn", "arena", "--queries", "1", *extra]) == 2
    assert message in capsys.readouterr().err
