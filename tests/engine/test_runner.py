"""The runner on a real Zarr cache: caching, invalidation, --force, fan-in, failures."""
import json

import numpy as np
import pytest
import zarr

from conftest import RECORDINGS

WILD = RECORDINGS  # every recording runs the toy chain
CHAIN = [(s, r) for s in ("ingest", "smooth", "lift") for r in WILD] + [("pool", "demo")]


def _entry(toy, stage, item):
    ref = json.loads((toy.cache / "refs" / "demo" / stage / f"{item}.json").read_text())
    return zarr.open_group(str(toy.cache / "objects" / stage / ref["key"][:2] / ref["key"]), mode="r"), ref["key"]


def test_second_run_executes_nothing(toy):
    first = toy.run_json()
    assert toy.executed(first) == set(CHAIN)
    second = toy.run_json()
    assert toy.executed(second) == set()
    assert {o["status"] for o in second["outcomes"]} == {"cached"}


def test_mid_chain_param_recomputes_that_stage_and_downstream_only(toy):
    toy.run_json()
    summary = toy.run_json("smooth.window=5")
    assert toy.executed(summary) == {(s, r) for s, r in CHAIN if s != "ingest"}
    # going back to the old value is a cache hit all the way
    assert toy.executed(toy.run_json()) == set()


def test_outputs_are_right_and_fan_in_sees_every_recording(toy):
    toy.run_json()
    raw = {r: np.load(toy.root / "raw" / f"{r}.npy") for r in WILD}
    for r in WILD:
        g, _ = _entry(toy, "lift", r)
        x = raw[r]
        xp = np.pad(x, [(1, 1), (0, 0), (0, 0)], mode="edge")
        expected = (xp[:-2] + xp[1:-1] + xp[2:]) / 3 + 0.5
        np.testing.assert_allclose(g["points"][:], expected, rtol=1e-5, atol=1e-6)
        assert g["points"].attrs["frame"] == "world" and g["points"].attrs["units"] == "m"
    pool, _ = _entry(toy, "pool", "demo")
    assert pool.attrs["items"] == sorted(WILD)
    expected = np.stack([_entry(toy, "lift", r)[0]["centroid"][:].mean(axis=0) for r in sorted(WILD)])
    np.testing.assert_allclose(pool["centroids"][:], expected, rtol=1e-6)


def test_force_recomputes_only_the_forced_stage(toy):
    toy.run_json()
    _, key_before = _entry(toy, "smooth", "rec-1")
    summary = toy.run_json("--force", "smooth", "--items", "rec-1")
    assert toy.executed(summary) == {("smooth", "rec-1")}  # same key downstream: cached
    _, key_after = _entry(toy, "smooth", "rec-1")
    assert key_after == key_before
    assert toy.executed(toy.run_json("--force", "smooth")) == {("smooth", r) for r in WILD}


def test_target_runs_only_its_upstream(toy):
    summary = toy.run_json("smooth", "--items", "rec-2")
    assert toy.executed(summary) == {("ingest", "rec-2"), ("smooth", "rec-2")}


def test_a_failing_item_leaves_the_others_done_and_exits_nonzero(toy):
    summary = toy.run_json("smooth.fail_items=[rec-1]", expect_rc=1)
    by = {(o["stage"], o["item"]): o for o in summary["outcomes"]}
    assert by[("smooth", "rec-1")]["status"] == "failed"
    assert "broken on purpose" in by[("smooth", "rec-1")]["error"]
    assert "rec-1" in open(by[("smooth", "rec-1")]["log"]).read()
    assert by[("lift", "rec-1")]["status"] == "skipped" and by[("pool", "demo")]["status"] == "skipped"
    for r in ("rec-0", "rec-2", "scene-0"):
        assert by[("lift", r)]["status"] == "done"
    # nothing of the failed item was published, and the human summary names stage, item and error
    assert not list((toy.cache / "objects").glob("smooth/*/*/")) or all(
        (p / "manifest.json").exists() for p in (toy.cache / "objects").glob("smooth/*/*"))
    assert not any((toy.cache / "staging").iterdir())
    out = toy.aina("run", "smooth.fail_items=[rec-1]", check=False)
    assert out.returncode == 1 and "smooth[rec-1]" in out.stdout and "broken on purpose" in out.stdout
    status = json.loads(toy.aina("status", "--json", "smooth.fail_items=[rec-1]").stdout)
    states = {(e["stage"], e["item"]): e["state"] for e in status["entries"]}
    assert states[("smooth", "rec-1")] == "failed" and states[("smooth", "rec-0")] == "cached"


