"""The robot's executions as LeRobot episodes: one per execution of the ``replay`` entry (the
simulated robot replaying one training episode on one evaluation seed; robot base frame, m; q13
in ``ACTUATED_JOINTS`` order, rad).

``observation.state`` the 13 measured joints and their FK fingertips (28),
``observation.environment_state`` the observed object points (3N), ``action`` the 13 commanded
joint set-points, the in-scene RGB-D pair's colour (``observation.images.front_left`` /
``front_right``) re-rendered from the recorded states (:mod:`aina_pipe.export.robot_cameras`);
metadata: the replayed recording, source, split, seed, success, end reason, best progress.
"""
from __future__ import annotations

import numpy as np

from aina_pipe.export.episodes import TIP_NAMES, instruction, points, vector, video


def robot_dataset(task, replay, *, cameras: bool, camera_px):
    """(features, fps, episodes) of the robot's executions in ``replay`` (see the module docstring);
    ``cameras``: with the two camera videos, ``camera_px`` (width, height) their size."""
    from aina_pipe.robot.model import ACTUATED_JOINTS

    text = instruction(task)
    a = replay.attrs
    if "rollout_qpos" not in replay or "rollout_config" not in a:
        raise ValueError(f"task {task['name']}: the replay entry keeps no executions (it predates the export): "
                         f"rebuild it with `aina run replay task={task['name']} --force replay`")
    rows = a["episodes"]
    seeds = list(range(int(a["seeds"][0]), int(a["seeds"][1]) + 1))
    start, length = np.asarray(replay["rollout_start"]), np.asarray(replay["rollout_length"])
    success = np.asarray(replay["success"])
    progress = np.asarray(replay["progress"])
    reason, codes = np.asarray(replay["rollout_reason"]), replay.array_attrs("rollout_reason")["codes"]
    n_points = int(replay["rollout_object_points"].shape[1])
    joints = [f"{j}.pos" for j in ACTUATED_JOINTS]
    features = {"observation.state": vector(joints + TIP_NAMES),
                "observation.environment_state": points(n_points),
                "action": vector([f"{j}.target" for j in ACTUATED_JOINTS])}
    width, height = (int(v) for v in camera_px)
    if cameras:
        from aina_pipe.export.robot_cameras import CAMERAS, render_execution, rollout_config

        config = rollout_config(a["rollout_config"])
        features.update({f"observation.images.{c}": video((height, width)) for c in CAMERAS})
    fps = int(round(1.0 / float(a["control_dt"])))

    def episodes():
        for e, row in enumerate(rows):
            for k, seed in enumerate(seeds):
                s, n = int(start[e, k]), int(length[e, k])
                if n == 0:
                    continue  # the execution crashed before its first step
                q = np.asarray(replay["rollout_q"][s:s + n], np.float32)
                tips = np.asarray(replay["rollout_fingertips"][s:s + n], np.float32).reshape(n, 15)
                arrays = {"observation.state": np.concatenate([q, tips], axis=1),
                          "observation.environment_state": np.asarray(replay["rollout_object_points"][s:s + n],
                                                                      np.float32).reshape(n, 3 * n_points),
                          "action": np.asarray(replay["rollout_q_target"][s:s + n], np.float32)}
                if cameras:
                    views = render_execution(task["name"], seed, config, np.asarray(replay["rollout_qpos"][s:s + n]),
                                             width=width, height=height)
                    arrays.update({f"observation.images.{c}": v for c, v in views.items()})
                metadata = {"recording": row["recording"], "source": row["source"], "split": row["split"],
                            "seed": seed, "success": bool(success[e, k]), "reason": codes[int(reason[e, k])],
                            "progress_max": float(progress[e, k])}
                yield {"task": text, "length": n, "blank": [], "metadata": metadata}, arrays

    return features, fps, episodes()
