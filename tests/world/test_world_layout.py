"""The in-scene layout has one home: SceneLayout's defaults, which the config registers as the
`layout:` block (pipeline.yaml holds no copy), and the library's defaults (the simulator, the
in-scene cameras, the robot's start) follow it."""
import math

import numpy as np
import pytest
import yaml

from aina_pipe.world.layout import SceneLayout
from conftest import REPO

LAYOUT_READERS = ("simulate", "replay", "evaluate")  # the stages whose scenes stand where the layout says


def test_every_layout_override_reaches_simulate_replay_and_evaluate():
    """Each field overridden on the command line arrives, as given, in every stage that builds the
    in-scene world (and in the simulator's SceneLayout); the defaults come from the class alone."""
    from aina_pipe.engine.config import compose_config

    assert "layout" not in yaml.safe_load((REPO / "pipeline.yaml").read_text())  # no second copy
    stages = compose_config(REPO, ["task=toaster"])["stages"]
    for stage in LAYOUT_READERS:
        assert SceneLayout.of(stages[stage]["params"]["layout"]) == SceneLayout(), stage
    moved = {"base_height": 0.9, "table_height": -0.05, "table_center_xy": [0.5, 0.12], "scene_yaw": 0.3}
    for field, value in moved.items():
        text = f"[{value[0]},{value[1]}]" if isinstance(value, list) else str(value)
        stages = compose_config(REPO, ["task=toaster", f"layout.{field}={text}"])["stages"]
        expected = SceneLayout.of({field: value})
        for stage in LAYOUT_READERS:
            got = stages[stage]["params"]["layout"]
            assert got[field] == pytest.approx(value) and SceneLayout.of(got) == expected, (stage, field)


def test_an_unknown_or_bad_layout_override_is_one_line_naming_it():
    from aina_pipe.engine.config import ConfigError, compose_config

    with pytest.raises(ConfigError, match=r"unknown parameter layout.base_hieght \(its fields: base_height"):
        compose_config(REPO, ["layout.base_hieght=1"])
    with pytest.raises(ConfigError, match="layout.base_height must be a finite number"):
        compose_config(REPO, ["layout.base_height=high"])


def test_the_in_scene_cameras_default_to_the_layouts_table():
    from aina_pipe.sim.rgbd_camera import make_table_rgbd_pair

    layout = SceneLayout()
    for default, explicit in zip(make_table_rgbd_pair(), make_table_rgbd_pair(layout.table_center_base)):
        np.testing.assert_array_equal(default.T_base_camera, explicit.T_base_camera)
    assert layout.table_center_base == (0.55, 0.0, 0.0)


def test_layout_round_trips_through_its_json_form_and_names_bad_fields():
    layout = SceneLayout(base_height=1.0, table_center_xy=[0.5, 0.1])
    assert layout.table_center_xy == (0.5, 0.1)
    assert SceneLayout.of(layout.as_dict()) == layout
    assert layout.T_world_base[2, 3] == 1.0 and SceneLayout().scene_yaw == -math.pi / 2
    with pytest.raises(ValueError, match=r"layout: unknown key\(s\) height"):
        SceneLayout.of({"height": 1.0})
    with pytest.raises(ValueError, match="layout.table_height must be a finite number"):
        SceneLayout(table_height="high")
    with pytest.raises(ValueError, match=r"layout.table_center_xy must be 2 numbers"):
        SceneLayout(table_center_xy=(0.5,))


def test_a_layout_class_that_is_not_one_is_a_one_line_error(tmp_path):
    from aina_pipe.engine.config import ConfigError, compose_config
    from conftest import repo_project

    root = repo_project(tmp_path / "p", "toaster", (REPO / "data_registry" / "toaster.yaml").read_text())
    text = (root / "pipeline.yaml").read_text()
    (root / "pipeline.yaml").write_text(text.replace("aina_pipe.world.layout:SceneLayout", "aina_pipe.world.layout:math"))
    with pytest.raises(ConfigError, match=r"pipeline.yaml: layout_class: 'aina_pipe.world.layout:math' is not a dataclass"):
        compose_config(root, ["task=toaster"])
