"""The 21 hand landmarks (Aria's order, ``projectaria_tools`` ``HandLandmark``) and the
skeleton between them: what the simulated hand (:mod:`aina_pipe.sim.hand`), perception and the
viewers share. The landmark table with anatomical points is in :mod:`aina_pipe.sim.hand`."""
from __future__ import annotations

LANDMARK_NAMES: tuple[str, ...] = (
    "thumb_fingertip", "index_fingertip", "middle_fingertip", "ring_fingertip", "pinky_fingertip",
    "wrist",
    "thumb_intermediate", "thumb_distal",
    "index_proximal", "index_intermediate", "index_distal",
    "middle_proximal", "middle_intermediate", "middle_distal",
    "ring_proximal", "ring_intermediate", "ring_distal",
    "pinky_proximal", "pinky_intermediate", "pinky_distal",
    "palm_center",
)
NUM_LANDMARKS = 21
FINGERTIP_INDICES: tuple[int, ...] = (0, 1, 2, 3, 4)
WRIST_INDEX = 5
PALM_CENTER_INDEX = 20
FINGER_NAMES: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")
# Landmarks of each finger from proximal to tip (thumb: MCP, IP, tip; others: MCP, PIP, DIP, tip).
FINGER_LANDMARKS: dict[str, tuple[int, ...]] = {
    "thumb": (6, 7, 0),
    "index": (8, 9, 10, 1),
    "middle": (11, 12, 13, 2),
    "ring": (14, 15, 16, 3),
    "pinky": (17, 18, 19, 4),
}
# Skeleton segments between landmarks (for rendering with capsules and for checks). The
# wrist->MCP and MCP->MCP segments are rigid; wrist->thumb MCP spans the CMC joint.
BONES: tuple[tuple[int, int], ...] = (
    (5, 6), (6, 7), (7, 0),
    (5, 8), (8, 9), (9, 10), (10, 1),
    (5, 11), (11, 12), (12, 13), (13, 2),
    (5, 14), (14, 15), (15, 16), (16, 3),
    (5, 17), (17, 18), (18, 19), (19, 4),
    (8, 11), (11, 14), (14, 17),
)
