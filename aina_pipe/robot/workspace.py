"""Hand placements over a table and the start configuration of an episode.

Frames: robot base (z up, x forward), metres, radians.  A hand orientation is given by the
approach: fingers (hand z) pitched ``pitch`` below the horizontal towards heading ``yaw``, palm
(hand y) down at ``roll = 0`` and turned ``roll`` about the fingers (``pi/2``: the right hand's
handshake pose, palm to the left of the heading, thumb up).  Fingertip targets place the
pre-grasp hand (``HAND_PREGRASP``) with its fingertip centroid on a point.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from aina_pipe.robot.model import ARM_HOME, HAND_PREGRASP, HOME_Q13
from aina_pipe.world.layout import SceneLayout


def approach_rotation(pitch: float, yaw: float = 0.0, roll: float = 0.0) -> np.ndarray:
    """R_base_hand (3, 3) of an approach (see the module docstring)."""
    fingers = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
    palm = np.array([-math.sin(pitch), 0.0, -math.cos(pitch)])
    palm = math.cos(roll) * palm + math.sin(roll) * np.cross(fingers, palm)
    R = np.column_stack([np.cross(palm, fingers), palm, fingers])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R


@lru_cache(maxsize=1)
def _pregrasp_tips_hand() -> np.ndarray:
    from aina_pipe.robot.kinematics import RobotKinematics

    kin = RobotKinematics()
    q = np.array(ARM_HOME + HAND_PREGRASP)
    T = kin.T_base_hand(q)
    F = (kin.fingertips(q) - T[:3, 3]) @ T[:3, :3]
    return F - F.mean(axis=0)


def pregrasp_fingertips(centroid, R_base_hand) -> np.ndarray:
    """Fingertips (5, 3) of the pre-grasp hand with orientation ``R_base_hand`` and fingertip
    centroid ``centroid`` (3,)."""
    return np.asarray(centroid, dtype=float) + _pregrasp_tips_hand() @ np.asarray(R_base_hand).T


def start_configuration(layout: SceneLayout = SceneLayout(), *, clearance_m: float = 0.30,
                        pitch: float = math.radians(45.0), ik=None):
    """IK result (its ``q`` the start q13) with the pre-grasp hand's fingertips centred
    ``clearance_m`` above the centre of ``layout``'s table, palm down, fingers pitched ``pitch``;
    solved from ``HOME_Q13`` without velocity limits.  Check its ``residual_m``: high tables are
    out of reach."""
    from aina_pipe.robot.ik import FingertipIK

    ik = ik or FingertipIK(dt=None, max_iterations=200)
    x, y, z = layout.table_center_base
    centroid = (x, y, z + clearance_m)
    return ik.solve(pregrasp_fingertips(centroid, approach_rotation(pitch)), HOME_Q13)
