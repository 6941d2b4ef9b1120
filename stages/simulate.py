"""simulate: the raw recording of a simulated demo (source stage for `kind: sim_wild |
sim_scene`), written in its own file formats into the entry (`out.files("recording")`):
an Aria-like folder (PNG streams, calibration.json, MPS CSVs) or an RGB-D folder, each with
its ground-truth gt.zarr. Keyed on the simulator's code, these params and the registry
record (seed, duration). Real recordings pass through (empty entry): ingest reads their files.
In scene, the robot, its table and the task stand where ``layout`` (pipeline.yaml's `layout:`
block, :class:`~aina_pipe.world.layout.SceneLayout`) puts them; evaluate reads the same block.
In the wild, ``render_for_rectify`` (the rectify stage's focal_scale, width, height and min_depth_m)
renders only the front SLAM pixels that rectification reads (half the render time, a simulation
~1.4x faster); the rest of those images stays black. rectify refuses a recording rendered for a
rectification that reads less than it needs. null renders the whole fisheye images.
Its timings (wall_s, render_s, sim_fps) are in the manifest (``aina show``), not in the entry's attrs.
``render_rgb`` (off by default: no stage reads the Aria RGB camera, whose 336 × 252 fisheye costs a
75°-wide pinhole render per frame) adds the camera-rgb stream.
"""
from __future__ import annotations

TIMINGS = ("wall_s", "render_s", "sim_fps")  # of the simulator's summary: into the manifest's timings, not attrs


def simulate(recording, task, out, *, rate_hz: float, render_rgb: bool, render_for_rectify: dict | None,
             layout: dict):
    kind = recording.get("kind")
    if kind not in ("sim_wild", "sim_scene"):
        out.set_attrs(passthrough=True, kind=kind)
        return
    from aina_pipe.sim.recording import simulate_scene_recording, simulate_wild_recording
    from aina_pipe.world.layout import SceneLayout

    if "seed" not in recording:
        raise ValueError(f"recording {recording['id']}: a simulated recording needs a seed in the registry")
    need = ("focal_scale", "width", "height", "min_depth_m")
    if kind == "sim_wild" and render_for_rectify is not None and \
            (not isinstance(render_for_rectify, dict) or set(render_for_rectify) != set(need)):
        raise ValueError(f"recording {recording['id']}: simulate.render_for_rectify must be null or give exactly "
                         f"{', '.join(need)} (the rectify stage's), got {render_for_rectify!r}")
    folder = out.files("recording")
    common = {"duration_s": recording.get("duration_s"), "rate_hz": rate_hz}
    if kind == "sim_wild":
        summary = simulate_wild_recording(task["name"], int(recording["seed"]), folder, render_rgb=render_rgb,
                                          render_for_rectification=render_for_rectify, **common)
    else:
        summary = simulate_scene_recording(task["name"], int(recording["seed"]), folder,
                                           layout=SceneLayout.of(layout), **common)
    summary.pop("out_dir", None)
    out.set_timings(**{k: summary.pop(k) for k in TIMINGS})  # the manifest's: the entry's files stay the same bytes
    out.set_attrs(passthrough=False, kind=kind, **summary)
