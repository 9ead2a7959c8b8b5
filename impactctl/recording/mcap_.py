"""MCAP log of a run, with channels Foxglove understands (JSON message encoding, ``jsonschema`` schemas).

Channels (see ``docs/logging.md``):

========================== ============================ ===================================================
topic                      schema                       content
========================== ============================ ===================================================
``/tf``                    ``foxglove.FrameTransforms`` world → ``<arm>/<link>`` for every link of every arm
                                                        (Pinocchio FK), world → ``<object>``; visual rate
``/scene``                 ``foxglove.SceneUpdate``     objects (cubes), fixtures (cubes; a container is 5),
                                                        via-points (spheres at the planned tool positions),
                                                        predicted ballistic arcs (line strips); visual rate
``/<arm>/joint_states``    ``impactctl.JointStates``    measured q, q̇, q̈, τ; joint rate
``/<arm>/joint_reference`` ``impactctl.JointStates``    planned q, q̇, q̈ (effort empty); joint rate
``/events``                ``foxglove.Log``             every timed event (attach, release, impact, ...)
========================== ============================ ===================================================

A metadata record ``impactctl`` holds the task file path and content, the seed and the impactctl version.
The file is written under ``.<name>.partial-XXXX`` in the target directory and renamed onto the final
path only by a clean :meth:`McapRecorder.close`; an exception inside the ``with`` block deletes it.
Log times are simulation times (t = 0 is the start of the sequence) in nanoseconds.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import IO

import numpy as np

from impactctl.atomic import commit_partial, discard_partial, make_partial
from impactctl.errors import RecordingError
from impactctl.recording import schemas as S

WORLD = "world"
GRAVITY = 9.81  # [m/s^2], along -z
TF_RATE_RANGE = (100.0, 250.0)  # [Hz] visual topics (DESIGN.md §6: not 1 kHz)
_EPS = 1e-6  # tolerance on tick times when decimating [in periods]

# RGBA colours
_OBJECT_RGBA = (0.85, 0.6, 0.3, 1.0)
_FIXTURE_RGBA = (0.55, 0.55, 0.6, 0.6)
_VIA_RGBA = {"impact": (1.0, 0.2, 0.2, 0.9), "release": (0.2, 0.8, 0.2, 0.9), "attach": (0.2, 0.4, 1.0, 0.9)}
_VIA_DEFAULT_RGBA = (1.0, 1.0, 0.2, 0.9)
_ARC_RGBA = (0.1, 0.7, 1.0, 1.0)
_ARM_RGBA = (0.9, 0.9, 0.9, 1.0)
_VIA_DIAMETER = 0.03  # [m]
_ARC_POINTS = 60


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def rpy_matrix(rpy) -> np.ndarray:
    """Rotation matrix of roll-pitch-yaw [rad] about fixed X, Y, Z: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def container_boxes(size, wall: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The 5 boxes of an open-top container, as (centre in the container frame [m], edge lengths [m]).

    The container frame is at the centre of the outer bounding box (``FixtureSpec.pose``): a floor of
    thickness ``wall`` at the bottom and four walls of full height.
    """
    sx, sy, sz = (float(v) for v in size)
    w = float(wall)
    return [
        (np.array([0.0, 0.0, -0.5 * sz + 0.5 * w]), np.array([sx, sy, w])),  # floor
        (np.array([0.5 * (sx - w), 0.0, 0.0]), np.array([w, sy, sz])),  # +x wall
        (np.array([-0.5 * (sx - w), 0.0, 0.0]), np.array([w, sy, sz])),  # -x wall
        (np.array([0.0, 0.5 * (sy - w), 0.0]), np.array([sx - 2 * w, w, sz])),  # +y wall
        (np.array([0.0, -0.5 * (sy - w), 0.0]), np.array([sx - 2 * w, w, sz])),  # -y wall
    ]


def ballistic_arc(p0, v0, z_land: float | None = None, duration_s: float | None = None,
                  n: int = _ARC_POINTS) -> np.ndarray:
    """Points (n, 3) of the free flight p(t) = p0 + v0 t - ½ g t² ẑ (Eq. 9) from release to landing.

    Landing is the instant the CoM descends through ``z_land`` (DESIGN.md §4); if ``z_land`` is None the
    arc lasts ``duration_s``. Returns an empty array when the flight never reaches ``z_land``.
    """
    p0 = np.asarray(p0, dtype=float).reshape(3)
    v0 = np.asarray(v0, dtype=float).reshape(3)
    if z_land is not None:
        # z(t) = z0 + vz t - ½ g t²  =  z_land  →  the later root is the descending crossing.
        disc = v0[2] ** 2 + 2.0 * GRAVITY * (p0[2] - float(z_land))
        if disc < 0.0:
            return np.zeros((0, 3))
        T = (v0[2] + math.sqrt(disc)) / GRAVITY
    elif duration_s is not None:
        T = float(duration_s)
    else:
        raise RecordingError("ballistic_arc needs z_land or duration_s")
    if not (T > 0.0 and math.isfinite(T)):
        return np.zeros((0, 3))
    t = np.linspace(0.0, T, n)[:, None]
    return p0 + v0 * t + np.array([0.0, 0.0, -0.5 * GRAVITY]) * t ** 2


_STAMP_TOKEN = "@@impactctl-stamp@@"


def _quat(R) -> np.ndarray:
    """Quaternion (x, y, z, w) of a rotation matrix; Pinocchio's (C++) when available."""
    try:
        import pinocchio as pin
    except ImportError:  # pragma: no cover - pin is a dependency; keep the numpy path for fakes
        return S.quat_from_matrix(R)
    q = pin.Quaternion(np.asarray(R, dtype=float)).coeffs()
    return -q if q[3] < 0 else q


def _finite(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if not np.isfinite(arr).all():
        raise RecordingError(f"{name} = {arr.tolist()} is not finite", hint="the simulation state diverged")
    return arr


class McapRecorder:
    """Records a run into an MCAP file; use it as a context manager around ``run_sequence``.

    Args:
        path: Final file path (``.mcap``). Its directory must exist.
        cell: The loaded :class:`impactctl.robot.Cell` (``cell.arms[name].link_poses(q)``).
        task: The validated :class:`impactctl.taskfile.TaskFile` (objects, fixtures, ``source``).
        plan: The :class:`impactctl.plan_types.SequencePlan` being executed.
        tf_rate_hz: Rate of the visual topics ``/tf`` and ``/scene`` [Hz], 100–250.
        joint_rate_hz: Rate of the joint topics [Hz], (0, 1000].
        seed: Planner seed (metadata).
        task_file: Task file path for the metadata (default: ``task.source``).
        compression: ``"zstd"``, ``"lz4"`` or ``"none"``.

    The simulation calls :meth:`on_tick` every control tick and :meth:`on_event` for every fired event.
    """

    def __init__(self, path: str | Path, cell, task, plan, *, tf_rate_hz: float = 100.0,
                 joint_rate_hz: float = 250.0, seed: int | None = None, task_file: str | Path | None = None,
                 compression: str = "zstd") -> None:
        if not (TF_RATE_RANGE[0] <= tf_rate_hz <= TF_RATE_RANGE[1]):
            raise RecordingError(f"tf_rate_hz = {tf_rate_hz} Hz is outside [{TF_RATE_RANGE[0]:g}, "
                                 f"{TF_RATE_RANGE[1]:g}] Hz", hint="visual topics are logged at 100-250 Hz")
        if not (0.0 < joint_rate_hz <= 1000.0):
            raise RecordingError(f"joint_rate_hz = {joint_rate_hz} Hz is outside (0, 1000] Hz")
        if compression not in ("zstd", "lz4", "none"):
            raise RecordingError(f"unknown compression {compression!r}", hint="zstd, lz4 or none")
        self.path = Path(path)
        self.cell, self.task, self.plan = cell, task, plan
        self.tf_rate_hz, self.joint_rate_hz = float(tf_rate_hz), float(joint_rate_hz)
        self.seed = seed
        self.task_file = task_file if task_file is not None else getattr(task, "source", None)
        self.compression = compression
        self._tmp: Path | None = None
        self._file: IO[bytes] | None = None
        self._writer = None
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self._last_tf_k = -1
        self._last_joint_k = -1
        self._last_t = -math.inf
        self._objects_now: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._skeletons: dict[str, list[np.ndarray]] = {}
        self._static_entities: list[dict] | None = None
        self._static_json: list[str] | None = None
        self.counts: dict[str, int] = {}
        self.closed = False

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> "McapRecorder":
        self.open()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False

    def open(self) -> None:
        """Create the temporary file, write the header, schemas, channels and metadata."""
        from mcap.writer import CompressionType, Writer

        if self._writer is not None or self.closed:
            raise RecordingError(f"{self.path}: recorder already opened")
        self._tmp = make_partial(self.path)
        try:
            self._file = open(self._tmp, "wb")
            comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                    "none": CompressionType.NONE}[self.compression]
            self._writer = Writer(self._file, compression=comp)
            self._writer.start(profile="", library=f"impactctl {_version()}")
            schema_ids = {name: self._writer.register_schema(name, "jsonschema", S.schema_bytes(name))
                          for name in S.SCHEMAS}
            topics = {"/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate",
                      "/events": "foxglove.Log"}
            for arm in self.plan.arm_names:
                topics[f"/{arm}/joint_states"] = "impactctl.JointStates"
                topics[f"/{arm}/joint_reference"] = "impactctl.JointStates"
            for topic, schema in topics.items():
                self._channels[topic] = self._writer.register_channel(topic, "json", schema_ids[schema])
                self.counts[topic] = 0
            self._writer.add_metadata("impactctl", self._metadata())
            self._static_entities = self._build_static_entities()
        except BaseException:
            self.abort()
            raise

    def close(self) -> Path:
        """Finish the file and move it onto ``path``; returns the final path."""
        if self.closed:
            return self.path
        if self._writer is None:
            raise RecordingError(f"{self.path}: recorder was never opened")
        try:
            self._writer.finish()
            self._file.flush()
            self._file.close()
        except BaseException:
            self.abort()
            raise
        self._writer = None
        self.closed = True
        commit_partial(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the recording: close and delete the temporary file; nothing appears under ``path``."""
        if self._file is not None and not self._file.closed:
            self._file.close()
        if self._tmp is not None:
            discard_partial(self._tmp)
        self._writer = None
        self.closed = True

    # ------------------------------------------------------------------ simulation callbacks
    def on_tick(self, t: float, arm_states: dict, refs: dict, object_poses: dict) -> None:
        """One control tick at simulation time ``t`` [s].

        Args:
            arm_states: ``{arm: (q, qd, qdd, tau)}`` measured [rad, rad/s, rad/s², N m].
            refs: ``{arm: (q_ref, qd_ref, qdd_ref)}`` planned.
            object_poses: ``{name: (position (3,), quaternion xyzw (4,), linear velocity (3,),
                angular velocity (3,))}`` in the world frame.
        """
        if self._writer is None:
            raise RecordingError(f"{self.path}: on_tick outside an open recording")
        t = float(t)
        if not math.isfinite(t) or t < 0.0:
            raise RecordingError(f"tick time t = {t} s must be finite and >= 0")
        if t < self._last_t:
            raise RecordingError(f"tick time went backwards: {t} s after {self._last_t} s")
        self._last_t = t
        k_tf = math.floor(t * self.tf_rate_hz + _EPS)
        k_joint = math.floor(t * self.joint_rate_hz + _EPS)
        if k_tf > self._last_tf_k:
            self._last_tf_k = k_tf
            self._write_visual(t, arm_states, object_poses)
        if k_joint > self._last_joint_k:
            self._last_joint_k = k_joint
            self._write_joints(t, arm_states, refs)

    def on_event(self, t: float, event) -> None:
        """A timed event (:class:`impactctl.plan_types.TimedEvent`) fired at simulation time ``t`` [s]."""
        if self._writer is None:
            raise RecordingError(f"{self.path}: on_event outside an open recording")
        t = float(t)
        if not math.isfinite(t) or t < 0.0:
            raise RecordingError(f"event time t = {t} s must be finite and >= 0")
        robots = ", ".join(event.robots) if event.robots else "-"
        text = f"step {event.step_index}: {event.kind} (robots: {robots}"
        text += f"; object: {event.object})" if event.object else ")"
        text += f" planned at {event.time_s:.4f} s"
        if event.data is not None:
            text += "; data: " + ", ".join(sorted(f.name for f in dataclasses.fields(event.data)))
        self._put("/events", t, S.log(_ns(t), text, name=f"impactctl.step{event.step_index}.{event.kind}"))

    # ------------------------------------------------------------------ writing
    def _put(self, topic: str, t: float, msg: dict | str) -> None:
        data = (msg if isinstance(msg, str) else json.dumps(msg, separators=(",", ":"), allow_nan=False)).encode()
        ch = self._channels[topic]
        seq = self._seq.get(ch, 0)
        self._seq[ch] = seq + 1
        ns = _ns(t)
        self._writer.add_message(ch, log_time=ns, data=data, publish_time=ns, sequence=seq)
        self.counts[topic] += 1

    def _write_visual(self, t: float, arm_states: dict, object_poses: dict) -> None:
        ns = _ns(t)
        transforms = []
        self._skeletons = {}
        for arm, state in arm_states.items():
            q = _finite(f"{arm}: q", state[0])
            origins = []
            for link, T in self.cell.arms[arm].link_poses(q).items():
                transforms.append(S.frame_transform(ns, WORLD, f"{arm}/{link}", T.translation,
                                                    _quat(T.rotation)))
                if "finger" not in link:
                    origins.append(np.asarray(T.translation, dtype=float))
            self._skeletons[arm] = origins
        objects = {}
        for name, (pos, xyzw, *_vel) in object_poses.items():
            p = _finite(f"object {name}: position", pos)
            qt = _finite(f"object {name}: quaternion", xyzw)
            norm = float(np.linalg.norm(qt))
            if p.shape != (3,) or qt.shape != (4,) or not norm > 0.0:
                raise RecordingError(f"object {name}: pose needs a position (3,) and a non-zero quaternion (4,)")
            qt = qt / norm
            objects[name] = (p, qt)
            transforms.append(S.frame_transform(ns, WORLD, name, p, qt))
        self._objects_now.update(objects)
        self._put("/tf", t, {"transforms": transforms})
        self._put("/scene", t, self._scene_json(ns))

    def _write_joints(self, t: float, arm_states: dict, refs: dict) -> None:
        ns = _ns(t)
        for arm, (q, qd, qdd, tau) in arm_states.items():
            names = self._joint_names(arm, len(np.asarray(q).reshape(-1)))
            self._put(f"/{arm}/joint_states", t, S.joint_states(
                ns, names, _finite(f"{arm}: q", q), _finite(f"{arm}: qd", qd), _finite(f"{arm}: qdd", qdd),
                _finite(f"{arm}: tau", tau)))
        for arm, (q, qd, qdd) in refs.items():
            names = self._joint_names(arm, len(np.asarray(q).reshape(-1)))
            self._put(f"/{arm}/joint_reference", t, S.joint_states(
                ns, names, _finite(f"{arm}: q_ref", q), _finite(f"{arm}: qd_ref", qd),
                _finite(f"{arm}: qdd_ref", qdd)))

    def _joint_names(self, arm: str, n: int) -> list[str]:
        names = list(getattr(self.cell.arms[arm], "joint_names", ()))
        return names if len(names) == n else [f"joint{i + 1}" for i in range(n)]

    # ------------------------------------------------------------------ scene content
    def _scene_json(self, ns: int) -> str:
        """The /scene message as JSON: moving entities serialised now, the static ones from a template."""
        moving = [json.dumps(e, separators=(",", ":"), allow_nan=False) for e in self._scene_entities(ns)]
        if self._static_json is None:
            static = [{**e, "timestamp": _STAMP_TOKEN} for e in self._static_entities or ()]
            self._static_json = [json.dumps(e, separators=(",", ":"), allow_nan=False) for e in static]
        stamp = json.dumps(S.stamp(ns), separators=(",", ":"))
        static = [e.replace(f'"{_STAMP_TOKEN}"', stamp) for e in self._static_json]
        return '{"deletions":[],"entities":[' + ",".join(moving + static) + "]}"

    def _scene_entities(self, ns: int) -> list[dict]:
        """The moving entities (objects at their measured poses, arm skeletons)."""
        out = []
        for name, (p, qt) in self._objects_now.items():
            size = self._object_size(name)
            if size is not None:
                out.append(S.entity(ns, WORLD, f"object/{name}", cubes=[S.cube(p, qt, size, _OBJECT_RGBA)],
                                    metadata={"kind": "object"}))
        for arm, origins in self._skeletons.items():  # the arm as a line through its link origins
            if len(origins) >= 2:
                out.append(S.entity(ns, WORLD, f"arm/{arm}", lines=[S.line_strip(origins, 0.02, _ARM_RGBA)],
                                    metadata={"kind": "arm"}))
        return out

    def _object_size(self, name: str):
        spec = getattr(self.task, "objects", {}).get(name)
        return None if spec is None else tuple(spec.size)

    def _build_static_entities(self) -> list[dict]:
        out = []
        for name, obj in getattr(self.plan.initial, "objects", {}).items():  # poses before the first tick
            self._objects_now[name] = (np.asarray(obj.pose.position, dtype=float),
                                       S.quat_from_matrix(obj.pose.rotation))
        for name, fx in getattr(self.task, "fixtures", {}).items():
            R = rpy_matrix(fx.pose.rpy)
            c = np.asarray(fx.pose.position, dtype=float)
            qt = S.quat_from_matrix(R)
            boxes = [(np.zeros(3), np.asarray(fx.size, dtype=float))] if fx.kind == "box" \
                else container_boxes(fx.size, fx.wall)
            cubes = [S.cube(c + R @ off, qt, size, _FIXTURE_RGBA) for off, size in boxes]
            out.append(S.entity(0, WORLD, f"fixture/{name}", cubes=cubes, metadata={"kind": fx.kind}))
        for step in self.plan.steps:
            spheres = []
            for vp in step.via_points:
                pos = self.cell.arms[vp.robot].fk(np.asarray(vp.q, dtype=float)).translation
                spheres.append(S.sphere(pos, _VIA_DIAMETER, _VIA_RGBA.get(vp.event, _VIA_DEFAULT_RGBA)))
            if spheres:
                out.append(S.entity(0, WORLD, f"via_points/step{step.index}", spheres=spheres,
                                    metadata={"skill": step.skill}))
            arc = _predicted_arc(step)
            if arc is not None and len(arc) >= 2:
                out.append(S.entity(0, WORLD, f"ballistic_arc/step{step.index}",
                                    lines=[S.line_strip(arc, 0.008, _ARC_RGBA)], metadata={"skill": step.skill}))
        return out

    def _metadata(self) -> dict[str, str]:
        path = "" if self.task_file is None else str(self.task_file)
        content = ""
        if path and Path(path).is_file():
            content = Path(path).read_text(encoding="utf-8", errors="replace")
        elif hasattr(self.task, "model_dump_json"):
            content = self.task.model_dump_json()
        return {"task_file": path, "task_content": content, "seed": "" if self.seed is None else str(self.seed),
                "impactctl_version": _version(), "cell": str(getattr(self.cell, "name", "")),
                "tf_rate_hz": f"{self.tf_rate_hz:g}", "joint_rate_hz": f"{self.joint_rate_hz:g}",
                "arms": ",".join(self.plan.arm_names)}


def _predicted_arc(step) -> np.ndarray | None:
    """The predicted flight of a toss step from its prediction/data, or None.

    Uses ``ballistic_arc`` / ``arc`` (a list of points) if the skill gave one; otherwise ``release_position`` and
    ``release_velocity`` (object CoM [m], [m/s]) with the landing height ``target_position[2]``.
    """
    if step.skill != "toss":
        return None
    src = {**getattr(step, "data", {}), **step.prediction}
    given = src.get("ballistic_arc", src.get("arc"))  # the toss skill puts its sampled arc in data["arc"]
    if given is not None:
        arc = np.asarray(given, dtype=float)
        return arc if arc.ndim == 2 and arc.shape[1] == 3 and np.isfinite(arc).all() else None
    p0, v0 = src.get("release_position"), src.get("release_velocity")
    if p0 is None or v0 is None:
        return None
    p0, v0 = np.asarray(p0, dtype=float), np.asarray(v0, dtype=float)
    if p0.shape != (3,) or v0.shape != (3,) or not (np.isfinite(p0).all() and np.isfinite(v0).all()):
        return None
    target = src.get("target_position")
    z_land = float(target[2]) if target is not None else None
    flight = src.get("flight_time_s")
    if z_land is None and flight is None:
        return None
    return ballistic_arc(p0, v0, z_land=z_land, duration_s=flight)


def _version() -> str:
    from impactctl import __version__

    return __version__
