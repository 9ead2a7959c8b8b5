"""Cross-checks of a schema-valid task file against its cell, along the step sequence, and each step's
``check`` (phases 3 and 4 of :mod:`impactctl.taskfile.check`).

Who holds which object is followed generically from each step model's :attr:`StepModel.holding`, and
with it the payload: an object is carried only by arms whose rated payloads (``payload_kg`` of the cell
description) add up to at least its mass.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from impactctl import scene
from impactctl.errors import ImpactError, TaskFileError
from impactctl.robot.description import CellDescription, erd_robots_dir, load_description, urdf_joints
from impactctl.taskfile.catalogue import skill_checks
from impactctl.taskfile.document import Document, Loc, describe, parse_path
from impactctl.taskfile.models import ObjectSpec, TaskFile, resolve_cell
from impactctl.taskfile.step import StepModel

__all__ = ["CheckedStep", "Scope", "check"]

# Step fields holding joint vectors stacked over the step's arms, and what they are checked against.
_JOINT_FIELDS = {"q": "position", "safe_q": "position", "qd": "velocity"}


@dataclass(frozen=True)
class CheckedStep:
    """A step that passed schema validation: its index in ``steps`` and its model."""

    index: int
    step: StepModel


@dataclass(frozen=True)
class _ArmInfo:
    """Facts of one arm: joint names, position limits [rad] (None if unknown), velocity limits [rad/s],
    rated payload [kg]."""

    joints: tuple[str, ...]
    q_min: tuple[float, ...] | None
    q_max: tuple[float, ...] | None
    v_max: tuple[float, ...]
    payload_kg: float

    @property
    def dof(self) -> int:
        return len(self.v_max)


def _arm_infos(desc: CellDescription) -> dict[str, _ArmInfo]:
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
        out[name] = _ArmInfo(joints, q_min, q_max, tuple(arm.limits.velocity), arm.payload_kg)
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


def check(doc: Document, scope: Scope, steps: list[CheckedStep], task: TaskFile | None) -> None:
    """Append every cross-check problem to ``doc.errors``; run skill checks when ``task`` is complete."""
    desc = _load_cell(doc, scope)
    if task is not None and desc is not None:
        task.with_description(desc)  # cached for skill checks and later stages

    for name in sorted(set(scope.object_names) & set(scope.fixture_names)):
        doc.key_error(("fixtures", name), f"{name!r} names both an object and a fixture; names must be unique")

    arms = _arm_infos(desc) if desc is not None else None
    if arms is not None:
        _check_initial_holders(doc, scope, arms)

    fixtures = task.fixtures if task is not None else {}
    resting = {n: (o.size, o.pose) for n, o in (task.objects.items() if task is not None else ()) if o.pose is not None}
    for name, obj in (task.objects.items() if task is not None else ()):  # resting objects in free space, supported
        for msg in ([] if obj.pose is None else scene.object_problems(name, obj.size, obj.pose, fixtures, resting)):
            doc.value_error(("objects", name, "pose", "position"), msg)
    for cs in steps:
        _check_names(doc, scope, cs, arms)
    if arms is not None and len(scope.objects) == len(scope.object_names):
        _check_sequence(doc, scope, steps, arms)

    if task is not None and desc is not None and all(e.path.startswith("steps") for e in doc.errors):
        _check_skills(doc, steps, task)


def _load_cell(doc: Document, scope: Scope) -> CellDescription | None:
    try:
        return load_description(resolve_cell(scope.cell, scope.base_dir))
    except TaskFileError as exc:
        shown = "; ".join(str(e) for e in exc.errors[:3]) + ("; ..." if len(exc.errors) > 3 else "")
        doc.value_error(("cell",), f"the cell description {scope.cell!r} is invalid: {shown}")
    except ImpactError as exc:
        doc.value_error(("cell",), str(exc))
    return None


def _check_skills(doc: Document, steps: list[CheckedStep], task: TaskFile) -> None:
    skills = skill_checks()
    for cs in steps:
        if any(_in_step(e.path, cs.index) for e in doc.errors):
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", RuntimeWarning)  # overflow, 0/0: the values are the problem
                issues = skills[cs.step.skill]().check(cs.step, task)
        except ImpactError as exc:
            doc.value_error(("steps", cs.index), str(exc))
            continue
        except (ArithmeticError, ValueError, RuntimeWarning) as exc:
            doc.value_error(("steps", cs.index), f"the {cs.step.skill} skill cannot check this step: "
                                                 f"{type(exc).__name__}: {describe(str(exc))}; check that its "
                                                 "numbers (and its object's) are physically sensible")
            continue
        for issue in issues:
            doc.value_error(("steps", cs.index) + parse_path(issue.field), issue.message)


def _payload(arms: dict[str, _ArmInfo], names: frozenset[str]) -> float:
    return sum(arms[a].payload_kg for a in names)


def _check_initial_holders(doc: Document, scope: Scope, arms: dict[str, _ArmInfo]) -> None:
    if not isinstance(scope.raw_objects, dict):
        return
    holder_of: dict[str, str] = {}
    for name, raw in scope.raw_objects.items():
        held_by = raw.get("held_by") if isinstance(raw, dict) else None
        if not isinstance(held_by, str):
            continue
        loc: Loc = ("objects", name, "held_by")
        if held_by not in arms:
            doc.value_error(loc, f"unknown arm {held_by!r} in cell {scope.cell!r} (arms: {', '.join(arms)})")
        elif held_by in holder_of:
            doc.value_error(loc, f"arm {held_by!r} already holds {holder_of[held_by]!r}; a tool holds one object")
        else:
            holder_of[held_by] = name
            spec = scope.objects.get(name)
            if spec is not None and spec.mass > arms[held_by].payload_kg:
                doc.value_error(("objects", name, "mass"),
                                f"{spec.mass:g} kg is more than arm {held_by!r} can carry: its payload is "
                                f"{arms[held_by].payload_kg:g} kg (payload_kg in cell {scope.cell!r}); use an "
                                f"object of at most {arms[held_by].payload_kg:g} kg")


def _check_names(doc: Document, scope: Scope, cs: CheckedStep, arms: dict[str, _ArmInfo] | None) -> None:
    step, loc = cs.step, ("steps", cs.index)
    robots = getattr(step, "robots", None)
    robot = getattr(step, "robot", None)
    known_arms = True
    if arms is not None:
        named: list[tuple[Loc, str]] = []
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
                doc.value_error(loc + ("robots", i), f"arm {name!r} is listed twice; a step's arms must be "
                                                     "different arms")
    used = step.robots_used()
    if arms is not None and len(used) > len(arms):
        doc.value_error(loc + ("robots",), f"this {step.skill} step uses {len(used)} arms; cell {scope.cell!r} has "
                                           f"{len(arms)} ({', '.join(arms)})")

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
    in_cell = [r for r in used if r in arms]
    for field, kind in _JOINT_FIELDS.items():
        values = getattr(step, field, None)
        if values is not None:
            _check_joint_vector(doc, loc + (field,), field, list(values), in_cell, arms, kind)


def _check_joint_vector(doc: Document, loc: Loc, field: str, values: list[float], used: list[str],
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


def _check_sequence(doc: Document, scope: Scope, steps: list[CheckedStep], arms: dict[str, _ArmInfo]) -> None:
    """Who holds which object at each step (from each step's ``holding``), and whether they can carry it.

    ``attach`` needs a free object, free arms and enough payload; ``contact`` a free object; ``release``
    the object held by exactly the step's arms. Objects whose ``held_by`` names an unknown arm are left
    out (already reported); the walk stops at the first invalid step (the state after it is unknown).
    """
    holders = {name: frozenset([o.held_by]) if o.held_by else frozenset() for name, o in scope.objects.items()
               if o.held_by is None or o.held_by in arms}
    for expected_index, cs in enumerate(steps):
        if cs.index != expected_index:
            return
        step, loc = cs.step, ("steps", cs.index)
        obj = getattr(step, "object", None)
        if step.holding is None or obj not in holders:
            continue
        used = frozenset(step.robots_used())
        if not used <= arms.keys():
            return  # an unknown arm (reported): who holds what after this step is unknown
        held = holders[obj]
        who = ", ".join(sorted(held)) or "nobody"
        if step.holding in ("attach", "contact") and held:
            doc.value_error(loc + ("object",), f"{obj!r} is held by {who} at this step; {step.skill} needs a "
                                               f"free object resting in the world (release it first)")
            return
        if step.holding == "attach":
            busy = [(a, o) for a in sorted(used) for o, h in holders.items() if a in h]
            if busy:
                a, o = busy[0]
                doc.value_error(loc, f"arm {a!r} already holds {o!r} at this step; a tool holds one object")
                return
            mass, payload = scope.objects[obj].mass, _payload(arms, used)
            if used and mass > payload:
                names = " + ".join(f"{arms[a].payload_kg:g} kg ({a})" for a in sorted(used))
                doc.value_error(loc + ("object",),
                                f"{obj!r} weighs {mass:g} kg, more than the step's arms can carry: payload "
                                f"{names} = {payload:g} kg (payload_kg in cell {scope.cell!r}); use an object of "
                                f"at most {payload:g} kg (objects.{obj}.mass) or carry it with more arms")
                return
            holders[obj] = used
        elif step.holding == "release":
            if held != used:
                doc.value_error(loc + ("object",),
                                f"{obj!r} is held by {who} at this step, but this {step.skill} uses "
                                f"{', '.join(sorted(used))}; let those arms take hold of it first, or set "
                                f"objects.{obj}.held_by")
                return
            holders[obj] = frozenset()
