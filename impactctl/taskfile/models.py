"""The task file's data: objects, fixtures, controller and simulation options, and the whole file.

The contract is documented field by field in ``docs/taskfile.md``. Every model is frozen and forbids
unknown keys; :mod:`impactctl.taskfile.check` builds them from YAML with every problem located. The
``planner:`` section is generated from the library's options (:mod:`impactctl.taskfile.planner`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    SerializeAsAny,
    ValidationInfo,
    field_validator,
    model_validator,
)

from impactctl.robot.description import CellDescription, load_description
from impactctl.taskfile.planner import PlannerOptions
from impactctl.taskfile.step import PoseSpec, StepModel

__all__ = ["ControllerOptions", "ENTRY_MODELS", "FixtureSpec", "ObjectSpec", "SECTION_MODELS", "SimOptions",
           "TOP_LEVEL_KEYS", "TaskFile", "resolve_cell"]

#: Physical ranges where values enter (outside them the mechanics divides by ~0 or overflows).
OBJECT_SIZE_M = (1e-3, 10.0)
OBJECT_MASS_KG = (1e-3, 1000.0)
INERTIA_KG_M2 = (1e-12, 1e6)
FIXTURE_SIZE_M = (1e-4, 100.0)
MAX_FRICTION = 10.0

ObjectLength = Annotated[float, Field(ge=OBJECT_SIZE_M[0], le=OBJECT_SIZE_M[1])]
Moment = Annotated[float, Field(ge=INERTIA_KG_M2[0], le=INERTIA_KG_M2[1])]
FixtureLength = Annotated[float, Field(ge=FIXTURE_SIZE_M[0], le=FIXTURE_SIZE_M[1])]

# Relative slack of the inertia triangle inequality: a thin plate meets it with equality.
_TRIANGLE_RTOL = 1e-9


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _check_inertia(inertia: tuple[float, float, float]) -> None:
    """Principal moments of a rigid body satisfy I_a + I_b >= I_c for every permutation."""
    names = ("Ixx", "Iyy", "Izz")
    for c in range(3):
        a, b = (i for i in range(3) if i != c)
        if inertia[a] + inertia[b] < inertia[c] * (1.0 - _TRIANGLE_RTOL):
            raise ValueError(
                f"inertia violates the triangle inequality: {names[a]} + {names[b]} = "
                f"{inertia[a] + inertia[b]:.6g} < {names[c]} = {inertia[c]:.6g} [kg m^2]; no rigid body has "
                f"these principal moments (omit `inertia` for a uniform box)")


class ObjectSpec(_Spec):
    """A movable rigid box (parcel).

    Attributes:
        size: Edge lengths x, y, z of the box [m], each in [0.001, 10].
        mass: Mass [kg] in [0.001, 1000] (the arms that carry it must have the payload, ``payload_kg``
            of the cell).
        inertia: Principal moments of inertia about the CoM along the box axes [kg m^2], each in
            [1e-12, 1e6]; default: the uniform box (see :meth:`principal_inertia`).
        friction: Coulomb friction coefficient in [0, 10].
        restitution: Coefficient of restitution in [0, 1].
        pose: World pose of the box centre (= CoM) [m, rad]; exclusive with ``held_by``.
        held_by: Name of the arm whose tool holds the object at the start; exclusive with ``pose``.
    """

    size: tuple[ObjectLength, ObjectLength, ObjectLength]
    mass: float = Field(ge=OBJECT_MASS_KG[0], le=OBJECT_MASS_KG[1])
    inertia: tuple[Moment, Moment, Moment] | None = None
    friction: float = Field(0.6, ge=0, le=MAX_FRICTION)
    restitution: float = Field(0.1, ge=0, le=1)
    pose: PoseSpec | None = None
    held_by: str | None = None

    @field_validator("inertia")
    @classmethod
    def _inertia(cls, value: tuple[float, float, float] | None) -> tuple[float, float, float] | None:
        if value is not None:
            _check_inertia(value)
        return value

    @model_validator(mode="after")
    def _placement(self) -> ObjectSpec:
        if (self.pose is None) == (self.held_by is None):
            raise ValueError("give exactly one of `pose` (resting in the world) or `held_by` (attached to an "
                             "arm's tool)")
        return self

    def principal_inertia(self) -> tuple[float, float, float]:
        """Principal moments [kg m^2]: ``inertia`` if given, else the uniform box m/12 (b² + c²), ..."""
        if self.inertia is not None:
            return (float(self.inertia[0]), float(self.inertia[1]), float(self.inertia[2]))
        a, b, c = self.size
        k = self.mass / 12.0
        return (k * (b * b + c * c), k * (a * a + c * c), k * (a * a + b * b))


class FixtureSpec(_Spec):
    """Static geometry (also used for collision checking).

    Attributes:
        kind: ``box`` (a solid box: table, obstacle) or ``container`` (an open-top box with walls and floor).
        size: Outer edge lengths x, y, z [m], each in [0.0001, 100].
        wall: Wall and floor thickness of a container [m]; > 0 and < half the smaller horizontal size;
            default 0.01 for containers, not allowed for boxes.
        pose: World pose of the centre of the outer bounding box [m, rad].
        friction: Coulomb friction coefficient in [0, 10].
    """

    kind: Literal["box", "container"]
    size: tuple[FixtureLength, FixtureLength, FixtureLength]
    wall: float | None = Field(None, validate_default=True)
    pose: PoseSpec
    friction: float = Field(0.6, ge=0, le=MAX_FRICTION)

    @field_validator("wall")
    @classmethod
    def _wall(cls, value: float | None, info: ValidationInfo) -> float | None:
        kind, size = info.data.get("kind"), info.data.get("size")
        if kind == "box":
            if value is not None:
                raise ValueError("`wall` applies to `kind: container` only")
            return None
        if kind != "container":
            return value
        if value is None:
            value = 0.01
        if not value > 0:
            raise ValueError(f"wall thickness must be > 0 [m], got {value}")
        if size is not None and not value < 0.5 * min(size[0], size[1]):
            raise ValueError(f"wall thickness {value} m must be < half the smaller horizontal size "
                             f"({0.5 * min(size[0], size[1]):.6g} m) so that the container has an inside")
        return value


class ControllerOptions(_Spec):
    """Gains of the QP posture tracker (paper sec. VII-A).

    Attributes:
        kp: Position gain [1/s^2].
        kd: Velocity gain [1/s].
        rate_hz: Control rate [Hz]; fixed at 1000 (the paper's 1 kHz QP).
    """

    kp: float = Field(400.0, gt=0)
    kd: float = Field(40.0, gt=0)
    rate_hz: int = 1000

    @field_validator("rate_hz")
    @classmethod
    def _rate(cls, value: int) -> int:
        if value != 1000:
            raise ValueError(f"the tracking controller runs at a fixed 1000 Hz (1 ms physics step); only "
                             f"rate_hz: 1000 is allowed, got {value}")
        return value


class SimOptions(_Spec):
    """Simulation options.

    Attributes:
        settle_time_s: Time simulated after the last step so objects come to rest [s].
        gui: Open the PyBullet GUI instead of running headless (DIRECT).
        real_time: Pace the simulation at wall-clock speed.
    """

    settle_time_s: float = Field(1.5, ge=0)
    gui: bool = False
    real_time: bool = False


class TaskFile(_Spec):
    """A validated task file. Build it with :func:`impactctl.taskfile.load_taskfile` (which also runs the
    cross-checks).

    Attributes:
        cell: A built-in cell name (``panda``, ``dual_panda``) or a path relative to the task file.
        description: Free text.
        objects: Movable objects by name.
        fixtures: Static geometry by name.
        steps: The skill steps in execution order (each an instance of its skill's ``Step`` model).
        planner, controller, sim: Options, with defaults.
    """

    cell: str
    description: str | None = None
    objects: dict[str, ObjectSpec] = Field(default_factory=dict)
    fixtures: dict[str, FixtureSpec] = Field(default_factory=dict)
    steps: list[SerializeAsAny[StepModel]] = Field(min_length=1)
    planner: PlannerOptions = Field(default_factory=PlannerOptions)
    controller: ControllerOptions = ControllerOptions.model_validate({})
    sim: SimOptions = SimOptions.model_validate({})
    _source: Path | None = PrivateAttr(default=None)
    _base_dir: Path | None = PrivateAttr(default=None)
    _description: Any = PrivateAttr(default=None)

    @property
    def source(self) -> Path | None:
        """The task file this was read from (absolute), or None when built in memory."""
        return self._source

    @property
    def base_dir(self) -> Path:
        """Directory relative paths in the file (``cell:``) resolve against: the file's directory."""
        if self._base_dir is not None:
            return self._base_dir
        return self._source.parent if self._source is not None else Path.cwd()

    def cell_path_or_name(self) -> str | Path:
        """``cell`` as a built-in name (str) or an absolute path (a value with ``/`` or a .yaml suffix)."""
        return resolve_cell(self.cell, self.base_dir)

    def cell_description(self) -> CellDescription:
        """The cell description (loaded once, cached). Raises TaskFileError/RobotModelError."""
        if self._description is None:
            self._description = load_description(self.cell_path_or_name())
        return self._description

    def with_source(self, source: str | Path | None, base_dir: str | Path | None = None) -> TaskFile:
        """Set where the file came from (used by the loader); returns self."""
        self._source = None if source is None else Path(source).resolve()
        self._base_dir = None if base_dir is None else Path(base_dir).resolve()
        return self

    def with_description(self, description: CellDescription) -> TaskFile:
        """Cache the already loaded cell description (used by the checker); returns self."""
        self._description = description
        return self


def resolve_cell(cell: str, base_dir: str | Path) -> str | Path:
    """A built-in cell name stays a str; a path (with ``/`` or a .yaml suffix) becomes absolute."""
    if "/" in cell or "\\" in cell or cell.endswith((".yaml", ".yml")):
        path = Path(cell)
        return path if path.is_absolute() else (Path(base_dir) / path).resolve()
    return cell


#: Named entries validated one by one (so one bad object does not hide the others), and option sections.
ENTRY_MODELS: dict[str, type[BaseModel]] = {"objects": ObjectSpec, "fixtures": FixtureSpec}
SECTION_MODELS: dict[str, type[BaseModel]] = {"planner": PlannerOptions, "controller": ControllerOptions,
                                              "sim": SimOptions}
TOP_LEVEL_KEYS = tuple(TaskFile.model_fields)
