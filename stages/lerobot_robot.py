"""lerobot_robot: the robot executing the training episodes as a LeRobot dataset (per task).

One episode per execution of the `replay` entry (the Kinova Gen3 + Ability Hand in the task's
scene replaying one training episode on one evaluation seed, through the evaluation's rollout):
``observation.state`` the 13 measured joints (rad) and their FK fingertips (15, m),
``observation.environment_state`` the observed object points (3N, m), ``action`` the 13
commanded joint set-points (rad), the in-scene RGB-D pair's colour images (``front_left``,
``front_right``) as videos, re-rendered from the recorded MuJoCo states (``cameras``,
``camera_px``), the registry's ``instruction`` as the task; the replayed recording, source,
split, seed, success, end reason and best progress as columns ``aina/*`` of LeRobot's episodes
table (robot base frame; aina_pipe.export.robot_episodes). LeRobot runs in its own venv (.venv-lerobot).

Outputs: ``lerobot/<task>-<variant>-robot/`` (LeRobot v3); attrs as lerobot_training's.
"""
from __future__ import annotations


def lerobot_robot(task, replay, augment, out, *, cameras: bool, camera_px: list, vcodec: str):
    import aina_pipe.export.lerobot_writer  # noqa: F401 - what runs in the LeRobot venv is in this stage's key
    from aina_pipe.export.robot_episodes import robot_dataset
    from aina_pipe.export.lerobot_env import export_dataset

    features, fps, episodes = robot_dataset(task, replay, cameras=cameras, camera_px=camera_px)
    export_dataset(out, f"{task['name']}-{augment.attrs['variant']}-robot", features, fps, episodes,
                   robot_type="kinova_gen3_ability_hand", vcodec=vcodec)
