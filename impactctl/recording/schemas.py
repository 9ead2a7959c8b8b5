"""JSON schemas (``jsonschema`` encoding) of the MCAP channels, and builders of their messages.

The Foxglove schemas (``foxglove.FrameTransforms``, ``foxglove.SceneUpdate``, ``foxglove.Log``) follow the
field names and ``required`` lists of the published JSON schemas of the Foxglove SDK
(``schemas/jsonschema/*.json``); Foxglove recognises a channel by the schema *name*, so the names must be
exactly these. ``impactctl.JointStates`` is our own small schema for plottable joint data.

:func:`validate` is a small checker for the subset of JSON Schema used here (types, ``required``,
``properties``, ``items``, ``oneOf`` of constants, integer bounds); the tests validate every payload with it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from impactctl.types import JointLimits

RGBA = tuple[float, float, float, float]

# ---------------------------------------------------------------------------------------------- pieces


def _obj(title: str | None, props: dict[str, Any], required: list[str] | None = None,
         description: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {"type": "object", "properties": props, "required": required or list(props)}
    if title:
        out["title"] = title
    if description:
        out["description"] = description
    return out


def _num(description: str = "") -> dict[str, Any]:
    return {"type": "number", "description": description} if description else {"type": "number"}


def _arr(items: dict[str, Any], description: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {"type": "array", "items": items}
    if description:
        out["description"] = description
    return out


def _enum(title: str, values: dict[str, int]) -> dict[str, Any]:
    return {"title": title, "oneOf": [{"title": k, "const": v} for k, v in values.items()]}


TIME = {"type": "object", "title": "time",
        "properties": {"sec": {"type": "integer", "minimum": 0},
                       "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}
DURATION = {"type": "object", "title": "duration",
            "properties": {"sec": {"type": "integer"},
                           "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}
VECTOR3 = _obj("foxglove.Vector3", {"x": _num(), "y": _num(), "z": _num()})
POINT3 = _obj("foxglove.Point3", {"x": _num(), "y": _num(), "z": _num()})
QUATERNION = _obj("foxglove.Quaternion", {"x": _num(), "y": _num(), "z": _num(), "w": _num()})
POSE = _obj("foxglove.Pose", {"position": VECTOR3, "orientation": QUATERNION})
COLOR = _obj("foxglove.Color", {"r": _num(), "g": _num(), "b": _num(), "a": _num()})
KEY_VALUE = _obj("foxglove.KeyValuePair", {"key": {"type": "string"}, "value": {"type": "string"}})
INDICES = _arr({"type": "integer", "minimum": 0})

FRAME_TRANSFORM = _obj("foxglove.FrameTransform", {
    "timestamp": TIME,
    "parent_frame_id": {"type": "string"},
    "child_frame_id": {"type": "string"},
    "translation": VECTOR3,
    "rotation": QUATERNION,
}, description="A transform between two reference frames in 3D space (translation, then rotation)")

FRAME_TRANSFORMS = _obj("foxglove.FrameTransforms", {"transforms": _arr(FRAME_TRANSFORM)},
                        description="An array of FrameTransform messages")

ARROW = _obj("foxglove.ArrowPrimitive", {"pose": POSE, "shaft_length": _num(), "shaft_diameter": _num(),
                                         "head_length": _num(), "head_diameter": _num(), "color": COLOR})
CUBE = _obj("foxglove.CubePrimitive", {"pose": POSE, "size": VECTOR3, "color": COLOR})
SPHERE = _obj("foxglove.SpherePrimitive", {"pose": POSE, "size": VECTOR3, "color": COLOR})
CYLINDER = _obj("foxglove.CylinderPrimitive", {"pose": POSE, "size": VECTOR3, "bottom_scale": _num(),
                                               "top_scale": _num(), "color": COLOR})
LINE_TYPE = {"LINE_STRIP": 0, "LINE_LOOP": 1, "LINE_LIST": 2}
LINE = _obj("foxglove.LinePrimitive", {
    "type": _enum("foxglove.LineType", LINE_TYPE), "pose": POSE, "thickness": _num(),
    "scale_invariant": {"type": "boolean"}, "points": _arr(POINT3), "color": COLOR, "colors": _arr(COLOR),
    "indices": INDICES})
TRIANGLES = _obj("foxglove.TriangleListPrimitive", {"pose": POSE, "points": _arr(POINT3), "color": COLOR,
                                                    "colors": _arr(COLOR), "indices": INDICES})
TEXT = _obj("foxglove.TextPrimitive", {"pose": POSE, "billboard": {"type": "boolean"}, "font_size": _num(),
                                       "scale_invariant": {"type": "boolean"}, "color": COLOR,
                                       "text": {"type": "string"}})
MODEL = _obj("foxglove.ModelPrimitive", {"pose": POSE, "scale": VECTOR3, "color": COLOR,
                                         "override_color": {"type": "boolean"}, "url": {"type": "string"},
                                         "media_type": {"type": "string"},
                                         "data": {"type": "string", "contentEncoding": "base64"}})
SCENE_ENTITY = _obj("foxglove.SceneEntity", {
    "timestamp": TIME, "frame_id": {"type": "string"}, "id": {"type": "string"}, "lifetime": DURATION,
    "frame_locked": {"type": "boolean"}, "metadata": _arr(KEY_VALUE), "arrows": _arr(ARROW),
    "cubes": _arr(CUBE), "spheres": _arr(SPHERE), "cylinders": _arr(CYLINDER), "lines": _arr(LINE),
    "triangles": _arr(TRIANGLES), "texts": _arr(TEXT), "models": _arr(MODEL)})
DELETION_TYPE = {"MATCHING_ID": 0, "ALL": 1}
SCENE_ENTITY_DELETION = _obj("foxglove.SceneEntityDeletion", {
    "timestamp": TIME, "type": _enum("foxglove.SceneEntityDeletionType", DELETION_TYPE),
    "id": {"type": "string"}})
SCENE_UPDATE = _obj("foxglove.SceneUpdate", {"deletions": _arr(SCENE_ENTITY_DELETION),
                                             "entities": _arr(SCENE_ENTITY)},
                    description="An update to the entities displayed in a 3D scene")

LOG_LEVEL = {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
LOG = _obj("foxglove.Log", {
    "timestamp": TIME, "level": _enum("foxglove.LogLevel", LOG_LEVEL), "message": {"type": "string"},
    "name": {"type": "string"}, "file": {"type": "string"}, "line": {"type": "integer", "minimum": 0}},
    description="A log message")

JOINT_STATES = _obj("impactctl.JointStates", {
    "timestamp": TIME,
    "name": _arr({"type": "string"}, "Joint names"),
    "position": _arr(_num(), "Joint positions [rad]"),
    "velocity": _arr(_num(), "Joint velocities [rad/s]"),
    "acceleration": _arr(_num(), "Joint accelerations [rad/s^2]"),
    "effort": _arr(_num(), "Joint torques [N m] (empty for a reference)"),
}, description="Joint states of one arm (measured or reference)")

JOINT_LIMITS = _obj("impactctl.JointLimits", {
    "timestamp": TIME,
    "name": _arr({"type": "string"}, "Joint names"),
    "position_min": _arr(_num(), "Lower position limits [rad]"),
    "position_max": _arr(_num(), "Upper position limits [rad]"),
    "velocity_min": _arr(_num(), "-velocity_max [rad/s] (a line to plot)"),
    "velocity_max": _arr(_num(), "Velocity limits [rad/s]"),
    "acceleration_max": _arr(_num(), "Acceleration limits [rad/s^2]"),
    "jerk_max": _arr(_num(), "Jerk limits [rad/s^3] (empty: none)"),
    "effort_max": _arr(_num(), "Torque limits [N m] (empty: none)"),
}, description="Joint limits of one arm, repeated at a low rate so that a Plot panel draws them as lines")

TOOL_STATE = _obj("impactctl.ToolState", {
    "timestamp": TIME,
    "position": VECTOR3,
    "reference_position": VECTOR3,
    "speed": _num("Measured tool point speed [m/s]"),
    "reference_speed": _num("Planned tool point speed [m/s]"),
    "speed_limit": _num("Tool point speed limit [m/s]"),
}, description="Tool point of one arm in the world frame, measured and planned")

#: ROS 2's std_msgs/msg/String: Foxglove's URDF layer reads the ``data`` of ``/robot_description``.
STRING = _obj("std_msgs/msg/String", {"data": {"type": "string"}}, description="A string (ROS 2 std_msgs)")

SCHEMAS: dict[str, dict[str, Any]] = {
    s["title"]: s for s in (FRAME_TRANSFORMS, SCENE_UPDATE, LOG, JOINT_STATES, JOINT_LIMITS, TOOL_STATE, STRING)
}


def schema_bytes(name: str) -> bytes:
    """The schema ``name`` as UTF-8 JSON (what goes into the MCAP schema record)."""
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode()


# ---------------------------------------------------------------------------------------------- validation


def validate(schema: dict[str, Any], value: Any, path: str = "$") -> list[str]:
    """Problems of ``value`` against ``schema`` (empty list when valid); numbers must be finite."""
    problems: list[str] = []
    if "oneOf" in schema:
        consts = [alt["const"] for alt in schema["oneOf"]]
        if isinstance(value, bool) or value not in consts:
            problems.append(f"{path}: {value!r} is not one of {consts}")
        return problems
    kind = schema.get("type")
    if kind == "object":
        if not isinstance(value, dict):
            return [f"{path}: expected an object, got {type(value).__name__}"]
        for key in schema.get("required", []):
            if key not in value:
                problems.append(f"{path}: missing required field {key!r}")
        for key, sub in schema.get("properties", {}).items():
            if key in value:
                problems += validate(sub, value[key], f"{path}.{key}")
    elif kind == "array":
        if not isinstance(value, list):
            return [f"{path}: expected an array, got {type(value).__name__}"]
        for i, item in enumerate(value):
            problems += validate(schema["items"], item, f"{path}[{i}]")
    elif kind in ("number", "integer"):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if kind == "integer":
            ok = ok and isinstance(value, int)
        if not ok:
            return [f"{path}: expected {kind}, got {value!r}"]
        if not math.isfinite(value):
            return [f"{path}: {value!r} is not finite"]
        if "minimum" in schema and value < schema["minimum"]:
            problems.append(f"{path}: {value} < minimum {schema['minimum']}")
        if "maximum" in schema and value > schema["maximum"]:
            problems.append(f"{path}: {value} > maximum {schema['maximum']}")
    elif kind == "string":
        if not isinstance(value, str):
            problems.append(f"{path}: expected a string, got {value!r}")
    elif kind == "boolean":
        if not isinstance(value, bool):
            problems.append(f"{path}: expected a boolean, got {value!r}")
    return problems


# ---------------------------------------------------------------------------------------------- builders


def stamp(t_ns: int) -> dict[str, int]:
    """A ``time`` value {sec, nsec} from nanoseconds."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def vec3(v: npt.ArrayLike) -> dict[str, float]:
    x, y, z = (float(c) for c in np.asarray(v, dtype=float).reshape(3))
    return {"x": x, "y": y, "z": z}


