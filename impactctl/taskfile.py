"""Task files: YAML → validated pydantic models, every problem reported as ``FILE:LINE:COL: path: message``.

The contract is DESIGN.md §4 (documented field by field in ``docs/taskfile.md``). Loading runs in phases
and collects *all* problems before raising one :class:`~impactctl.errors.TaskFileError`:

1. YAML: syntax errors (at the problem mark), duplicate keys, non-finite numbers (``.nan``, ``.inf``).
2. Schema: each section validated with pydantic (strict types, ``extra="forbid"``); each step with the
   ``Step`` model of its skill, found through the registry (:mod:`impactctl.skills.registry`).
3. Cross-checks against the cell description (:func:`impactctl.robot.description.load_description`):
   arm and object names, joint-vector lengths and limits, who holds which object at each step.
4. Each clean step's ``Skill.check(step, task)``; a :class:`~impactctl.skills.base.StepIssue` is
   reported at ``steps[i].<field>``.

Pydantic error locations are mapped back to YAML node marks: a wrong value is reported at the value, an
unknown key at the key, a missing field at the mapping that lacks it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, SerializeAsAny, field_validator, model_validator

from impactctl.errors import ErrorLocation, TaskFileError
from impactctl.skills.base import StepModel
from impactctl.skills.steps import PoseSpec

if TYPE_CHECKING:
    from impactctl.robot.description import CellDescription

__all__ = ["CheckedStep", "ControllerOptions", "FixtureSpec", "ObjectSpec", "PlannerOptions", "SimOptions",
           "TaskCheck", "TaskFile", "check_taskfile", "load_taskfile", "parse_taskfile", "resolve_cell"]

PositiveFloat = Annotated[float, Field(gt=0)]
PositiveVec3 = tuple[PositiveFloat, PositiveFloat, PositiveFloat]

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
        size: Edge lengths x, y, z of the box [m], each > 0.
        mass: Mass [kg], > 0.
        inertia: Principal moments of inertia about the CoM along the box axes [kg m^2]; default: the
            uniform box (see :meth:`principal_inertia`).
        friction: Coulomb friction coefficient (>= 0).
        restitution: Coefficient of restitution in [0, 1].
        pose: World pose of the box centre (= CoM) [m, rad]; exclusive with ``held_by``.
        held_by: Name of the arm whose tool holds the object at the start; exclusive with ``pose``.
    """

    size: PositiveVec3
    mass: PositiveFloat
    inertia: PositiveVec3 | None = None
    friction: float = Field(0.6, ge=0)
    restitution: float = Field(0.1, ge=0, le=1)
    pose: PoseSpec | None = None
    held_by: str | None = None

    @field_validator("inertia")
    @classmethod
    def _inertia(cls, value):
        if value is not None:
            _check_inertia(value)
        return value

    @model_validator(mode="after")
    def _placement(self):
        if (self.pose is None) == (self.held_by is None):
            raise ValueError("give exactly one of `pose` (resting in the world) or `held_by` (attached to an "
                             "arm's tool)")
        return self

    def principal_inertia(self) -> tuple[float, float, float]:
        """Principal moments [kg m^2]: ``inertia`` if given, else the uniform box m/12 (b² + c²), ..."""
        if self.inertia is not None:
            return tuple(float(v) for v in self.inertia)  # type: ignore[return-value]
        a, b, c = self.size
        k = self.mass / 12.0
        return (k * (b * b + c * c), k * (a * a + c * c), k * (a * a + b * b))


class FixtureSpec(_Spec):
    """Static geometry (also used for collision checking).

    Attributes:
        kind: ``box`` (a solid box: table, obstacle) or ``container`` (an open-top box with walls and floor).
        size: Outer edge lengths x, y, z [m], each > 0.
        wall: Wall and floor thickness of a container [m]; > 0 and < half the smaller horizontal size;
            default 0.01 for containers, not allowed for boxes.
        pose: World pose of the centre of the outer bounding box [m, rad].
        friction: Coulomb friction coefficient (>= 0).
    """

    kind: Literal["box", "container"]
    size: PositiveVec3
    wall: float | None = Field(None, validate_default=True)
    pose: PoseSpec
    friction: float = Field(0.6, ge=0)

    @field_validator("wall")
    @classmethod
    def _wall(cls, value, info):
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


