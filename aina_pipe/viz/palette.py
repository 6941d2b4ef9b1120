"""Colours for the Rerun views: mid-tone, so each reads on the viewer's light and dark themes.

Demos take ``DEMOS`` in turn (the Okabe–Ito colour-blind-safe set without its yellow and
black, which vanish on one theme or the other); the in-scene demo, its object's hull and the
points a view holds still have colours of their own that no demo takes.
"""
from __future__ import annotations

DEMOS = (
    (0, 114, 178),    # blue
    (213, 94, 0),     # vermillion
    (0, 158, 115),    # bluish green
    (204, 121, 167),  # reddish purple
    (86, 180, 233),   # sky blue
    (230, 159, 0),    # orange
)
IN_SCENE = (110, 64, 170)     # violet: the demo every other one is aligned to
HULL = (120, 94, 60)          # brown: the in-scene object's hull
OBJECT = (230, 159, 0)        # orange: object points seen in the frame
HELD = (128, 128, 128)        # grey: points kept at their last position
FINGERTIPS = (0, 114, 178)    # blue


def demo(index: int) -> tuple[int, int, int]:
    """The colour of the ``index``-th demo of a view (repeats after ``len(DEMOS)``)."""
    return DEMOS[index % len(DEMOS)]


def prompt(index: int) -> tuple[int, int, int, int]:
    """The colour of the ``index``-th prompt's mask (the mask layer itself is half transparent)."""
    return (*demo(index), 255)


#: The background of a segmentation: class 0, drawn fully transparent over the image.
BACKGROUND = (0, 0, 0, 0)
