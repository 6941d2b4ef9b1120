"""The closed-loop stages' parameters: the rollout settings evaluate and replay share
(pipeline.yaml links replay's to evaluate's), and each stage's own."""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from aina_pipe.params.base import ParamError, StageParams, checked_layout, param
from aina_pipe.params.retarget import RetargetParams
from aina_pipe.params.segment import SegmentParams
from aina_pipe.params.track import TrackParams
from aina_pipe.params.unproject import UnprojectParams
from aina_pipe.world.layout import SceneLayout

OBSERVATIONS = ("oracle", "oracle_surface", "perception")
GRASP_CLOSURES = ("threshold", "object")  # how the hand closes: AINA's gap heuristic | on the picked object
PERCEPTION_STAGES = {"segment": SegmentParams, "track": TrackParams, "unproject": UnprojectParams}


def perception_defaults() -> dict:
    """{segment, track, unproject: that stage's default parameters}."""
    return {name: cls.defaults() for name, cls in PERCEPTION_STAGES.items()}


@dataclass(frozen=True)
class RolloutParams(StageParams):
    unkeyed: ClassVar[tuple[str, ...]] = ("jobs",)  # out of the cache key (StageParams)
    seed0: int = param(100_000, ge=0)  # episode seeds seed0 .. seed0 + episodes - 1 (the same for every policy
    # compared)
    start: str = param("demo", choices=("demo", "above_table"))  # demo: the hand where a training demo's was
    # 1 s before contact, relative to the object (seeded per episode) | above_table: pre-grasp hand 30 cm above
    # the table centre
    obs: str = param("perception", choices=OBSERVATIONS)  # perception: the in-scene RGB-D pair rendered every
    # step -> segment / track / lift with the dataset's parameters (`perception`; ~5x slower) | oracle: the
    # surface points those cameras see, true positions + noise (fast runs) | oracle_surface: the whole surface
    obs_noise_m: float = param(0.003, ge=0)  # oracle observations: Gaussian noise on each point, m
    execution: str = param("receding", choices=("receding", "ensemble"))  # receding (execute the first
    # execute_steps, re-plan) | ensemble (temporal ensembling)
    execute_steps: int = param(10, ge=1)  # 1 s of each 3 s plan (re-planning every step drifts;
    # docs/closed-loop.md)
    horizon_s: float = param(15.0, gt=0)  # episode length, s
    grasp_heuristic: bool = param(True)  # thumb within grasp_threshold_m of a finger: pull those fingertips
    # together
    grasp_threshold_m: float = param(0.05, gt=0)  # m
    grasp_on_touch: bool = param(False)  # the heuristic pulls a pair together only while its thumb or finger
    # touches something (the Ability Hand's fingertip sensors); in free air the hand keeps the shape the policy
    # plans, which a policy observing its own fingertips would otherwise copy as it closes (docs/closed-loop.md)
    push_m: float = param(0.02, ge=0)  # fingertips within push_radius_m of the object pushed this far along
    # their motion (aina_pipe.robot.contact; 0 = off; docs/closed-loop.md)
    push_radius_m: float = param(0.03, gt=0)  # m
    grasp_threshold_m_by_task: dict[str, float] = param({"toy": 0.07})  # {task: m} over grasp_threshold_m: the toy
    # is 6.4 cm across, its grips' thumb-finger gaps 5.8-7.5 cm, which 5 cm never closes (docs/closed-loop.md)
    push_m_by_task: dict[str, float] = param({"toy": 0.0})  # {task: m} over push_m: pushed along the carry, the
    # toy's fingers run ahead of it and drop it (docs/closed-loop.md); {} pushes the toy too
    hand_orientation_cost: float = param(0.05, ge=0)  # IK prior towards the in-scene demo's retargeted hand at
    # its press (0 = off; docs/closed-loop.md)
    hand_orientation_follows_object: bool = param(False)  # true: that prior turned by the object's observed yaw
    # vs the in-scene demo's (no gain measured: docs/alignment-and-policy.md)
    start_object: str = param("grasp", choices=("grasp", "anchor"))  # start=demo relative to: grasp (a pick and
    # place's picked object, the toy; else the anchor) | anchor (the anchor prompt's object: the toy's bowl)
    grasp_closure: str = param("threshold", choices=GRASP_CLOSURES)  # object: a pick and place's hand closes on
    # the picked object's points (the toy) when the predicted thumb and a finger straddle it
    # (aina_pipe.robot.closure) | threshold: AINA's heuristic
    closure_reach_m: float = param(0.015, gt=0)  # object: a pair engages within this of the object's width, m
    closure_squeeze_m: float = param(0.005, ge=0)  # object: each fingertip commanded this far inside its surface, m
    closure_release_m: float = param(0.01, gt=0)  # object: released when the prediction opens by this much, m
    grip_centring_m: float = param(0.03, ge=0)  # a pick (the toy): the predicted grip moved in the table plane
    # onto the picked object's centre as it comes down through the band 1-2x this above the object's top, m
    # (aina_pipe.robot.approach; docs/closed-loop.md); 0 = off: the grip where the fingertips put it
    contact_radius_m: float = param(RetargetParams.contact_radius_m, gt=0)  # a fingertip this near its object
    # touches it: a demo start and a replay begin 1 s before a training episode's first such frame (pipeline.yaml
    # links it to the retarget stage's)
    layout: dict = param(SceneLayout().as_dict())  # the in-scene layout (pipeline.yaml links it to `layout:`)
    perception: dict = param(perception_defaults())  # obs=perception: {segment, track, unproject: that stage's
    # parameters}; pipeline.yaml links them to the stages', so the robot perceives as the dataset does
    perception_stride_px: int = param(2, ge=1)  # obs=perception: the plane fit and clusters from every
    # stride-th pixel (the segment stage: every pixel; 4x faster)
    jobs: int = param(2, ge=1)  # episodes in parallel processes (results do not depend on it: not in the cache
    # key)

    def check(self) -> None:
        missing = [k for k in PERCEPTION_STAGES if k not in self.perception]
        unknown = [k for k in self.perception if k not in PERCEPTION_STAGES]
        if missing or unknown:
            raise ParamError(f"{self.stage}.perception: must map exactly {', '.join(PERCEPTION_STAGES)} to their "
                             f"parameters (missing {missing}, unknown {unknown})")
        checked = {k: cls.from_config(self.perception[k]).to_dict() for k, cls in PERCEPTION_STAGES.items()}
        object.__setattr__(self, "perception", checked)
        object.__setattr__(self, "layout", checked_layout(self.stage, self.layout))
        for name, ok, rule in (("grasp_threshold_m_by_task", lambda v: v > 0, "> 0"),
                               ("push_m_by_task", lambda v: v >= 0, ">= 0")):
            bad = {t: v for t, v in getattr(self, name).items() if not ok(v)}
            if bad:
                raise ParamError(f"{self.stage}.{name}={bad!r}: each value must be {rule} (m)")