class PlannerOptions(_Spec):
    """Options of the kinodynamic BiRRT (paper sec. III).

    Attributes:
        steering: ``dimit`` (acceleration-limited, double-integrator minimum time) or ``ruckig``
            (jerk-limited).
        seed: Seed of the planner's random generator (same seed ⇒ same plan).
        time_budget_s: Wall-clock budget per planning query [s].
        max_iterations: Maximum tree extensions per query.
        edge_resolution_rad: Maximum joint-space step between collision checks along an edge [rad].
        ik_solutions: Number of IK solutions tried per task-space via-point.
        shortcut_iterations: Shortcutting passes on the found path.
        acceleration_fraction: Fraction of the joint acceleration limits the planner may use; the rest
            is headroom for the tracking controller (which enforces the full limits).
    """

    steering: Literal["dimit", "ruckig"] = "dimit"
    seed: int = Field(0, ge=0)
    time_budget_s: float = Field(2.0, gt=0)
    max_iterations: int = Field(5000, ge=1)
    edge_resolution_rad: float = Field(0.02, gt=0)
    ik_solutions: int = Field(4, ge=1)
    shortcut_iterations: int = Field(200, ge=0)
    acceleration_fraction: float = Field(0.9, gt=0, le=1)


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
    def _rate(cls, value):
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
    """A validated task file. Build it with :func:`load_taskfile` (which also runs the cross-checks).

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
    planner: PlannerOptions = PlannerOptions()
    controller: ControllerOptions = ControllerOptions()
    sim: SimOptions = SimOptions()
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

    def cell_description(self) -> "CellDescription":
        """The cell description (loaded once, cached). Raises TaskFileError/RobotModelError."""
        if self._description is None:
            from impactctl.robot.description import load_description
            self._description = load_description(self.cell_path_or_name())
        return self._description

    def with_source(self, source: str | Path | None, base_dir: str | Path | None = None) -> "TaskFile":
        """Set where the file came from (used by the loader); returns self."""
        self._source = None if source is None else Path(source).resolve()
        self._base_dir = None if base_dir is None else Path(base_dir).resolve()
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


@dataclass(frozen=True)
class CheckedStep:
    """A step that passed schema validation: its index in ``steps`` and its model."""

    index: int
    step: StepModel


@dataclass(frozen=True)
class TaskCheck:
    """Everything ``impactctl validate`` reports about one file.

    Attributes:
        file: The file as named by the caller.
        errors: Every located problem, sorted by position (empty when valid).
        task: The task file when valid, else None.
        cell: The ``cell`` value when it is a string, else None.
        steps: The steps that passed schema validation (all steps when valid).
    """

    file: str
    errors: tuple[ErrorLocation, ...]
    task: TaskFile | None
    cell: str | None
    steps: tuple[CheckedStep, ...]

    @property
    def valid(self) -> bool:
        return not self.errors and self.task is not None

    def raise_for_errors(self) -> TaskFile:
        """The task file, or raise TaskFileError with every problem."""
        if self.task is None or self.errors:
            raise TaskFileError(self.errors, hint="the task file format is described in docs/taskfile.md")
        return self.task


def check_taskfile(path: str | Path) -> TaskCheck:
    """Read and check a task file without raising for its problems (``impactctl validate``)."""
    from impactctl import _taskcheck  # the checking machinery (YAML marks, cross-checks)

    return _taskcheck.check_file(path)


def load_taskfile(path: str | Path) -> TaskFile:
    """Read and validate a task file. Raises TaskFileError listing every problem (``FILE:LINE:COL: ...``)."""
    return check_taskfile(path).raise_for_errors()


def parse_taskfile(text: str, file: str = "<string>", base_dir: str | Path | None = None) -> TaskFile:
    """Validate task-file YAML text (relative ``cell:`` paths resolve against ``base_dir``, default cwd)."""
    from impactctl import _taskcheck

    return _taskcheck.check_text(text, file, source=None, base_dir=base_dir).raise_for_errors()
