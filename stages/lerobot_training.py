"""lerobot_training: the training set as a LeRobot dataset, written by LeRobot's own API (per task).

One episode per recording of the `augment` entry (its variant's in-scene and aligned in-the-wild
demos, validation split included): ``observation.state`` the 5 fingertips (15), the object
points as ``observation.environment_state`` (3N) with ``observation.object_mask`` (N,),
``action`` the next frame's fingertips, the glasses' view and the in-scene cameras as videos, the
registry's ``instruction`` as the episode's task; recording, source, split, variant and the
alignment diagnostics as columns ``aina/*`` of LeRobot's episodes table (robot base frame, m;
aina_pipe.export.training_set). LeRobot runs in its own venv (.venv-lerobot,
aina_pipe.export.lerobot_env).

Outputs: ``lerobot/<task>-<variant>-demos/`` (LeRobot v3); attrs: repo_id, dataset (that folder
in the entry), episodes, frames, fps, features. Load it with
``LeRobotDataset(repo_id, root=<entry>/<dataset>)`` in the LeRobot venv.
"""
from __future__ import annotations


def lerobot_training(task, augment, align, ingest, rectify, out, *, glasses_view: str, scene_cameras: bool,
                     vcodec: str):
    import aina_pipe.export.lerobot_writer  # noqa: F401 - what runs in the LeRobot venv is in this stage's key
    from aina_pipe.export.training_set import training_dataset
    from aina_pipe.export.lerobot_env import export_dataset

    features, fps, episodes = training_dataset(task, augment, align, ingest, rectify, glasses_view=glasses_view,
                                               scene_cameras=scene_cameras)
    export_dataset(out, f"{task['name']}-{augment.attrs['variant']}-demos", features, fps, episodes,
                   robot_type="human_fingertips_in_robot_base", vcodec=vcodec)