def test_excluding_a_failing_recording_lets_the_fan_in_build_from_the_rest(toy):
    out = toy.aina("run", "smooth.fail_items=[rec-1]", check=False)
    assert out.returncode == 1 and "exclude=[rec-1]" in out.stdout  # the summary says how to go on
    summary = toy.run_json("smooth.fail_items=[rec-1]", "exclude=[rec-1]")
    by = {(o["stage"], o["item"]): o["status"] for o in summary["outcomes"]}
    assert ("smooth", "rec-1") not in by and by[("pool", "demo")] == "done"
    pool, key = _entry(toy, "pool", "demo")
    assert pool.attrs["items"] == ["rec-0", "rec-2", "scene-0"]
    toy.run_json()  # all four again: a different fan-in key
    assert _entry(toy, "pool", "demo")[1] != key
    out = toy.aina("run", "exclude=[rec-9]", check=False)
    assert out.returncode != 0 and "exclude='rec-9' matches no recording" in (out.stdout + out.stderr)
    # overlapping patterns are matched against the registry, not against what the others left
    summary = toy.run_json("exclude=[rec-*,rec-1]")
    assert {o["item"] for o in summary["outcomes"] if o["stage"] == "lift"} == {"scene-0"}


def test_fixing_a_bad_recording_recomputes_only_what_failed_or_was_skipped(toy):
    good = np.load(toy.root / "raw" / "rec-1.npy")
    np.save(toy.root / "raw" / "rec-1.npy", good[:, :, 0])  # (T, N): not points
    summary = toy.run_json(expect_rc=1)
    failed = [o for o in summary["outcomes"] if o["status"] == "failed"]
    assert [(o["stage"], o["item"]) for o in failed] == [("ingest", "rec-1")]
    assert "expected (T, N, 3) points" in failed[0]["error"]
    np.save(toy.root / "raw" / "rec-1.npy", good)
    assert toy.executed(toy.run_json()) == {("ingest", "rec-1"), ("smooth", "rec-1"), ("lift", "rec-1"), ("pool", "demo")}


def test_a_missing_source_is_a_per_recording_error(toy):
    (toy.root / "raw" / "rec-2.npy").unlink()
    summary = toy.run_json(expect_rc=1)
    by = {(o["stage"], o["item"]): o for o in summary["outcomes"]}
    assert by[("ingest", "rec-2")]["status"] == "failed"
    assert "rec-2" in by[("ingest", "rec-2")]["error"] and "not found" in by[("ingest", "rec-2")]["error"]
    assert by[("lift", "rec-0")]["status"] == "done"


def test_a_changed_source_invalidates_its_recording_only(toy):
    toy.run_json()
    np.save(toy.root / "raw" / "rec-0.npy", np.zeros((12, 40, 3), np.float32))
    assert toy.executed(toy.run_json()) == {("ingest", "rec-0"), ("smooth", "rec-0"), ("lift", "rec-0"), ("pool", "demo")}


def test_a_comment_edit_invalidates_nothing_and_a_helper_edit_only_its_importers(toy):
    toy.run_json()
    toy.edit("toystages/helpers.py", '"""Moving average', '# tweaked\n    """Moving average, edge-padded')
    assert toy.executed(toy.run_json()) == set()
    toy.edit("toystages/helpers.py", ").mean(axis=0)", ").mean(axis=0) * 1.0")
    executed = toy.executed(toy.run_json())
    assert {s for s, _ in executed} == {"smooth", "lift", "pool"}
    explain = toy.aina("explain", "smooth", "rec-0").stdout  # refs now point at the new keys: up to date
    assert "up to date" in explain


