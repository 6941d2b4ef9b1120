"""The in-scene layout has one home: SceneLayout's defaults are pipeline.yaml's `layout:` block,
and the library's defaults (the simulator, the in-scene cameras, the robot's start) follow it."""
import math

import numpy as np
import pytest
import yaml

from aina_pipe.world.layout import SceneLayout
from conftest import REPO


def test_the_pipelines_layout_block_is_scene_layouts_defaults():
    block = yaml.safe_load((REPO / "pipeline.yaml").read_text())["layout"]
    assert SceneLayout.of(block) == SceneLayout()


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
