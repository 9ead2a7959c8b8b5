"""Step models of the built-in skills (the task-file contract, documented in ``docs/taskfile.md``).

Each built-in skill's ``Step`` class is defined here so that ``impactctl validate`` can check a task file
without importing the skills' numerical code. Field units are in brackets. Cross-field checks that need
the whole task file (robot and object names, who holds what, from each model's ``holding``) live in
:mod:`impactctl.taskfile.crosscheck`; physics checks in each skill's ``check``. The step contract
(``StepModel``, ``PoseSpec``) is :mod:`impactctl.taskfile.step`, re-exported here.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from impactctl.taskfile.step import Holding, PoseSpec, StepModel, Vec3

__all__ = ["BoxStep", "GrabStep", "MoveStep", "PickStep", "PlaceStep", "PlaceTarget", "PoseSpec", "TossRobustness",
           "TossStep", "TossTarget", "TossWeights"]


class TossTarget(BaseModel):
    """Landing target: the CoM position at landing [m] and, optionally, the landing orientation [rad]."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    position: Vec3
    rpy: Vec3 | None = None


class TossWeights(BaseModel):
    """Weights w1, w2, w3 of the release-state optimisation (eq. 12)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    position: float = Field(default=1000.0, ge=0)
    orientation: float = Field(default=0.0, ge=0)
    velocity: float = Field(default=1.0, ge=0)


class TossRobustness(BaseModel):
    """Release chosen for robustness: minimise the landing dispersion under a release-time error of std
    ``release_jitter_s`` [s] (``impactctl.skills.toss_robust``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    release_jitter_s: float = Field(ge=0, allow_inf_nan=False)  # [s] std of the release-time error


class _OneOrTwoArms(StepModel):
    robot: str | None = None
    robots: list[str] | None = Field(None, min_length=1, max_length=2)

    @model_validator(mode="after")
    def _exactly_one(self) -> _OneOrTwoArms:
        if (self.robot is None) == (self.robots is None):
            raise ValueError("give exactly one of `robot` (one arm) or `robots` (a list of arms)")
        if self.robots is not None and len(set(self.robots)) != len(self.robots):
            raise ValueError("`robots` lists an arm twice")
        return self


class MoveStep(_OneOrTwoArms):
    """Reach a joint target ``q`` or a tool pose ``pose``, optionally with a joint velocity ``qd``."""

    skill: Literal["move"] = "move"
    q: list[float] | None = None  # [rad], stacked over `robots`
    pose: PoseSpec | None = None  # tool pose (single arm only)
    qd: list[float] | None = None  # [rad/s] velocity at the target, default 0

    @model_validator(mode="after")
    def _target(self) -> MoveStep:
        if (self.q is None) == (self.pose is None):
            raise ValueError("give exactly one of `q` (joint target) or `pose` (tool pose)")
        if self.pose is not None and self.robots is not None and len(self.robots) > 1:
            raise ValueError("`pose` targets one arm; use `q` for several arms")
        return self


class PickStep(StepModel):
    """Reach the object's top face with the suction tool and attach it at zero relative velocity."""

    holding: ClassVar[Holding | None] = "attach"
    skill: Literal["pick"] = "pick"
    robot: str
    object: str
    approach_height: float = Field(0.10, gt=0, le=0.5)  # [m] pre-grasp height above the top face


class PlaceTarget(BaseModel):
    """Where a placed object comes to rest: its CoM position [m] and, optionally, its yaw about world z [rad]."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    position: Vec3
    yaw: float | None = Field(None, ge=-math.pi, le=math.pi)


class PlaceStep(StepModel):
    """Carry a held object to ``target`` and let go of it at rest, just above its support (pick and place)."""

    holding: ClassVar[Holding | None] = "release"
    skill: Literal["place"] = "place"
    robot: str
    object: str
    target: PlaceTarget
    approach_height: float = Field(0.10, gt=0, le=0.5)  # [m] pre-place height of the tool above the release
    drop_height: float = Field(0.01, ge=0, le=0.05)  # [m] the object is let go this far above its rest
    tolerance_m: float = Field(0.02, gt=0)  # [m] rest position tolerance


class TossStep(_OneOrTwoArms):
    """Throw a held object so that its CoM lands at ``target`` with ``landing_velocity``."""

    holding: ClassVar[Holding | None] = "release"
    skill: Literal["toss"] = "toss"
    object: str
    target: TossTarget
    landing_velocity: Vec3 | None = None  # [m/s] desired CoM velocity at landing
    weights: TossWeights = TossWeights()
    release_delay_s: float = Field(0.0, ge=0, le=1.0)  # [s] release command issued this early
    tolerance_m: float = Field(0.02, gt=0)  # [m] landing position tolerance
    orientation_tolerance_rad: float = Field(0.26, gt=0, le=math.pi)  # [rad] landing vs target.rpy (~15 deg)
    speed_tolerance: float = Field(0.05, gt=0, le=1)  # relative landing-speed tolerance
    safe_q: list[float] | None = None  # [rad] back-to-safety target (default: home)
    robustness: TossRobustness | None = None  # release chosen for robustness (one arm)
    #: "cycle": the default throw released where the estimated cycle is shortest (one arm; skills/toss_cycle.py)
    objective: Literal["landing", "cycle"] = "landing"


class BoxStep(StepModel):
    """Tilt a resting parcel with one impulse about its far bottom edge (paper sec. VI)."""

    holding: ClassVar[Holding | None] = "contact"
    skill: Literal["box"] = "box"
    robot: str
    object: str
    tilt: float = Field(math.pi / 2, gt=0, le=math.pi)  # [rad] desired rotation about the pivot edge
    push_direction: tuple[float, float] | None = None  # world xy push direction; default: the skill chooses
    impact_height_ratio: float | None = Field(None, gt=0, lt=1)  # l / face height; default: the skill chooses
    energy_margin: float = Field(0.15, ge=0, le=2)  # relative extra kinetic energy over eq. 17's minimum
    safe_q: list[float] | None = None


class GrabStep(StepModel):
    """Two arms hit the parcel on opposite faces at the same instant and hold it (paper sec. V)."""

    holding: ClassVar[Holding | None] = "attach"
    skill: Literal["grab"] = "grab"
    robots: list[str] = Field(min_length=2, max_length=2)
    object: str
    impact_velocity: float = Field(0.2, gt=0, le=1.0)  # [m/s] along the face normals
    # [N] normal force each pad applies while holding; None: the grab chooses one that holds the parcel
    # (skills/grab.py squeeze_force_for: max(20 N, 1.5 m (g + a) / (2 μ))), refused if no force <= 80 N does
    squeeze_force: float | None = Field(None, gt=0, le=80)
    lift_height: float = Field(0.10, ge=0, le=0.5)  # [m]
    axis: Literal["x", "y", "auto"] = "auto"  # object axis whose faces are contacted