def test_explain_names_the_param_code_and_upstream(toy):
    toy.run_json()
    out = toy.aina("explain", "lift", "rec-0", "smooth.window=7").stdout
    assert "upstream smooth[rec-0] changed" in out and "param window: 3 -> 7" in out
    toy.edit("toystages/lift.py", "+ np.float32(offset)", "+ np.float32(offset) * 1")
    out = toy.aina("explain", "lift", "rec-0").stdout
    assert "code: module toystages.lift changed" in out and "smooth" not in out


def test_parallel_run_gives_the_same_keys_and_data(toy, tmp_path):
    toy.run_json("-j", "2", "cache.dir=" + str(tmp_path / "par"))
    toy.run_json("-j", "1")
    par = {p.name for p in (tmp_path / "par" / "objects").glob("*/*/*")}
    seq = {p.name for p in (toy.cache / "objects").glob("*/*/*")}
    assert par == seq and len(seq) == len(CHAIN)
    for p in (toy.cache / "objects").glob("*/*/*"):
        a = json.loads((p / "manifest.json").read_text())["files"]
        b = json.loads((tmp_path / "par" / "objects" / p.relative_to(toy.cache / "objects") / "manifest.json").read_text())["files"]
        assert a == b


def test_unknown_param_and_unknown_stage_are_clear_errors(toy):
    out = toy.aina("run", "smooth.windw=5", check=False)
    assert out.returncode == 2 and "windw" in out.stderr
    out = toy.aina("run", "nosuchstage", check=False)
    assert out.returncode == 2 and "unknown stage 'nosuchstage'" in out.stderr
    out = toy.aina("run", "task=nosuchtask", check=False)
    assert out.returncode == 2 and "demo" in out.stderr


def test_a_worker_killed_under_j2_fails_only_its_own_item(toy):
    toy.edit("toystages/smooth.py", '    if recording["id"] in fail_items:',
             '    if recording["id"] == "rec-1" and "kill" in fail_items:\n'
             '        import os, signal\n        os.kill(os.getpid(), signal.SIGKILL)\n'
             '    if recording["id"] in fail_items:')
    summary = toy.run_json("-j", "2", "smooth.fail_items=[kill]", "smooth.sleep_s=0.05", expect_rc=1)
    by = {(o["stage"], o["item"]): o for o in summary["outcomes"]}
    assert by[("smooth", "rec-1")]["status"] == "failed" and "worker process died" in by[("smooth", "rec-1")]["error"]
    assert [k for k, o in by.items() if o["status"] == "failed"] == [("smooth", "rec-1")]
    for r in ("rec-0", "rec-2", "scene-0"):
        assert by[("lift", r)]["status"] == "done"


def test_explain_survives_a_recording_removed_from_the_registry(toy):
    toy.run_json()
    reg = toy.root / "data_registry/demo.yaml"
    reg.write_text("\n".join(line for line in reg.read_text().splitlines() if "rec-2" not in line) + "\n")
    out = toy.aina("explain", "pool", "demo").stdout
    assert "upstream lift[rec-2] is no longer part of the task" in out


def test_int_and_float_spellings_share_a_key_and_the_stage_sees_the_same_type(toy):
    toy.edit("toystages/lift.py", "def lift(smooth, *, offset: float = 0.5):",
             "def lift(smooth, *, offset: float = 0.5):\n    assert isinstance(offset, float), type(offset)")
    a = toy.run_json("lift.offset=1")
    b = toy.run_json("lift.offset=1.0")
    assert toy.executed(b) == set()
    assert {o["key"] for o in a["outcomes"] if o["stage"] == "lift"} == {o["key"] for o in b["outcomes"] if o["stage"] == "lift"}


