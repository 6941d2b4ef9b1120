"""Every stage's parameters have one home, its params class (aina_pipe/params): pipeline.yaml
names it, composing the config fills and checks the params from it, the stage functions and the
library take no default of their own, and `aina params STAGE` shows them."""
import ast
import json
from dataclasses import fields
from pathlib import Path

import pytest
import yaml
from conftest import REPO, repo_project, stage_params

from aina_pipe import cli
from aina_pipe.engine.config import ConfigError, compose_config
from aina_pipe.engine.plan import unkeyed_params
from aina_pipe.params import ParamError, field_docs, load_class
from aina_pipe.params.rollout import EvaluateParams, ReplayParams
from aina_pipe.params.segment import SegmentParams
from aina_pipe.params.track import TrackParams
from aina_pipe.params.unproject import UnprojectParams

PIPELINE = yaml.safe_load((REPO / "pipeline.yaml").read_text())


def _stage_function(fn: str) -> ast.FunctionDef:
    module, name = fn.split(":")
    tree = ast.parse((REPO / (module.replace(".", "/") + ".py")).read_text())
    return next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == name)


@pytest.mark.parametrize("stage", list(PIPELINE["stages"]))
def test_each_stage_takes_exactly_its_params_class_fields_without_defaults(stage):
    body = PIPELINE["stages"][stage]
    cls = load_class(body["params_class"])
    fn = _stage_function(body["fn"])
    assert [a.arg for a in fn.args.kwonlyargs] and all(d is None for d in fn.args.kw_defaults), stage
    assert {a.arg for a in fn.args.kwonlyargs} == {f.name for f in fields(cls)}
    docs = field_docs(cls)
    assert not [f.name for f in fields(cls) if not docs.get(f.name)], "every parameter has a help comment"


def test_pipeline_yaml_holds_links_not_copies_of_defaults():
    """What pipeline.yaml still sets under params is a link to another value (${…}) or a value the
    class does not default to."""
    for stage, body in PIPELINE["stages"].items():
        defaults = load_class(body["params_class"]).defaults()
        for param, value in (body.get("params") or {}).items():
            assert "${" in json.dumps(value) or value != defaults[param], f"{stage}.{param} repeats its default"


def test_composing_fills_every_param_from_the_class_and_links_the_closed_loop_perception():
    cfg = compose_config(REPO, ["task=toaster"])["stages"]
    assert cfg["segment"]["params"] == SegmentParams.defaults()
    assert cfg["evaluate"]["params"]["execute_steps"] == 10 == cfg["replay"]["params"]["execute_steps"]
    assert cfg["evaluate"]["params"]["perception"] == {"segment": SegmentParams.defaults(),
                                                       "track": TrackParams.defaults(),
                                                       "unproject": UnprojectParams.defaults()}
    changed = compose_config(REPO, ["task=toaster", "segment.grow_px=30", "track.window_px=31",
                                    "+evaluate.push_m_by_task.drawer=0.01", "ingest.rate_hz=5",
                                    "retarget.contact_radius_m=0.025"])["stages"]
    for stage in ("align", "evaluate", "replay"):  # what counts as contact is the retarget stage's
        assert changed[stage]["params"]["contact_radius_m"] == 0.025
    for stage in ("evaluate", "replay"):  # a segment / track change reaches the robot
        assert changed[stage]["params"]["perception"]["segment"]["grow_px"] == 30
        assert changed[stage]["params"]["perception"]["track"]["window_px"] == 31
    assert changed["replay"]["params"]["push_m_by_task"] == {"toy": 0.0, "drawer": 0.01}  # added to the default
    assert changed["ingest"]["params"]["rate_hz"] == 5.0 and isinstance(changed["ingest"]["params"]["rate_hz"], float)


@pytest.mark.parametrize("override, message", [
    ("segment.grow_px=abc", "wrong parameter type: segment.grow_px='abc': expected int"),
    ("segment.grow_px=-3", "segment.grow_px=-3: must be >= 0"),
    ("track.backend=raft", "track.backend='raft': must be one of 'lk', 'cotracker'"),
    ("disparity.max_depth_m=0.1", "disparity.max_depth_m=0.1: must be > min_depth_m (0.25)"),
    ("replay.seeds=0", "replay.seeds=0: must be >= 1"),
    ("retarget.hook_fingers=[index,wrist]", "retarget.hook_fingers=['index', 'wrist']: ['wrist'] not among thumb,"),
    ("segment.grow=3", "unknown parameter segment.grow (its params: backend,"),
    ("+segment.grow=3", "unknown parameter segment.grow (its params: backend,"),
])
def test_a_bad_param_is_one_line_naming_it_before_anything_runs(tmp_path, monkeypatch, capsys, override, message):
    root = repo_project(tmp_path / "p", "toaster", (REPO / "data_registry" / "toaster.yaml").read_text())
    monkeypatch.setenv("AINA_PROJECT", str(root))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    rc = cli.main(["run", override, f"cache.dir={tmp_path / 'cache'}"])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert message in err
    assert not (tmp_path / "cache" / "logs").exists()  # nothing ran


def test_the_classes_check_and_coerce():
    assert SegmentParams(plane_distance_m=1).plane_distance_m == 1.0
    assert isinstance(SegmentParams(grow_px=5.0).grow_px, int)
    with pytest.raises(ParamError, match=r"wrong parameter type: segment.grow_px=5.5: expected int"):
        SegmentParams(grow_px=5.5)
    with pytest.raises(ParamError, match="wrong parameter type: segment.code_path=3: expected"):
        SegmentParams(code_path=3)
    with pytest.raises(ParamError, match="unknown parameter track.windows_px"):
        TrackParams.from_config({"windows_px": 3})
    with pytest.raises(ParamError, match="evaluate.perception: must map exactly segment, track, unproject"):
        EvaluateParams(perception={"segment": {}})
    assert ReplayParams().obs == "oracle" and EvaluateParams().obs == "perception"


