"""The LeRobot side of an export: runs in ``.venv-lerobot`` and writes one dataset with LeRobot's
own API (``LeRobotDataset.create``, ``add_frame``, ``save_episode``, ``finalize``).

    python -m aina_pipe.export.lerobot_writer < records

reads the records of :mod:`aina_pipe.export.wire` from stdin: the ``dataset`` message (repo_id,
root, fps, robot_type, features, vcodec), then per episode its message (task, length, arrays,
blank, metadata) and arrays, then ``end``; prints one JSON line (episodes, frames, root) when
done. A video feature named in ``blank`` gets black frames in that episode (the recording has no
such camera). Videos are encoded while the frames arrive (LeRobot's streaming encoder: no PNG
round trip), with an unbounded queue, so no frame is dropped; one episode's frames per camera is
the most it holds. ``metadata`` becomes columns ``aina/<name>`` of LeRobot's episodes table
(``meta/episodes/``), written through its own episode-metadata row. Imports LeRobot only inside
:func:`main`, so this module loads in either venv.
"""
from __future__ import annotations

import json
import sys


def main() -> int:
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from aina_pipe.export.wire import read_array, read_message

    stream = sys.stdin.buffer
    spec = read_message(stream)
    features = {k: {**v, "shape": tuple(v["shape"])} for k, v in spec["features"].items()}
    # streaming: frames go straight to one encoder thread per camera (no PNG round trip, video stats
    # from the encoder); an unbounded queue (0), since LeRobot drops a frame that finds it full
    ds = LeRobotDataset.create(spec["repo_id"], int(spec["fps"]), features, root=spec["root"],
                               robot_type=spec.get("robot_type"), use_videos=True, streaming_encoding=True,
                               encoder_queue_maxsize=0, **({"vcodec": spec["vcodec"]} if spec.get("vcodec") else {}))
    row: dict = {}
    _add_columns_to_episode_rows(ds.meta, row)
    frames = 0
    while not (msg := read_message(stream)).get("end"):
        arrays = {k: read_array(stream) for k in msg["arrays"]}
        blank = {k: np.zeros(features[k]["shape"], np.uint8) for k in msg.get("blank", [])}
        for t in range(int(msg["length"])):
            ds.add_frame({**{k: a[t] for k, a in arrays.items()}, **blank, "task": msg["task"]})
        dropped = getattr(ds._streaming_encoder, "_dropped_frames", None) or {}
        if any(dropped.values()):
            raise RuntimeError(f"episode {ds.meta.total_episodes}: LeRobot's encoder dropped frames {dropped}")
        row.clear()
        row.update({f"aina/{k}": v for k, v in msg.get("metadata", {}).items()})
        ds.save_episode()
        frames += int(msg["length"])
    ds.finalize()
    print(json.dumps({"episodes": ds.meta.total_episodes, "frames": frames, "root": str(ds.root)}))
    return 0


def _add_columns_to_episode_rows(meta, row: dict) -> None:
    """Make ``meta.save_episode`` (LeRobot's writer of one row of its episodes table) add the
    columns in ``row`` to the row it writes: its ``episode_metadata`` argument is that row's
    extra columns, and LeRobot has no public hook for ours."""
    save = meta.save_episode

    def save_episode(episode_index, episode_length, episode_tasks, episode_stats, episode_metadata):
        save(episode_index, episode_length, episode_tasks, episode_stats, {**episode_metadata, **row})

    meta.save_episode = save_episode


if __name__ == "__main__":
    sys.exit(main())
