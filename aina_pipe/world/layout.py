"""The in-scene layout: where the robot, its table and the task stand (the `layout:` block of
pipeline.yaml, read by `simulate` and by `evaluate` / `replay`).

Frames: the robot base frame (z up, x forward), metres, radians. The base stands
``base_height`` above the MuJoCo world's floor (``T_world_base``, a pure translation); the table
top is at z = ``table_height`` in the base frame (0: the arm mounted level with the table, where
the Kinova reaches the whole workspace from above) with its centre at ``table_center_xy``; the
task frame is yawed by ``scene_yaw`` (-pi/2: the person's side of the task, e.g. the drawer's
front, towards the robot).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields


@dataclass(frozen=True)
class SceneLayout:
    """The in-scene layout (see the module docstring); these defaults are the pipeline's: pipeline.yaml's
    ``layout_class`` registers them as its `layout:` block (override ``layout.<field>=…``)."""

    base_height: float = 0.75  # the robot base above the simulated floor, m
    table_height: float = 0.0  # the table top in the base frame, m (0: the arm mounted level with it)
    table_center_xy: tuple[float, float] = (0.55, 0.0)  # the table's centre in the base frame, m
    scene_yaw: float = -math.pi / 2  # the task frame's yaw in the base frame, rad (-pi/2: the person's side
    # towards the robot)

    def __post_init__(self):
        try:  # numbers, a list or an array of 2 (no numpy import: the params classes import this module)
            xy = tuple(float(v) for v in (self.table_center_xy.tolist() if hasattr(self.table_center_xy, "tolist")
                                          else self.table_center_xy))
        except (TypeError, ValueError):
            xy = ()
        if len(xy) != 2:
            raise ValueError(f"layout.table_center_xy must be 2 numbers (x, y), got {self.table_center_xy!r}")
        object.__setattr__(self, "table_center_xy", xy)
        for name in ("base_height", "table_height", "scene_yaw"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"layout.{name} must be a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))

    @classmethod
    def of(cls, value) -> SceneLayout:
        """A layout from a mapping of its fields (the `layout:` block, a config's JSON) or itself;
        an unknown key is a one-line error naming it."""
        if isinstance(value, cls):
            return value
        if value is None:
            return cls()
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(value) - known)
        if unknown:
            raise ValueError(f"layout: unknown key(s) {', '.join(unknown)}; the layout has {', '.join(sorted(known))}")
        return cls(**dict(value))

    @classmethod
    def defaults(cls) -> dict:
        """The default layout's dict form (the `layout:` block pipeline.yaml composes)."""
        return cls().as_dict()

    def as_dict(self) -> dict:
        """JSON-able fields (``table_center_xy`` as a list)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    @property
    def T_world_base(self) -> "np.ndarray":
        """(4, 4) base -> MuJoCo world: ``base_height`` up."""
        import numpy as np

        T = np.eye(4)
        T[2, 3] = self.base_height
        return T

    @property
    def table_center_base(self) -> tuple[float, float, float]:
        """The table top's centre (x, y, z) in the base frame."""
        return (*self.table_center_xy, self.table_height)