@dataclass(frozen=True)
class EvaluateParams(RolloutParams):
    """Closed-loop rollouts: the robot in the task scene, policy -> grasp heuristic -> IK -> physics."""

    stage = "evaluate"

    episodes: int = param(50, ge=1)  # episodes (seeds seed0 ..)
    videos: int = param(2, ge=0)  # mp4s of the first episodes
    rerun_episodes: int = param(3, ge=0)  # episodes logged to the Rerun recording


@dataclass(frozen=True)
class ReplayParams(RolloutParams):
    """The data's ceiling: every training episode executed as the dataset holds it, through the
    evaluation's rollout (pipeline.yaml links the shared settings to evaluate's)."""

    stage = "replay"

    obs: str = param("oracle", choices=OBSERVATIONS)  # the data's ceiling, not perception's (obs=perception
    # costs ~30 s an episode)
    seeds: int = param(10, ge=1)  # placements per training episode: seed0 .. + seeds - 1
    episodes: str = param("all", choices=("all", "in_scene", "aligned", "fixed_offset", "train", "val"))  # which
    # training episodes: by source (in_scene | aligned | fixed_offset) or split (train | val)
    register: str = param("phases", choices=("phases", "anchor"))  # phases: a pick and place (the toy) follows
    # the picked object until it grasps it, the anchor (its bowl) while it carries and drops it | anchor: every
    # frame by the anchor object
    grasp_reference: str = param("cloud", choices=("cloud", "hand"))  # phases: an aligned pick's object where its
    # own points are | hand: under its grip as the in-scene demo's is under its own
