"""What both LeRobot exports share: feature dicts, the episodes' task text, the fingertip names.

Every position is in the robot base frame (metres); joints are q13 in
``aina_pipe.robot.model.ACTUATED_JOINTS`` order (radians). A dataset builder
(:mod:`~aina_pipe.export.training_set`, :mod:`~aina_pipe.export.robot_episodes`) returns
(features, fps, episodes): LeRobot feature dicts, frames per second, and an iterator of
(message, arrays) pairs for :func:`aina_pipe.export.lerobot_env.write_dataset`, whose messages
carry the task text, the episode's length, its blank video features and its ``metadata``.
"""
from __future__ import annotations

FINGERS = ("thumb", "index", "middle", "ring", "pinky")
TIP_NAMES = [f"{f}_tip.{a}" for f in FINGERS for a in "xyz"]


def vector(names: list[str]) -> dict:
    """A float32 feature of one value per name."""
    return {"dtype": "float32", "shape": [len(names)], "names": names}


def video(shape) -> dict:
    """A video feature of (height, width) RGB frames."""
    return {"dtype": "video", "shape": [int(shape[0]), int(shape[1]), 3], "names": ["height", "width", "channels"]}


def points(n_points: int) -> dict:
    """N object points (x y z each) flattened to one float32 vector of 3N."""
    return {"dtype": "float32", "shape": [3 * n_points], "names": None}


def instruction(task) -> str:
    """The task's language instruction (registry field ``instruction``): each episode's LeRobot task."""
    text = task.get("instruction")
    if not text:
        raise ValueError(f"task {task['name']}: the registry gives no `instruction` (the episodes' task text, "
                         f"e.g. \"push the toaster's lever down\")")
    return str(text)