def quat(xyzw: npt.ArrayLike) -> dict[str, float]:
    x, y, z, w = (float(c) for c in np.asarray(xyzw, dtype=float).reshape(4))
    return {"x": x, "y": y, "z": z, "w": w}


def quat_from_matrix(rotation: npt.ArrayLike) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method, w >= 0)."""
    R = np.asarray(rotation, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    out = np.array(q)
    out /= np.linalg.norm(out)
    return -out if out[3] < 0 else out


def pose(position: npt.ArrayLike, xyzw: npt.ArrayLike = (0.0, 0.0, 0.0, 1.0)) -> dict[str, Any]:
    return {"position": vec3(position), "orientation": quat(xyzw)}


def color(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": float(r), "g": float(g), "b": float(b), "a": float(a)}


def frame_transform(t_ns: int, parent: str, child: str, translation: npt.ArrayLike,
                    xyzw: npt.ArrayLike) -> dict[str, Any]:
    return {"timestamp": stamp(t_ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": vec3(translation), "rotation": quat(xyzw)}


def cube(position: npt.ArrayLike, xyzw: npt.ArrayLike, size: npt.ArrayLike, rgba: RGBA) -> dict[str, Any]:
    return {"pose": pose(position, xyzw), "size": vec3(size), "color": color(*rgba)}


def sphere(position: npt.ArrayLike, diameter: float, rgba: RGBA) -> dict[str, Any]:
    return {"pose": pose(position), "size": vec3((diameter,) * 3), "color": color(*rgba)}


def line_strip(points: npt.ArrayLike, thickness: float, rgba: RGBA) -> dict[str, Any]:
    return {"type": LINE_TYPE["LINE_STRIP"], "pose": pose((0.0, 0.0, 0.0)), "thickness": float(thickness),
            "scale_invariant": False,
            "points": [vec3(p) for p in np.asarray(points, dtype=float).reshape(-1, 3)], "color": color(*rgba),
            "colors": [], "indices": []}


def model(position: npt.ArrayLike, xyzw: npt.ArrayLike, data_b64: str, media_type: str, rgba: RGBA) -> dict[str, Any]:
    """A ModelPrimitive with embedded data (base64, the JSON encoding of ``bytes``), its own materials."""
    return {"pose": pose(position, xyzw), "scale": vec3((1.0, 1.0, 1.0)), "color": color(*rgba),
            "override_color": False, "url": "", "media_type": media_type, "data": data_b64}


def entity(t_ns: int, frame_id: str, entity_id: str, *, cubes: Sequence[dict] = (), spheres: Sequence[dict] = (),
           lines: Sequence[dict] = (), models: Sequence[dict] = (),
           frame_locked: bool = False, metadata: dict[str, str] | None = None) -> dict[str, Any]:
    """A SceneEntity with every required field (empty lists for unused primitive kinds).

    ``frame_locked``: the entity moves with its frame (the link or object frame on ``/tf``).
    """
    return {"timestamp": stamp(t_ns), "frame_id": frame_id, "id": entity_id, "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": bool(frame_locked),
            "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()],
            "arrows": [], "cubes": list(cubes), "spheres": list(spheres), "cylinders": [], "lines": list(lines),
            "triangles": [], "texts": [], "models": list(models)}


def log(t_ns: int, message: str, name: str, level: str = "INFO") -> dict[str, Any]:
    return {"timestamp": stamp(t_ns), "level": LOG_LEVEL[level], "message": message, "name": name,
            "file": "", "line": 0}


def joint_limits(t_ns: int, names: Sequence[str], limits: JointLimits) -> dict[str, Any]:
    """An ``impactctl.JointLimits`` message from a :class:`impactctl.types.JointLimits`."""
    def floats(v: npt.ArrayLike | None) -> list[float]:
        return [] if v is None else [float(x) for x in np.asarray(v).reshape(-1)]
    return {"timestamp": stamp(t_ns), "name": list(names), "position_min": floats(limits.q_min),
            "position_max": floats(limits.q_max), "velocity_min": [-x for x in floats(limits.v_max)],
            "velocity_max": floats(limits.v_max), "acceleration_max": floats(limits.a_max),
            "jerk_max": floats(limits.j_max), "effort_max": floats(limits.tau_max)}


def tool_state(t_ns: int, position: npt.ArrayLike, reference_position: npt.ArrayLike, speed: float,
               reference_speed: float, speed_limit: float) -> dict[str, Any]:
    return {"timestamp": stamp(t_ns), "position": vec3(position), "reference_position": vec3(reference_position),
            "speed": float(speed), "reference_speed": float(reference_speed), "speed_limit": float(speed_limit)}


def joint_states(t_ns: int, names: Sequence[str], q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike,
                 tau: npt.ArrayLike = ()) -> dict[str, Any]:
    def floats(v: npt.ArrayLike) -> list[float]:
        return [float(x) for x in np.asarray(v, dtype=float).reshape(-1)]
    return {"timestamp": stamp(t_ns), "name": list(names), "position": floats(q), "velocity": floats(qd),
            "acceleration": floats(qdd), "effort": floats(tau)}