def test_code_edited_during_a_run_is_not_cached_under_the_old_key(toy):
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-m", "aina_pipe.cli", "run", "--json", "smooth.sleep_s=0.1"],
                            cwd=toy.root, env=toy.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not list((toy.cache / "objects").glob("smooth/*/*")):
        time.sleep(0.02)
    toy.edit("toystages/lift.py", "+ np.float32(offset)", "+ np.float32(offset) + 1000")
    out, _ = proc.communicate(timeout=120)
    lift = [o for o in json.loads(out)["outcomes"] if o["stage"] == "lift"]
    assert all(o["status"] == "failed" and "changed on disk" in o["error"] for o in lift)
    toy.edit("toystages/lift.py", "+ np.float32(offset) + 1000", "+ np.float32(offset)")
    toy.run_json("smooth.sleep_s=0.1")
    g, _ = _entry(toy, "lift", "rec-0")
    assert float(np.asarray(g["points"]).mean()) < 10


def test_optional_input_is_an_empty_mapping_where_the_upstream_skips_the_item():
    from aina_pipe.engine.dag import Node, Pipeline, PipelineError

    task = {"name": "t", "recordings": [{"id": "w", "role": "in_the_wild"}, {"id": "s", "role": "in_scene"}]}
    stages = {"ingest": {"fn": "m:ingest"},
              "depth": {"fn": "m:depth", "roles": ["in_the_wild"], "inputs": ["ingest"]},
              "segment": {"fn": "m:segment", "inputs": ["ingest", {"stage": "depth", "optional": True}]}}
    p = Pipeline.from_config({"task": task, "stages": stages})
    seg = p.stages["segment"]
    dep = next(i for i in seg.inputs if i.stage == "depth")
    assert p.input_items(seg, dep, "w") == "w" and p.input_items(seg, dep, "s") == []
    nodes = p.select_nodes(["segment"])
    assert Node("depth", "w") in nodes and Node("depth", "s") not in nodes and Node("segment", "s") in nodes
    stages["segment"]["inputs"] = ["ingest", "depth"]             # not optional: a clear error
    with pytest.raises(PipelineError, match="does not run for it"):
        Pipeline.from_config({"task": task, "stages": stages}).select_nodes(["segment"])
    stages["segment"]["inputs"] = ["ingest", {"stage": "depth", "optinal": True}]
    with pytest.raises(PipelineError, match="unknown field"):
        Pipeline.from_config({"task": task, "stages": stages})


def test_a_stage_keys_only_the_task_fields_it_declares(tmp_path):
    """A new segment hint in the registry re-segments (and everything downstream) but does not
    re-simulate; a stage reading a field it did not declare gets a clear error, not a silent None."""
    import copy

    from conftest import REPO

    from aina_pipe.engine.config import compose_config
    from aina_pipe.engine.dag import Node, Pipeline, TaskFields
    from aina_pipe.engine.status import plan_task
    from aina_pipe.engine.store import Store

    cfg = compose_config(REPO, ["task=toy", "preset=quick"])
    hinted = copy.deepcopy(cfg)
    hinted["task"]["hints"] = {"bowl": {"size_m": [0.12, 0.3]}}
    store = Store(tmp_path / "cache")
    plans = [plan_task(Pipeline.from_config(c), store, REPO) for c in (cfg, hinted)]
    changed = {n.stage for n, p in plans[0].items() if p.key != plans[1][n].key}
    assert {"simulate", "ingest", "rectify", "disparity", "depth", "hands2d", "triangulate"}.isdisjoint(changed)
    assert {"segment", "track", "unproject", "align", "augment", "train", "evaluate"} <= changed
    seg = plans[1][Node("segment", "wild-000")].context["task"]
    assert seg.get("hints") == hinted["task"]["hints"] and seg["prompts"] == ["pink toy", "bowl"]
    sim = plans[1][Node("simulate", "wild-000")].context["task"]
    assert sim["name"] == "toy" and "success" not in sim and "hints" not in sim.fields

    view = TaskFields({"name": "toy", "success": "in the bowl"}, ("name",), "simulate")
    with pytest.raises(KeyError, match="stage simulate reads task field 'success'.*declare it"):
        view.get("success")
    with pytest.raises(KeyError, match="'success'"):
        view["success"]
