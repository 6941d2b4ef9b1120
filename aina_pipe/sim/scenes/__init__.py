"""MuJoCo scenes of the AINA tasks, one module per task.

``SCENES`` maps a task name to its :class:`~aina_pipe.sim.scenes.base.TaskScene` subclass; add a
task by writing ``<task>.py`` with a subclass and registering it here.  Importing this package
imports numpy only; MuJoCo and trimesh are imported when a scene is built or queried.
"""

from __future__ import annotations

from .base import HandProxy, SceneSpec, TaskScene
from .drawer import DrawerScene
from .toaster import ToasterScene
from .toy import ToyScene

SCENES: dict[str, type[TaskScene]] = {"toaster": ToasterScene, "drawer": DrawerScene, "toy": ToyScene}


def get_scene(name: str) -> TaskScene:
    """A scene instance for task ``name`` (one of ``SCENES``)."""
    try:
        return SCENES[name]()
    except KeyError:
        raise KeyError(f"unknown task scene {name!r}; known: {sorted(SCENES)}") from None


__all__ = ["SCENES", "get_scene", "TaskScene", "SceneSpec", "HandProxy",
           "ToasterScene", "DrawerScene", "ToyScene"]
