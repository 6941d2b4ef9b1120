"""The evaluate stage's bad inputs and the ablation report's shape (the rollouts themselves are
tested in test_evaluation.py)."""
import numpy as np
import pytest

from aina_pipe.evaluation.ablation import PAPER, VARIANT_ROWS, ablation_markdown
from stages.augment import VARIANTS
from conftest import stage_params
from stages.evaluate import evaluate
from stereo_fixtures import FakeEntry

from aina_pipe.engine.config import ConfigError


def _evaluate(task, train, **values):
    """The evaluate stage on the params `aina run` gives it, ``values`` over them."""
    inputs = {k: values.pop(k) for k in ("scene_segment", "scene_hand", "scene") if k in values}
    return evaluate(task=task, train=train, out=None, **inputs, **stage_params("evaluate", **values))


def test_unavailable_observation_and_missing_success_criterion_are_clear_errors():
    train = FakeEntry({}, {"variant": "aina"})
    toaster = {"name": "toaster", "success": "lever down"}
    with pytest.raises(ConfigError, match="evaluate.obs='lidar': must be one of 'oracle', 'oracle_surface'"):
        _evaluate(toaster, train, obs="lidar")
    with pytest.raises(ValueError, match="obs=perception names the objects by the in-scene demo's segmentation"):
        _evaluate(toaster, train, obs="perception", scene_segment={}, start="above_table", hand_orientation_cost=0.0)
    with pytest.raises(ValueError, match="start=demo needs the training set"):
        _evaluate(toaster, train, obs="oracle")
    with pytest.raises(ConfigError, match="evaluate.start='home': must be one of 'demo', 'above_table'"):
        _evaluate(toaster, train, obs="oracle", start="home")
    with pytest.raises(ConfigError, match=r"evaluate.push_m=-1.0: must be >= 0"):
        _evaluate(toaster, train, obs="oracle", start="above_table", push_m=-1.0)
    with pytest.raises(ValueError, match="toaster: evaluate.hand_orientation_cost needs the in-scene demo's retarget"):
        _evaluate(toaster, train, obs="oracle", start="above_table")
    with pytest.raises(ValueError, match="wiping: the registry gives no success criterion"):
        _evaluate({"name": "wiping"}, train)
    import numpy as np

    scene_hand = {"scene-000": FakeEntry({"fingertips": np.zeros((2, 5, 3)), "T_frame_hand": np.stack([np.eye(4)] * 2)},
                                         {"contact_map": {"index": "index"}})}
    with pytest.raises(ValueError, match="follows_object needs the in-scene demo's unproject entry"):
        _evaluate(toaster, train, obs="oracle", hand_orientation_cost=0.05, hand_orientation_follows_object=True,
                  scene_hand=scene_hand, scene={}, start="above_table")


def test_ablation_rows_are_the_paper_table_and_every_variant():
    assert [v for v, _ in VARIANT_ROWS] == list(VARIANTS)
    report = {"task": "toaster", "overrides": ["preset=quick"], "rows": [
        {"variant": "aina", "row": "AINA", "paper": PAPER["toaster"]["aina"], "successes": 7, "n": 10, "rate": 0.7,
         "wilson_95": [0.4, 0.9], "val_ade_cm": 8.2, "progress_mean": 0.615},
        {"variant": "wild_only", "row": "In-The-Wild Only", "paper": 0.0, "error": "train[toaster]: boom"}]}
    md = ablation_markdown(report)
    assert "| AINA | 7/10 (70%) | [40%, 90%] | 0.61 | 8.2 | 86% |" in md
    assert "| In-The-Wild Only | failed: train[toaster]: boom | | | | 0% |" in md


def test_the_contact_push_can_be_set_per_task():
    from stages.evaluate import rollout_config

    import inspect

    accepted = inspect.signature(rollout_config).parameters
    kw = {k: v for k, v in stage_params("evaluate", obs="oracle", horizon_s=1.0, push_m=0.02, start="above_table",
                                        hand_orientation_cost=0.0, push_m_by_task={"toy": 0.0}).items()
          if k in accepted}
    assert rollout_config({"name": "toy", "success": "in the bowl"}, **kw).push_m == 0.0
    assert rollout_config({"name": "toaster", "success": "lever down"}, **kw).push_m == 0.02


def test_the_grasp_threshold_can_be_set_per_task():
    from stages.evaluate import rollout_config

    import inspect

    accepted = inspect.signature(rollout_config).parameters
    kw = {k: v for k, v in stage_params("evaluate", obs="oracle", horizon_s=1.0, start="above_table",
                                        hand_orientation_cost=0.0).items() if k in accepted}
    assert kw["grasp_threshold_m_by_task"] == {"toy": 0.07}  # the default: the toy's grips are 5.8-7.5 cm wide
    assert rollout_config({"name": "toy", "success": "in the bowl"}, **kw).grasp_threshold_m == 0.07
    assert rollout_config({"name": "drawer", "success": "open"}, **kw).grasp_threshold_m == kw["grasp_threshold_m"]
    with pytest.raises(ConfigError, match=r"evaluate.grasp_threshold_m_by_task=\{'toy': -0.01\}: each value must be > 0"):
        stage_params("evaluate", grasp_threshold_m_by_task={"toy": -0.01})


