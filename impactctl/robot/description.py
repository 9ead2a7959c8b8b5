"""Schema of the robot/cell description files ``robots/*.yaml`` (pydantic, no Pinocchio).

A description names one or more arms; each arm points at an example-robot-data URDF/SRDF, places its base
in the world, names the tool frame and carries the datasheet limits and rated payload. Joint position
limits come from the URDF. This module stays light (yaml, pydantic, xml.etree) so that ``impactctl validate`` does not
import Pinocchio; the kinematic model is built by :mod:`impactctl.robot.cell`.

Built-in names (``panda``, ``dual_panda``) resolve to the files shipped as the package
``impactctl.robots``; anything else is a path (absolute, or relative to ``base_dir``).
"""

from __future__ import annotations

import importlib.metadata
import importlib.resources
import math
import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from impactctl.errors import ErrorLocation, RobotModelError, TaskFileError

ERD_DISTRIBUTION = "example-robot-data"
_ERD_SHARE = "cmeel.prefix/share"
_MOVABLE = ("revolute", "prismatic", "continuous")


# --------------------------------------------------------------------------------------------- files
@lru_cache(maxsize=1)
def erd_share_dir() -> Path:
    """``<prefix>/share`` of the installed example-robot-data (Pinocchio's ``package_dirs``)."""
    try:
        dist = importlib.metadata.distribution(ERD_DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError as exc:
        raise RobotModelError("the example-robot-data package is not installed",
                              hint="pip install 'example-robot-data>=6,<7'") from exc
    share = Path(str(dist.locate_file(_ERD_SHARE)))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise RobotModelError(f"example-robot-data has no robots directory under {share}",
                              hint="reinstall example-robot-data 6 (the cmeel wheel)")
    return share


def erd_robots_dir() -> Path:
    """``<prefix>/share/example-robot-data/robots``: URDF/SRDF paths in descriptions are relative to it."""
    return erd_share_dir() / "example-robot-data" / "robots"


def builtin_names() -> list[str]:
    """Names of the descriptions shipped with the package (``impactctl robots``)."""
    root = importlib.resources.files("impactctl.robots")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def resolve_description_path(name_or_path: str | Path, base_dir: str | Path | None = None) -> Path:
    """A built-in name, or a path (absolute, or relative to ``base_dir``, default: the current directory)."""
    text = str(name_or_path)
    if "/" not in text and "\\" not in text and not text.endswith((".yaml", ".yml")):
        candidate = importlib.resources.files("impactctl.robots") / f"{text}.yaml"
        if candidate.is_file():
            return Path(str(candidate))
        raise RobotModelError(f"unknown robot cell {text!r}",
                              hint=f"built-in cells: {', '.join(builtin_names())}; or give a path to a .yaml file")
    path = Path(text)
    if not path.is_absolute():
        path = Path(base_dir or ".") / path
    if not path.is_file():
        raise RobotModelError(f"robot description file {path} does not exist",
                              hint=f"built-in cells: {', '.join(builtin_names())}")
    return path.resolve()


# --------------------------------------------------------------------------------------------- schema
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class Pose(_Strict):
    """A rigid transform: ``position`` [m] and roll-pitch-yaw ``rpy`` [rad] (R = Rz(y) Ry(p) Rx(r))."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _positive_list(name: str, values: list[float]) -> list[float]:
    for i, v in enumerate(values):
        if not v > 0.0:
            raise ValueError(f"{name}[{i}] = {v} must be > 0")
    return values


class ArmLimits(_Strict):
    """Joint and Cartesian limits (the Franka FCI datasheet for the Panda); joint position limits come from the URDF.

    Attributes:
        velocity: Joint velocity limits [rad/s].
        acceleration: Joint acceleration limits [rad/s^2].
        jerk: Joint jerk limits [rad/s^3] (optional).
        torque: Joint torque limits [N m] (optional).
        ee_linear_velocity: Tool point speed limit [m/s].
        ee_angular_velocity: Tool angular speed limit [rad/s].
    """

    velocity: list[float]
    acceleration: list[float]
    jerk: list[float] | None = None
    torque: list[float] | None = None
    ee_linear_velocity: float = Field(gt=0.0)
    ee_angular_velocity: float = Field(gt=0.0)

    @field_validator("velocity", "acceleration", "jerk", "torque")
    @classmethod
    def _positive(cls, v: list[float] | None, info: ValidationInfo) -> list[float] | None:
        return None if v is None else _positive_list(str(info.field_name), v)


class ArmDescription(_Strict):
    """One arm of a cell.

    Attributes:
        urdf, srdf: Paths relative to example-robot-data's ``share/example-robot-data/robots``.
        base: World pose of the arm's root link (world <- base).
        tool_frame: URDF frame in which ``tool_offset`` is expressed.
        tool_offset: Extra offset of the tool point from ``tool_frame``.
        home: Home configuration [rad] (one value per unlocked joint).
        locked_joints: Joints removed from the model, with the position they are locked at
            (the Panda fingers: [m]).
        limits: See :class:`ArmLimits`.
        payload_kg: Rated payload at the tool [kg] (the Franka Panda: 3 kg). ``impactctl validate``
            refuses an object heavier than the payload of the arms that carry it.
    """

    urdf: str
    srdf: str
    base: Pose = Pose()
    tool_frame: str
    tool_offset: Pose = Pose()
    home: list[float]
    locked_joints: dict[str, float] = Field(default_factory=dict)
    limits: ArmLimits
    payload_kg: float = Field(gt=0.0)

    @model_validator(mode="after")
    def _lengths(self) -> ArmDescription:
        n = len(self.home)
        for field in ("velocity", "acceleration", "jerk", "torque"):
            values = getattr(self.limits, field)
            if values is not None and len(values) != n:
                raise ValueError(f"limits.{field} has {len(values)} entries but home has {n} (one per joint)")
        return self


class CellDescription(_Strict):
    """A robot cell: arms (ordered as in the file) and whether arm-arm collisions are checked."""

    name: str
    summary: str = ""
    arms: dict[str, ArmDescription] = Field(min_length=1)
    arm_arm_collision: bool = True
    _source: Path | None = PrivateAttr(default=None)

    @property
    def source(self) -> Path | None:
        """The file this description was read from."""
        return self._source

    @property
    def arm_names(self) -> list[str]:
        return list(self.arms)


# --------------------------------------------------------------------------------------------- URDF facts
@lru_cache(maxsize=16)
def urdf_joints(urdf_path: str) -> tuple[tuple[str, str, float, float], ...]:
    """Movable joints of a URDF in file order: (name, type, lower, upper) — read with xml.etree."""
    try:
        root = ET.parse(urdf_path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise RobotModelError(f"cannot read URDF {urdf_path}: {exc}") from exc
    out = []
    for joint in root.iter("joint"):
        jtype = joint.get("type", "")
        if jtype not in _MOVABLE:
            continue
        lim = joint.find("limit")
        lo = float(lim.get("lower", "-inf")) if lim is not None else -math.inf
        hi = float(lim.get("upper", "inf")) if lim is not None else math.inf
        out.append((joint.get("name", ""), jtype, lo, hi))
    return tuple(out)


@lru_cache(maxsize=16)
def urdf_frames(urdf_path: str) -> frozenset[str]:
    """Link and joint names of a URDF (valid ``tool_frame`` values)."""
    try:
        root = ET.parse(urdf_path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise RobotModelError(f"cannot read URDF {urdf_path}: {exc}") from exc
    return frozenset([e.get("name", "") for e in root.iter("link")] + [e.get("name", "") for e in root.iter("joint")])


def _check_arm_files(arm_name: str, arm: ArmDescription, problems: list[tuple[tuple, str]]) -> None:
    where = ("arms", arm_name)
    robots = erd_robots_dir()
    urdf = robots / arm.urdf
    srdf = robots / arm.srdf
    if not urdf.is_file():
        problems.append((where + ("urdf",), f"no URDF {arm.urdf} in example-robot-data ({robots})"))
        return
    if not srdf.is_file():
        problems.append((where + ("srdf",), f"no SRDF {arm.srdf} in example-robot-data ({robots})"))
    joints = urdf_joints(str(urdf))
    names = [j[0] for j in joints]
    for jname, value in arm.locked_joints.items():
        if jname not in names:
            problems.append((where + ("locked_joints", jname),
                             f"URDF has no movable joint {jname!r}; movable: {names}"))
        elif not math.isfinite(value):
            problems.append((where + ("locked_joints", jname), f"{value} is not finite"))
    free = [j for j in joints if j[0] not in arm.locked_joints]
    if len(arm.home) != len(free):
        problems.append((where + ("home",), f"home has {len(arm.home)} entries, the URDF has {len(free)} unlocked "
                         f"joints ({', '.join(j[0] for j in free)})"))
        return
    for i, ((jname, _, lo, hi), value) in enumerate(zip(free, arm.home, strict=True)):
        if not lo <= value <= hi:
            problems.append((where + ("home", i), f"home[{i}] = {value} is outside the URDF limits of {jname} "
                             f"[{lo}, {hi}]"))
    if arm.tool_frame not in urdf_frames(str(urdf)):
        problems.append((where + ("tool_frame",), f"URDF has no frame {arm.tool_frame!r}"))


# --------------------------------------------------------------------------------------------- YAML + locations
def _marks(node: yaml.Node, path: tuple, out: dict) -> None:
    """Map every YAML path to a mark: a mapping entry to its key, a sequence item to the item."""
    out.setdefault(path, node.start_mark)
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            name = key.value if isinstance(key, yaml.ScalarNode) else repr(key.value)
            out[path + (name,)] = key.start_mark
            _marks(value, path + (name,), out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _marks(item, path + (i,), out)


def _path_str(loc: tuple) -> str:
    s = ""
    for part in loc:
        s += f"[{part}]" if isinstance(part, int) else (f".{part}" if s else str(part))
    return s


def _locate(file: str, marks: dict, loc: tuple, message: str) -> ErrorLocation:
    loc = tuple(p for p in loc if p not in ("function-after", "function-before"))
    probe = loc
    while probe and probe not in marks:
        probe = probe[:-1]
    mark = marks.get(probe) or marks.get(())
    line, col = (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)
    return ErrorLocation(file, line, col, _path_str(loc), message)


def parse_description(text: str, file: str = "<string>") -> CellDescription:
    """Validate description YAML text; every problem is reported as ``FILE:LINE:COL: path: message``."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line, col = (mark.line + 1, mark.column + 1) if mark is not None else (1, 1)
        raise TaskFileError([ErrorLocation(file, line, col, "", f"invalid YAML: {exc}")]) from None
    except (RecursionError, ValueError, TypeError, AttributeError, OverflowError) as exc:  # deep nesting, bad tags
        raise TaskFileError([ErrorLocation(file, 1, 1, "", f"invalid YAML: {type(exc).__name__}: {exc}"[:300])],
                            hint="see robots/panda.yaml for the schema") from None
    marks: dict = {}
    if node is not None:
        _marks(node, (), marks)
    if not isinstance(data, dict):
        raise TaskFileError([ErrorLocation(file, 1, 1, "", "a robot description must be a YAML mapping")])
    try:
        desc = CellDescription.model_validate(data)
    except ValidationError as exc:
        errors = []
        for err in exc.errors():
            msg = err["msg"]
            if err["type"] == "extra_forbidden":
                msg = f"unknown key {err['loc'][-1]!r}"
            elif err["type"] == "finite_number":
                msg = f"{err.get('input')!r} is not a finite number"
            errors.append(_locate(file, marks, tuple(err["loc"]), msg.removeprefix("Value error, ")))
        raise TaskFileError(errors, hint="see robots/panda.yaml for the schema") from None
    problems: list[tuple[tuple, str]] = []
    for arm_name, arm in desc.arms.items():
        _check_arm_files(arm_name, arm, problems)
    if problems:
        raise TaskFileError([_locate(file, marks, loc, msg) for loc, msg in problems])
    return desc


def load_description(name_or_path: str | Path, base_dir: str | Path | None = None) -> CellDescription:
    """Read and validate a cell description (a built-in name or a path); raises TaskFileError."""
    path = resolve_description_path(name_or_path, base_dir)
    try:
        stat = path.stat()
    except OSError as exc:
        raise RobotModelError(f"cannot read robot description {path}: {exc}") from exc
    return _load_file(path, stat.st_mtime_ns, stat.st_size)


#: Largest description file read [bytes].
MAX_DESCRIPTION_BYTES = 1024 * 1024


@lru_cache(maxsize=32)
def _load_file(path: Path, mtime_ns: int, size: int) -> CellDescription:
    """One parse per file version (``validate`` and every later stage share it; descriptions are frozen)."""
    if size > MAX_DESCRIPTION_BYTES:
        raise RobotModelError(f"robot description {path} is larger than {MAX_DESCRIPTION_BYTES // 1024} KB",
                              hint="is `cell:` the right file?")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotModelError(f"cannot read robot description {path}: {exc}"[:300],
                              hint="a description is a UTF-8 YAML file like robots/panda.yaml") from None
    desc = parse_description(text, str(path))
    desc._source = path
    return desc


def description_summary(desc: CellDescription) -> dict[str, Any]:
    """A JSON-friendly summary (``impactctl robots``)."""
    return {"name": desc.name, "summary": desc.summary, "arms": desc.arm_names,
            "source": None if desc.source is None else str(desc.source)}
