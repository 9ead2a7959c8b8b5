"""Cross-checks of a schema-valid task file against its cell description, the step sequence, and each
step's ``Skill.check`` (phase 3 and 4 of :mod:`impactctl.taskfile`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from impactctl import scene
from impactctl.errors import ImpactError, TaskFileError
from impactctl.skills import registry
from impactctl.taskfile import CheckedStep, ObjectSpec, TaskFile, resolve_cell

if TYPE_CHECKING:
    from impactctl._taskcheck import _Document
    from impactctl.robot.description import CellDescription

# Step fields holding joint vectors stacked over the step's arms, and what they are checked against.
_JOINT_FIELDS = {"q": "position", "safe_q": "position", "qd": "velocity"}


@dataclass(frozen=True)
class _ArmInfo:
    """Joint facts of one arm: names, position limits [rad] (None if unknown), velocity limits [rad/s]."""

    joints: tuple[str, ...]
    q_min: tuple[float, ...] | None
    q_max: tuple[float, ...] | None
    v_max: tuple[float, ...]

    @property
    def dof(self) -> int:
        return len(self.v_max)


def _arm_infos(desc: "CellDescription") -> dict[str, _ArmInfo]:
    from impactctl.robot.description import erd_robots_dir, urdf_joints

    out: dict[str, _ArmInfo] = {}
    for name, arm in desc.arms.items():
        dof = len(arm.home)
        joints: tuple[str, ...] = tuple(f"joint {j + 1}" for j in range(dof))
        q_min = q_max = None
        try:
            free = [j for j in urdf_joints(str(erd_robots_dir() / arm.urdf)) if j[0] not in arm.locked_joints]
            if len(free) == dof:
                joints = tuple(j[0] for j in free)
                q_min, q_max = tuple(j[2] for j in free), tuple(j[3] for j in free)
        except ImpactError:
            pass  # the description loader reports unreadable URDFs
        out[name] = _ArmInfo(joints, q_min, q_max, tuple(arm.limits.velocity))
    return out


def _in_step(path: str, index: int) -> bool:
    head = f"steps[{index}]"
    return path == head or path.startswith((head + ".", head + "["))


@dataclass(frozen=True)
class Scope:
    """What the cross-checks may rely on even when parts of the file are invalid.

    Attributes:
        cell: The ``cell`` value; base_dir: where a relative cell path resolves.
        objects: The objects that passed the schema; object_names / fixture_names: every name given.
        raw_objects: The raw ``objects`` value (for ``held_by`` of objects that failed the schema).
    """

    cell: str
    base_dir: Path
    objects: dict[str, ObjectSpec]
    object_names: tuple[str, ...]
    fixture_names: tuple[str, ...]
    raw_objects: Any = None


def check(doc: "_Document", scope: Scope, steps: list[CheckedStep], task: TaskFile | None) -> None:
    """Append every cross-check problem to ``doc.errors``; run skill checks when ``task`` is complete."""
    from impactctl.robot.description import load_description

    desc = None
    try:
        desc = load_description(resolve_cell(scope.cell, scope.base_dir))
    except TaskFileError as exc:
        shown = "; ".join(str(e) for e in exc.errors[:3]) + ("; ..." if len(exc.errors) > 3 else "")
        doc.value_error(("cell",), f"the cell description {scope.cell!r} is invalid: {shown}")
    except ImpactError as exc:
        doc.value_error(("cell",), str(exc))
    if task is not None and desc is not None:
        task._description = desc  # cache for skill checks and later stages

    for name in sorted(set(scope.object_names) & set(scope.fixture_names)):
        doc.key_error(("fixtures", name), f"{name!r} names both an object and a fixture; names must be unique")

    arms = _arm_infos(desc) if desc is not None else None
    if arms is not None and isinstance(scope.raw_objects, dict):
        holder_of: dict[str, str] = {}
        for name, raw in scope.raw_objects.items():
            held_by = raw.get("held_by") if isinstance(raw, dict) else None
            if not isinstance(held_by, str):
                continue
            loc = ("objects", name, "held_by")
            if held_by not in arms:
                doc.value_error(loc, f"unknown arm {held_by!r} in cell {scope.cell!r} (arms: {', '.join(arms)})")
            elif held_by in holder_of:
                doc.value_error(loc, f"arm {held_by!r} already holds {holder_of[held_by]!r}; a tool holds one object")
            else:
                holder_of[held_by] = name

    fixtures = task.fixtures if task is not None else {}
    for name, obj in (task.objects.items() if task is not None else ()):  # resting objects in free space
        for msg in ([] if obj.pose is None else scene.object_problems(name, obj.size, obj.pose, fixtures)):
            doc.value_error(("objects", name, "pose", "position"), msg)
    for cs in steps:
        _check_names(doc, scope, cs, arms)
    if arms is not None and len(scope.objects) == len(scope.object_names):
        _check_sequence(doc, scope, steps, arms)

    if task is None or desc is None or any(not e.path.startswith("steps") for e in doc.errors):
        return
    from impactctl._taskcheck import parse_path

    for cs in steps:
        if any(_in_step(e.path, cs.index) for e in doc.errors):
            continue
        skill = registry.get(cs.step.skill)
        try:
            issues = skill.check(cs.step, task)
        except ImpactError as exc:
            doc.value_error(("steps", cs.index), str(exc))
            continue
        for issue in issues:
            doc.value_error(("steps", cs.index) + parse_path(issue.field), issue.message)


def _check_names(doc: "_Document", scope: Scope, cs: CheckedStep, arms: dict[str, _ArmInfo] | None) -> None:
    step, loc = cs.step, ("steps", cs.index)
    robots = getattr(step, "robots", None)
    robot = getattr(step, "robot", None)
    known_arms = True
    if arms is not None:
        named: list[tuple[Any, str]] = []
        if isinstance(robot, str):
            named.append((loc + ("robot",), robot))
        if isinstance(robots, list):
            named += [(loc + ("robots", i), r) for i, r in enumerate(robots)]
        for where, name in named:
            if name not in arms:
                known_arms = False
                doc.value_error(where, f"unknown arm {name!r} in cell {scope.cell!r} (arms: {', '.join(arms)})")
    if isinstance(robots, list):
        for i, name in enumerate(robots):
            if name in robots[:i]:
                need = "; grab needs two different arms" if step.skill == "grab" else ""
                doc.value_error(loc + ("robots", i), f"arm {name!r} is listed twice{need}")
    if step.skill == "grab" and arms is not None and len(arms) < 2:
        doc.value_error(loc + ("robots",), f"grab needs two arms; cell {scope.cell!r} has {len(arms)} "
                                           f"({', '.join(arms)})")

    obj = getattr(step, "object", None)
    if isinstance(obj, str) and obj not in scope.object_names:
        objects = ", ".join(scope.object_names)
        if obj in scope.fixture_names:
            msg = f"{obj!r} is a fixture (static); steps act on objects ({objects or 'none defined'})"
        else:
            msg = f"unknown object {obj!r} (objects: {objects or 'none defined'}; define it under `objects:`)"
        doc.value_error(loc + ("object",), msg)

    lv = getattr(step, "landing_velocity", None)
    if lv is not None and math.isfinite(lv[2]) and not lv[2] < 0:  # non-finite: reported already
        doc.value_error(loc + ("landing_velocity", 2),
                        f"landing velocity z = {lv[2]} m/s must be < 0: landing is the instant the CoM descends "
                        f"through target.position[2], so the object must be moving down then")

    if arms is None or not known_arms:
        return
    used = [r for r in step.robots_used() if r in arms]
    for field, kind in _JOINT_FIELDS.items():
        values = getattr(step, field, None)
        if values is not None:
            _check_joint_vector(doc, loc + (field,), field, list(values), used, arms, kind)


def _check_joint_vector(doc: "_Document", loc: tuple, field: str, values: list[float], used: list[str],
                        arms: dict[str, _ArmInfo], kind: str) -> None:
    expected = sum(arms[a].dof for a in used)
    if len(values) != expected:
        per = " + ".join(f"{arms[a].dof} ({a})" for a in used)
        doc.value_error(loc, f"`{field}` has {len(values)} values, expected {expected}: one per joint of the "
                             f"step's arms, stacked in order: {per}")
        return
    offset = 0
    for arm_name in used:
        info = arms[arm_name]
        for j in range(info.dof):
            v, where = values[offset + j], loc + (offset + j,)
            if not math.isfinite(v):
                continue  # reported as a non-finite number
            if kind == "position" and info.q_min is not None and info.q_max is not None:
                lo, hi = info.q_min[j], info.q_max[j]
                if not lo <= v <= hi:
                    doc.value_error(where, f"{v} rad is outside the position limits of {arm_name} "
                                           f"{info.joints[j]}: [{lo:.4f}, {hi:.4f}] rad")
            elif kind == "velocity" and abs(v) > info.v_max[j]:
                doc.value_error(where, f"{v} rad/s exceeds the velocity limit of {arm_name} {info.joints[j]}: "
                                       f"|qd| <= {info.v_max[j]} rad/s")
        offset += info.dof


def _check_sequence(doc: "_Document", scope: Scope, steps: list[CheckedStep], arms: dict[str, _ArmInfo]) -> None:
    """Who holds which object at each step: pick/grab need a free object, toss needs it held by its arms.

    Objects whose ``held_by`` names an unknown arm are left out (already reported).
    """
    holders = {name: frozenset([o.held_by]) if o.held_by else frozenset() for name, o in scope.objects.items()
               if o.held_by is None or o.held_by in arms}
    for expected_index, cs in enumerate(steps):
        if cs.index != expected_index:
            return  # an earlier step is invalid: the state after it is unknown
        step, loc = cs.step, ("steps", cs.index)
        obj = getattr(step, "object", None)
        if step.skill not in ("pick", "grab", "toss", "box") or obj not in holders:
            continue
        arms = frozenset(step.robots_used())
        held = holders[obj]
        who = ", ".join(sorted(held)) or "nobody"
        if step.skill in ("pick", "grab", "box"):
            if held:
                doc.value_error(loc + ("object",), f"{obj!r} is held by {who} at this step; {step.skill} needs a "
                                                   f"free object resting in the world (toss it first)")
                return
            busy = [(a, o) for a in sorted(arms) for o, h in holders.items() if a in h]
            if busy and step.skill != "box":
                a, o = busy[0]
                doc.value_error(loc, f"arm {a!r} already holds {o!r} at this step; a tool holds one object")
                return
            if step.skill != "box":
                holders[obj] = arms
        else:  # toss
            if held != arms:
                doc.value_error(loc + ("object",),
                                f"{obj!r} is held by {who} at this step, but this toss uses "
                                f"{', '.join(sorted(arms))}; pick or grab it first with the tossing arm(s), or "
                                f"set objects.{obj}.held_by")
                return
            holders[obj] = frozenset()