def _rollout_kwargs(**values) -> dict:
    """rollout_config's keywords as the evaluate stage gets them (composed like `aina run`)."""
    import inspect

    from stages.evaluate import rollout_config

    accepted = inspect.signature(rollout_config).parameters
    composed = stage_params("evaluate", obs="oracle", horizon_s=1.0, start="above_table", hand_orientation_cost=0.0)
    return {k: v for k, v in composed.items() if k in accepted and k not in values}


def test_a_bad_grasp_closure_is_one_line_naming_the_task():
    from stages.evaluate import rollout_config

    kw = _rollout_kwargs(grasp_closure=None)
    with pytest.raises(ValueError, match="toy: bad rollout parameter: grasp_closure must be one of"):
        rollout_config({"name": "toy", "success": "in the bowl"}, grasp_closure="magnet", **kw)
    with pytest.raises(ValueError, match="toy: bad rollout parameter: closure_reach_m must be > 0"):
        rollout_config({"name": "toy", "success": "in the bowl"}, grasp_closure="object", **{**kw, "closure_reach_m": 0.0})
    # without a training set nothing says which prompt is picked: the threshold heuristic closes the hand
    assert rollout_config({"name": "toy", "success": "in the bowl"}, grasp_closure="object", **kw).grasp_prompt is None


def test_the_stage_draws_each_episodes_progress_next_to_its_report(tmp_path):
    import torch

    from aina_pipe.policy.io import save_policy
    from aina_pipe.policy.model import Normalizer, PointPolicy, PolicyPreset
    from stereo_fixtures import run_stage

    torch.manual_seed(0)
    preset = PolicyPreset(name="tiny", n_points=40, vn_channels=8, width=32, layers=1, heads=2, ff_width=64,
                          dropout=0.0, head_hidden=32, object_tokens=16, batch_size=8, lr=3e-3, epochs=1)
    normalizer = Normalizer(torch.zeros(3), torch.ones(3) * 0.1)
    save_policy(tmp_path / "train" / "policy" / "policy.safetensors", PointPolicy(preset).state_dict(),
                normalizer.state(), preset)

    class Train(FakeEntry):
        def files(self, name):
            return tmp_path / "train" / name

    # held-out contacts 1 cm high in the first two frames of the plan, 5 cm in the third
    errors = np.array([[0.0, 0.0, 0.01], [0.0, 0.0, 0.01], [0.0, 0.0, 0.05]], np.float32)
    train = Train({"val_contact_errors": errors, "val_contact_frames": np.array([0, 1, 2])}, {"variant": "aina"})
    _, attrs = run_stage(evaluate, tmp_path / "entry", task={"name": "toaster", "success": "lever down"},
                         train=train, obs="oracle", start="above_table", episodes=2, execute_steps=2,
                         horizon_s=0.3, videos=0, rerun_episodes=0, jobs=1, hand_orientation_cost=0.0)
    report = tmp_path / "entry" / "report"
    assert "(progress.png)" in (report / "results.md").read_text()
    executed = attrs["executed_contact_error"]  # the chunk the robot executes: the first 2 frames
    assert executed["contacts"] == 2 and np.allclose(executed["bias_cm"], [0, 0, 1], atol=1e-5)
    assert "median error 1.0 cm" in (report / "results.md").read_text()
    from PIL import Image

    with Image.open(report / "progress.png") as image:
        assert image.format == "PNG" and image.size[0] > 600


def test_the_layout_block_reaches_the_evaluated_scene():
    """`layout.base_height=…` on the command line moves the robot in simulate's, replay's and
    evaluate's worlds alike: the evaluated robot stands that high, the table stays at the layout's
    height in its base frame."""
    import inspect

    import numpy as np

    from aina_pipe.engine.config import compose_config
    from aina_pipe.evaluation.rollout import RobotScene, episode_rngs
    from conftest import REPO
    from stages.evaluate import rollout_config

    stages = compose_config(REPO, ["task=toaster", "layout.base_height=1.1"])["stages"]
    for stage in ("simulate", "replay", "evaluate"):
        assert stages[stage]["params"]["layout"]["base_height"] == 1.1, stage
    params = stages["evaluate"]["params"]
    accepted = inspect.signature(rollout_config).parameters
    cfg = rollout_config({"name": "toaster", "success": "lever down"},
                         **{**{k: v for k, v in params.items() if k in accepted}, "start": "above_table",
                            "hand_orientation_cost": 0.0})
    sim = RobotScene("toaster", episode_rngs("toaster", 0)["scene"], cfg)
    base = sim.model.body("base_link").id
    assert sim.data.xpos[base][2] == pytest.approx(1.1)
    table_z = np.min(sim.object_points_base()[:, 2])
    assert table_z == pytest.approx(params["layout"]["table_height"], abs=0.01)


def test_a_bad_layout_is_a_one_line_error():
    from stages.evaluate import rollout_config

    kw = _rollout_kwargs(layout=None)
    with pytest.raises(ValueError, match="toaster: bad rollout parameter: layout: unknown key.*base_hieght"):
        rollout_config({"name": "toaster", "success": "lever down"}, layout={"base_hieght": 1.0}, **kw)