def test_stage_params_is_what_aina_run_passes(tmp_path):
    assert stage_params("track", window_px=21) == {**TrackParams.defaults(), "window_px": 21}
    assert stage_params("replay", "evaluate.seed0=7")["seed0"] == 7  # the link to evaluate's
    with pytest.raises(ConfigError, match="track.ncc_min=2.0: must be <= 1"):
        stage_params("track", ncc_min=2)


def test_the_library_takes_its_defaults_from_the_params_classes():
    """The drifts the issue found: the library's own copies now read the classes."""
    from aina_pipe.evaluation.perception import PerceptionParams, name_clusters_by_size
    from aina_pipe.evaluation.rollout import RolloutConfig
    from aina_pipe.geometry.unproject import TrackLifter
    from aina_pipe.perception import segment as S
    from aina_pipe.perception.track import LKParams, lk_params
    import inspect

    lk = LKParams()
    assert (lk.window_px, lk.patch_px, lk.ncc_min) == (51, 15, 0.6) == tuple(
        getattr(TrackParams(), k) for k in ("window_px", "patch_px", "ncc_min"))
    assert lk_params(TrackParams().to_dict()) == lk
    assert RolloutConfig().execute_steps == EvaluateParams.execute_steps == 10
    seg = SegmentParams()
    assert inspect.signature(S.prompt_masks).parameters["grow_px"].default == seg.grow_px == 50
    assert inspect.signature(S.name_clusters).parameters["min_object_points"].default == seg.min_object_points
    assert inspect.signature(name_clusters_by_size).parameters["min_points"].default == seg.min_object_points
    assert inspect.signature(TrackLifter).parameters["fill_radius_px"].default == UnprojectParams().fill_radius_px
    p = PerceptionParams.from_config(stage_params("evaluate", "segment.min_object_points=77")["perception"], 2)
    assert p.segment.min_object_points == 77 and p.track == TrackParams()


def test_a_stage_function_missing_a_param_is_a_planning_error(toy):
    toy.edit("toystages/smooth.py", "sleep_s: float = 0.0):", "sleep_s: float = 0.0, extra):")
    proc = toy.aina("run", "smooth", check=False)
    assert proc.returncode != 0 and "needs parameter(s) ['extra']" in proc.stdout + proc.stderr


def test_aina_params_lists_a_stage_with_values_defaults_and_help(monkeypatch, capsys):
    monkeypatch.setenv("AINA_PROJECT", str(REPO))
    assert cli.main(["params", "segment", "segment.grow_px=30", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows["grow_px"]["value"] == 30 and rows["grow_px"]["default"] == 50 and rows["grow_px"]["type"] == "int"
    assert "GrabCut" in rows["grow_px"]["doc"]
    assert cli.main(["params"]) == 0
    assert "aina_pipe.params.rollout:EvaluateParams" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="no stage 'nope'"):
        cli.main(["params", "nope"])


def test_the_compose_memo_follows_the_params_classes(tmp_path, monkeypatch):
    """A changed class default re-composes (the memo digest reads the params package's files)."""
    from aina_pipe.engine import config

    files = config._params_sources(REPO)
    assert Path(REPO / "aina_pipe" / "params" / "segment.py") in files


def test_an_unkeyed_param_stays_out_of_the_key(toy):
    """A params class's `unkeyed` (how a stage runs, e.g. evaluate.jobs): changing one reuses the
    entries; changing a keyed param of the same class recomputes."""
    (toy.root / "toystages" / "smooth_params.py").write_text(
        "from dataclasses import dataclass\n"
        "from typing import ClassVar\n"
        "from aina_pipe.params.base import StageParams, param\n\n\n"
        "@dataclass(frozen=True)\n"
        "class SmoothParams(StageParams):\n"
        "    stage = 'smooth'\n"
        "    unkeyed: ClassVar[tuple] = ('sleep_s',)\n\n"
        "    window: int = param(3, ge=1)  # frames\n"
        "    fail_items: list = param([])  # recordings that fail\n"
        "    sleep_s: float = param(0.0, ge=0)  # pause per frame, s\n")
    toy.edit("pipeline.yaml", "  - data_registry@task: demo\n", "  - data_registry@task: demo\n  - stage_params\n")
    toy.edit("pipeline.yaml", "    inputs: [ingest]\n    params:\n      window: 3\n      fail_items: []\n      sleep_s: 0.0\n",
             "    inputs: [ingest]\n    params_class: toystages.smooth_params:SmoothParams\n")
    first = toy.run_json("smooth")
    assert {s for s, _ in toy.executed(first)} == {"ingest", "smooth"}
    assert toy.executed(toy.run_json("smooth", "smooth.sleep_s=0.001")) == set()
    assert {s for s, _ in toy.executed(toy.run_json("smooth", "smooth.window=5"))} == {"smooth"}
    assert unkeyed_params("aina_pipe.params.rollout:EvaluateParams") == {"jobs"} == \
        unkeyed_params("aina_pipe.params.rollout:ReplayParams")
    assert unkeyed_params("aina_pipe.params.track:TrackParams") == set()
    toy.edit("toystages/smooth_params.py", "('sleep_s',)", "('sleep',)")
    proc = toy.aina("run", "smooth", check=False)
    assert proc.returncode != 0 and "unkeyed names ['sleep']" in proc.stdout + proc.stderr
