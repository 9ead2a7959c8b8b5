"""The static 3D content of the log: robot model fallback, fixtures, objects, plan overlays (SceneUpdate).

Every entity here is published once, at t = 0; those that move (links, objects) are ``frame_locked`` to
their frame on ``/tf``, so only the transforms are logged at the visual rate.
"""

from __future__ import annotations

import base64
import math
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from impactctl.errors import RecordingError
from impactctl.recording import schemas as S
from impactctl.recording.meshes import GLB_MEDIA_TYPE
from impactctl.recording.urdf import WORLD, RobotModel
from impactctl.scene import scene_boxes
from impactctl.spatial import GRAVITY

if TYPE_CHECKING:
    from impactctl.plan_types import SequencePlan, StepRecord
    from impactctl.robot.cell import Cell
    from impactctl.taskfile import TaskFile


_ARC_POINTS = 60
_OBJECT_RGBA = (0.85, 0.6, 0.3, 1.0)
_FIXTURE_RGBA = (0.55, 0.55, 0.6, 0.6)
_VIA_RGBA = {"impact": (1.0, 0.2, 0.2, 0.9), "release": (0.2, 0.8, 0.2, 0.9), "attach": (0.2, 0.4, 1.0, 0.9)}
_VIA_DEFAULT_RGBA = (1.0, 1.0, 0.2, 0.9)
_ARC_RGBA = (0.1, 0.7, 1.0, 1.0)
_VIA_DIAMETER = 0.03  # [m]


def ballistic_arc(p0: npt.ArrayLike, v0: npt.ArrayLike, z_land: float | None = None, duration_s: float | None = None,
                  n: int = _ARC_POINTS) -> np.ndarray:
    """Points (n, 3) of the free flight p(t) = p0 + v0 t - ½ g t² ẑ (Eq. 9) from release to landing.

    Landing is the instant the CoM descends through ``z_land``; if ``z_land`` is None the arc lasts
    ``duration_s``. Returns an empty array when the flight never reaches ``z_land``.
    """
    p = np.asarray(p0, dtype=float).reshape(3)
    v = np.asarray(v0, dtype=float).reshape(3)
    if z_land is not None:
        # z(t) = z0 + vz t - ½ g t²  =  z_land  →  the later root is the descending crossing.
        disc = v[2] ** 2 + 2.0 * GRAVITY * (p[2] - float(z_land))
        if disc < 0.0:
            return np.zeros((0, 3))
        T = (v[2] + math.sqrt(disc)) / GRAVITY
    elif duration_s is not None:
        T = float(duration_s)
    else:
        raise RecordingError("ballistic_arc needs z_land or duration_s")
    if not (T > 0.0 and math.isfinite(T)):
        return np.zeros((0, 3))
    t = np.linspace(0.0, T, n)[:, None]
    return p + v * t + np.array([0.0, 0.0, -0.5 * GRAVITY]) * t ** 2


def robot_model_entities(model: RobotModel) -> list[dict[str, Any]]:
    """One frame-locked entity per link visual: embedded GLB models, primitive boxes as cubes."""
    out = []
    for i, vis in enumerate(model.visuals):
        p, qt = vis.origin[:3, 3], S.quat_from_matrix(vis.origin[:3, :3])
        models, cubes = [], []
        if vis.glb is not None:
            models.append(S.model(p, qt, base64.b64encode(vis.glb).decode("ascii"), GLB_MEDIA_TYPE, vis.rgba))
        elif vis.box is not None:
            cubes.append(S.cube(p, qt, vis.box, vis.rgba))
        else:
            continue
        out.append(S.entity(0, vis.frame, f"{vis.frame}/visual{i}", models=models, cubes=cubes, frame_locked=True,
                            metadata={"kind": "link"}))
    return out


def object_entities(task: TaskFile) -> list[dict[str, Any]]:
    """One cube per object in its own frame (``/tf`` world → ``<object>``)."""
    return [S.entity(0, name, f"object/{name}", cubes=[S.cube((0, 0, 0), (0, 0, 0, 1), spec.size, _OBJECT_RGBA)],
                     frame_locked=True, metadata={"kind": "object"})
            for name, spec in getattr(task, "objects", {}).items()]


