from __future__ import annotations

import importlib
import pkgutil
import re
from dataclasses import dataclass

import pytest

import scenarios
from scenarios.base import Scenario


def test_every_scenario_module_is_registered():
    modules = {
        m.name
        for m in pkgutil.iter_modules(scenarios.__path__)
        if not m.ispkg and m.name not in {"base", "geodesic"}
    }
    assert {f"scenarios.{m}" for m in modules} == set(scenarios.SCENARIO_MODULES)
    for module in scenarios.SCENARIO_MODULES:
        mod = importlib.import_module(module)
        registered = [
            v
            for v in vars(mod).values()
            if isinstance(v, type) and issubclass(v, Scenario) and v.__module__ == module
        ]
        assert len(registered) == 1
        assert registered[0].name in scenarios.names()


def test_names_and_describe():
    assert scenarios.names() == ["arena", "docking", "maze", "swarm"]
    assert all(scenarios.describe().values())


def test_unknown_name_lists_valid_ones():
    with pytest.raises(
        ValueError, match=re.escape("unknown scenario 'mzae'; expected one of ['arena'")
    ):
        scenarios.get("mzae")


def test_unknown_option_is_an_error():
    with pytest.raises(
        ValueError, match=re.escape("unknown option(s) ['n_robtos'] for scenario 'maze'")
    ):
        scenarios.get("maze", n_robtos=2)


def test_overrides_apply_and_validate():
    assert scenarios.get("maze", horizon=123).horizon == 123
    with pytest.raises(ValueError, match=re.escape("n_robots must be an integer >= 1, got 0")):
        scenarios.get("arena", n_robots=0)
    with pytest.raises(ValueError, match="unknown utility 'speed'"):
        scenarios.get("swarm", utility_name="speed")


@pytest.mark.parametrize("bad", [0.0, -1.0, float("inf"), float("nan")])
def test_camera_range_must_be_positive_and_finite(bad):
    # inf used to make the copies' spacing inf and every wall and robot position NaN; 0 and
    # negative ranges silently blinded the camera
    with pytest.raises(
        ValueError,
        match=re.escape(f"camera_range must be a positive finite length in metres, got {bad!r}"),
    ):
        scenarios.get("docking", camera_range=bad)
    assert scenarios.get("docking", camera_range=2).camera_range == 2.0


@pytest.mark.parametrize("bad", [(0.5, 1.0), (-0.2, 0.5), (0.5, float("nan"))])
def test_docking_target_must_fit_in_the_arena(bad):
    # (0.5, 1.0) put the static robot half into the wall and (-0.2, 0.5) outside the arena:
    # docking could never happen, without an error
    with pytest.raises(ValueError, match=re.escape("target must be a point (x, y) whose static")):
        scenarios.get("docking", target=bad)
    assert scenarios.get("docking", target=(0.035, 0.965)).target == (0.035, 0.965)


def test_arena_zones_may_not_overlap():
    # zone_side 0.4 on the 1 m arena put the centre zone [0.3, 0.7] over the corner zones
    # [0, 0.4]: the zone sensor reported one zone where the utility counted two
    with pytest.raises(ValueError, match=re.escape("zone_side must be in (0, side/3]")):
        scenarios.get("arena", zone_side=0.4)
    z = scenarios.get("arena", zone_side=1 / 3).zones()  # the largest: zones touch, no overlap
    for i in range(5):
        for j in range(i):
            w = min(z[i, 2], z[j, 2]) - max(z[i, 0], z[j, 0])
            h = min(z[i, 3], z[j, 3]) - max(z[i, 1], z[j, 1])
            assert w <= 1e-12 or h <= 1e-12, (i, j)


@pytest.mark.parametrize(
    ("option", "bad"),
    [("cell", 0.0), ("cell", -0.1), ("cell", float("nan")), ("area_per_robot", -1.0)]
    + [("area_per_robot", float("inf"))],
)
def test_swarm_sizes_must_be_positive_and_finite(option, bad):
    # cell=0 divided by zero in the coverage, cell=-0.1 gave a silently wrong coverage, a
    # negative area a "math domain error" and an infinite one a huge allocation
    with pytest.raises(
        ValueError, match=re.escape(f"{option} must be a positive finite number, got {bad!r}")
    ):
        scenarios.get("swarm", **{option: bad})


def test_duplicate_registration_is_refused():
    @dataclass(frozen=True)
    class FakeMaze(Scenario):
        name = "maze"

        def bounds(self):
            return (0.0, 0.0, 1.0, 1.0)

    with pytest.raises(ValueError, match="already registered"):
        scenarios.register(FakeMaze)


def test_overrides_are_converted_where_lossless():
    import numpy as np

    maze = scenarios.get("maze", dt=1, horizon=np.int64(30), camera=np.bool_(True))
    assert type(maze.dt) is float and maze.dt == 1.0  # an int for a float field
    assert type(maze.horizon) is int and maze.horizon == 30
    assert maze.camera is True
    assert scenarios.get("maze", dt=np.float32(0.25)).dt == 0.25
    dock = scenarios.get("docking", target=[0.5, 0.9])
    assert dock.target == (0.5, 0.9) and type(dock.target) is tuple  # a list for a tuple field
    assert scenarios.get("docking", target=np.array([0.25, 0.75])).target == (0.25, 0.75)


@pytest.mark.parametrize(
    ("name", "option", "message"),
    [
        ("maze", {"landmarks": 3}, "option 'landmarks' of scenario 'maze' expects a string, got 3"),
        ("maze", {"dt": True}, "option 'dt' of scenario 'maze' expects a number, got True"),
        ("maze", {"dt": 10**400}, "expects a number within the floats, got 1000"),
        ("maze", {"zone_sensor": "off"}, "option 'zone_sensor' of scenario 'maze' expects true"),
        ("docking", {"target": [0.5]}, "option 'target' of scenario 'docking' expects 2 numbers"),
        ("docking", {"target": [0.5, "x"]}, "expects 2 numbers, got [0.5, 'x'] (list)"),
        ("docking", {"target": 0.5}, "expects 2 numbers, e.g. [1, 2], got 0.5 (float)"),
    ],
)
def test_overrides_of_the_wrong_type_are_refused(name, option, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        scenarios.get(name, **option)


def test_a_plugin_scenario_whose_annotations_do_not_resolve_is_still_overridable(tmp_path):
    import sys

    (tmp_path / "lab_scenario.py").write_text(
        "from __future__ import annotations\n"
        "from dataclasses import dataclass\n"
        "from typing import TYPE_CHECKING\n"
        "from scenarios.base import Scenario\n"
        "if TYPE_CHECKING:\n"
        "    from decimal import Decimal\n"
        "@dataclass(frozen=True)\n"
        "class Lab(Scenario):\n"
        "    name = 'lab-unresolved'\n"
        "    width: float = 1.0\n"
        "    note: Decimal | None = None\n"
        "    def bounds(self):\n"
        "        return (0.0, 0.0, self.width, 1.0)\n"
    )
    sys.path.insert(0, str(tmp_path))
    try:
        lab = importlib.import_module("lab_scenario").Lab()
        assert lab.replace(n_robots=2, width=2).width == 2.0  # the plain fields still checked
        assert lab.replace(note="anything").note == "anything"  # its other fields unchecked
        with pytest.raises(ValueError, match=re.escape("option 'width' of scenario")):
            lab.replace(width="wide")
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("lab_scenario", None)
