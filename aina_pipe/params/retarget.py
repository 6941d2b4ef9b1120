"""The retarget stage's parameters (the person's fingertips mapped onto the Ability Hand)."""
from __future__ import annotations

from dataclasses import dataclass

from aina_pipe.params.base import ParamError, StageParams, param


@dataclass(frozen=True)
class RetargetParams(StageParams):
    stage = "retarget"

    contact_style: dict[str, str] = param({})  # {task: fingers | press | hook | hook_contact} over the measured
    # defaults (aina_pipe/robot/retarget.py TASK_HAND)
    pitch_offset_deg: dict[str, float] = param({})  # {task: deg} robot hand pitched down vs the wrist, e.g.
    # +retarget.pitch_offset_deg.toaster=45
    contact_radius_m: float = param(0.03, gt=0)  # fingertip-to-object distance that counts as contact
    min_contact_frames: int = param(3, ge=1)  # contact must last this long
    hook_fingers: list[str] = param(["index", "middle", "ring"])  # contact style hook (the drawer): the robot
    # fingers that hook, each placed where the person's same finger is, whatever the contact test finds; the rest
    # tucked (docs/closed-loop.md)
    fill_palm: list[str] = param(["toy"])  # tasks whose frames missing one palm landmark take it from the rigid
    # palm of the nearest complete frame (the toy's in-scene index MCP is lost over the bowl: no release) | []

    def check(self) -> None:
        from aina_pipe.robot.retarget import CONTACT_STYLES

        bad = {t: s for t, s in self.contact_style.items() if s not in CONTACT_STYLES}
        if bad:
            raise ParamError(f"retarget.contact_style={bad!r}: each style must be one of {', '.join(CONTACT_STYLES)}")
        from aina_pipe.robot.model import FINGERTIP_NAMES

        unknown = [f for f in self.hook_fingers if f not in FINGERTIP_NAMES]
        if unknown:
            raise ParamError(f"retarget.hook_fingers={self.hook_fingers!r}: {unknown} not among "
                             f"{', '.join(FINGERTIP_NAMES)}")
        if not self.hook_fingers:
            raise ParamError("retarget.hook_fingers=[]: a hook needs at least one finger")