def fixture_entities(task: TaskFile) -> list[dict[str, Any]]:
    """Fixtures in the world frame, as the planner and the simulation see them (:func:`impactctl.scene.scene_boxes`):
    a box is one cube, a container 5 (floor and walls)."""
    fixtures = getattr(task, "fixtures", {})
    boxes: dict[str, list[dict[str, Any]]] = {name: [] for name in fixtures}
    for box in scene_boxes(fixtures):
        boxes[box.fixture].append(S.cube(box.pose[:3, 3], S.quat_from_matrix(box.pose[:3, :3]), box.size,
                                         _FIXTURE_RGBA))
    return [S.entity(0, WORLD, f"fixture/{name}", cubes=boxes[name], metadata={"kind": fx.kind})
            for name, fx in fixtures.items()]


def plan_entities(cell: Cell, plan: SequencePlan) -> list[dict[str, Any]]:
    """Via-points (spheres at the planned tool positions) and predicted toss arcs (line strips)."""
    out = []
    for step in plan.steps:
        spheres = []
        for vp in step.via_points:
            pos = cell.arms[vp.robot].fk(np.asarray(vp.q, dtype=float)).translation
            spheres.append(S.sphere(pos, _VIA_DIAMETER, _VIA_RGBA.get(str(vp.event), _VIA_DEFAULT_RGBA)))
        if spheres:
            out.append(S.entity(0, WORLD, f"via_points/step{step.index}", spheres=spheres,
                                metadata={"skill": step.skill}))
        arc = predicted_arc(step)
        if arc is not None and len(arc) >= 2:
            out.append(S.entity(0, WORLD, f"ballistic_arc/step{step.index}",
                                lines=[S.line_strip(arc, 0.008, _ARC_RGBA)], metadata={"skill": step.skill}))
    return out


def predicted_arc(step: StepRecord) -> np.ndarray | None:
    """The predicted flight of an object released by a step, from its prediction/data, or None.

    Uses ``ballistic_arc`` / ``arc`` (a list of points) if the skill gave one; otherwise
    ``predicted_release_position`` and ``predicted_release_velocity`` (object CoM [m], [m/s]) with the landing
    height ``target_position[2]`` or the ``predicted_flight_time_s``. Any skill may provide these fields.
    """
    src = {**getattr(step, "data", {}), **step.prediction}
    given = src.get("ballistic_arc", src.get("arc"))  # the toss skill puts its sampled arc in data["arc"]
    if given is not None:
        arc = np.asarray(given, dtype=float)
        return arc if arc.ndim == 2 and arc.shape[1] == 3 and np.isfinite(arc).all() else None
    p0, v0 = src.get("predicted_release_position"), src.get("predicted_release_velocity")
    if p0 is None or v0 is None:
        return None
    p, v = np.asarray(p0, dtype=float), np.asarray(v0, dtype=float)
    if p.shape != (3,) or v.shape != (3,) or not (np.isfinite(p).all() and np.isfinite(v).all()):
        return None
    target = src.get("target_position")
    z_land = float(target[2]) if target is not None else None
    flight = src.get("predicted_flight_time_s")
    if z_land is None and flight is None:
        return None
    return ballistic_arc(p, v, z_land=z_land, duration_s=flight)


def scene_metadata(task: TaskFile, plan: SequencePlan) -> dict[str, Any]:
    """What ``impactctl plot`` draws besides the time series: fixtures, objects, toss targets and predictions."""
    fixtures = [{"name": n, "kind": fx.kind, "size": list(fx.size), "wall": float(getattr(fx, "wall", 0.0) or 0.0),
                 "position": list(fx.pose.position), "rpy": list(fx.pose.rpy)}
                for n, fx in getattr(task, "fixtures", {}).items()]
    objects = [{"name": n, "size": list(spec.size)} for n, spec in getattr(task, "objects", {}).items()]
    tosses = []
    for step in plan.steps:  # every step that throws something: a target and a predicted landing
        pred = step.prediction
        if pred.get("target_position") is None or pred.get("predicted_landing_position") is None:
            continue
        arc = predicted_arc(step)
        tosses.append({"step": step.index, "robots": list(step.robots), "object": _step_object(plan, step.index),
                       "target_position": _floats(pred.get("target_position")),
                       "predicted_landing_position": _floats(pred.get("predicted_landing_position")),
                       "arc": [] if arc is None else arc.tolist()})
    return {"fixtures": fixtures, "objects": objects, "tosses": tosses}


def _step_object(plan: SequencePlan, index: int) -> str | None:
    return next((e.object for e in plan.events if e.step_index == index and e.kind == "release"), None)


def _floats(v: npt.ArrayLike | None) -> list[float] | None:
    return None if v is None else [float(x) for x in np.asarray(v, dtype=float).reshape(-1)]
