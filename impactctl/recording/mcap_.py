"""MCAP log of a run, with channels Foxglove understands (JSON message encoding, ``jsonschema`` schemas).

Channels (see ``docs/logging.md``):

========================== ============================ ===================================================
topic                      schema                       content
========================== ============================ ===================================================
``/robot_description``     ``std_msgs/msg/String``      the cell's URDF, meshes embedded (once, t = 0)
``/robot_model``           ``foxglove.SceneUpdate``     the same link meshes as frame-locked ModelPrimitives
                                                        (once): for viewers without the URDF layer
``/tf``                    ``foxglove.FrameTransforms`` the URDF tree: world → ``<arm>_<root>``, parent link →
                                                        child link per joint, world → ``<object>``; visual rate
``/objects``               ``foxglove.SceneUpdate``     one cube per object, frame-locked (once)
``/fixtures``              ``foxglove.SceneUpdate``     tables and containers (once)
``/scene``                 ``foxglove.SceneUpdate``     via-points and predicted toss arcs (once)
``/<arm>/joint_states``    ``impactctl.JointStates``    measured q, q̇, q̈, τ; joint rate
``/<arm>/joint_reference`` ``impactctl.JointStates``    planned q, q̇, q̈ (effort empty); joint rate
``/<arm>/joint_limits``    ``impactctl.JointLimits``    the arm's limits, 10 Hz (lines for Plot panels)
``/<arm>/tool``            ``impactctl.ToolState``      tool point position and speed, measured and planned
``/events``                ``foxglove.Log``             every timed event (attach, release, impact, ...)
========================== ============================ ===================================================

Metadata records: ``impactctl`` (task file path and content, seed, version, cell, arms, rates),
``impactctl.limits`` (per arm, JSON) and ``impactctl.scene`` (fixtures, objects, toss targets, JSON): what
``impactctl plot`` needs besides the messages. A Foxglove layout is written next to the log
(``run.mcap`` → ``run.layout.json``). Files are written under temporary names and renamed onto the final
paths only by a clean :meth:`McapRecorder.close`; an exception inside the ``with`` block deletes them.
Log times are simulation times (t = 0 is the start of the sequence) in nanoseconds.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from impactctl.atomic import atomic_write_text, commit_partial, discard_partial, make_partial
from impactctl.errors import RecordingError
from impactctl.recording import scene
from impactctl.recording import schemas as S
from impactctl.recording.urdf import WORLD, build_robot_model

if TYPE_CHECKING:
    from impactctl.plan_types import SequencePlan, TimedEvent
    from impactctl.robot.cell import Cell
    from impactctl.robot.model import Arm
    from impactctl.taskfile import TaskFile

TF_RATE_RANGE = (100.0, 250.0)  # [Hz] visual topics: not 1 kHz
LIMITS_RATE_HZ = 10.0  # [Hz] /<arm>/joint_limits
_EPS = 1e-6  # tolerance on tick times when decimating [in periods]


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def layout_path(log_path: str | Path) -> Path:
    """The Foxglove layout written next to a log: ``run.mcap`` → ``run.layout.json``."""
    p = Path(log_path)
    return p.with_name(p.stem + ".layout.json")


def _finite(name: str, value: npt.ArrayLike) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if not np.isfinite(arr).all():
        raise RecordingError(f"{name} = {arr.tolist()} is not finite", hint="the simulation state diverged")
    return arr


class McapRecorder:
    """Records a run into an MCAP file; use it as a context manager around ``run_sequence``.

    Args:
        path: Final file path (``.mcap``). Its directory must exist.
        cell: The loaded :class:`impactctl.robot.Cell`.
        task: The validated :class:`impactctl.taskfile.TaskFile` (objects, fixtures, ``source``).
        plan: The :class:`impactctl.plan_types.SequencePlan` being executed.
        tf_rate_hz: Rate of ``/tf`` [Hz], 100–250.
        joint_rate_hz: Rate of the joint and tool topics [Hz], (0, 1000].
        seed: Planner seed (metadata).
        task_file: Task file path for the metadata (default: ``task.source``).
        compression: ``"zstd"``, ``"lz4"`` or ``"none"``.
        write_layout: Also write the Foxglove layout next to the log (:func:`layout_path`).

    The simulation calls :meth:`on_tick` every control tick and :meth:`on_event` for every fired event.
    """

    def __init__(self, path: str | Path, cell: Cell, task: TaskFile, plan: SequencePlan, *, tf_rate_hz: float = 100.0,
                 joint_rate_hz: float = 250.0, seed: int | None = None, task_file: str | Path | None = None,
                 compression: str = "zstd", write_layout: bool = True) -> None:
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
        self.write_layout = write_layout
        self._tmp: Path | None = None
        self._file: IO[bytes] | None = None
        self._writer: Any = None
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self._last_k = {"tf": -1, "joint": -1, "limits": -1}
        self._last_t = -math.inf
        self.model = build_robot_model(cell)
        self.counts: dict[str, int] = {}
        self.closed = False

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> McapRecorder:
        self.open()
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> Literal[False]:
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False

    def open(self) -> None:
        """Create the temporary file; write schemas, channels, metadata and the static topics (t = 0)."""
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
            for topic, schema in self._topics().items():
                self._channels[topic] = self._writer.register_channel(topic, "json", schema_ids[schema])
                self.counts[topic] = 0
            for name, record in self._metadata().items():
                self._writer.add_metadata(name, record)
            self._write_static()
        except BaseException:
            self.abort()
            raise

    def close(self) -> Path:
        """Finish the file and move it onto ``path`` (and the layout next to it); returns the final path."""
        if self.closed:
            return self.path
        if self._writer is None or self._file is None or self._tmp is None:
            raise RecordingError(f"{self.path}: recorder was never opened")
        try:
            self._writer.finish()
            self._file.flush()
            self._file.close()
            if self.write_layout:
                from impactctl.recording.layout import foxglove_layout

                atomic_write_text(layout_path(self.path), json.dumps(foxglove_layout(self.cell), indent=2) + "\n")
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
    def on_tick(self, t: float, arm_states: Mapping[str, tuple[np.ndarray, ...]],
                refs: Mapping[str, tuple[np.ndarray, ...]], object_poses: Mapping[str, tuple[np.ndarray, ...]]) -> None:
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
        if self._due("tf", t, self.tf_rate_hz):
            self._write_tf(t, arm_states, object_poses)
        if self._due("joint", t, self.joint_rate_hz):
            self._write_joints(t, arm_states, refs)
        if self._due("limits", t, LIMITS_RATE_HZ):
            for arm in arm_states:
                lim = self.cell.arms[arm].limits
                self._put(f"/{arm}/joint_limits", t, S.joint_limits(_ns(t), self._joint_names(arm), lim))

    def on_event(self, t: float, event: TimedEvent) -> None:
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
    def _topics(self) -> dict[str, str]:
        topics = {"/robot_description": "std_msgs/msg/String", "/robot_model": "foxglove.SceneUpdate",
                  "/tf": "foxglove.FrameTransforms", "/objects": "foxglove.SceneUpdate",
                  "/fixtures": "foxglove.SceneUpdate", "/scene": "foxglove.SceneUpdate", "/events": "foxglove.Log"}
        for arm in self.plan.arm_names:
            topics[f"/{arm}/joint_states"] = "impactctl.JointStates"
            topics[f"/{arm}/joint_reference"] = "impactctl.JointStates"
            topics[f"/{arm}/joint_limits"] = "impactctl.JointLimits"
            topics[f"/{arm}/tool"] = "impactctl.ToolState"
        return topics

    def _due(self, which: str, t: float, rate_hz: float) -> bool:
        k = math.floor(t * rate_hz + _EPS)
        if k > self._last_k[which]:
            self._last_k[which] = k
            return True
        return False

    def _put(self, topic: str, t: float, msg: dict) -> None:
        data = json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
        ch = self._channels[topic]
        seq = self._seq.get(ch, 0)
        self._seq[ch] = seq + 1
        ns = _ns(t)
        self._writer.add_message(ch, log_time=ns, data=data, publish_time=ns, sequence=seq)
        self.counts[topic] += 1

    def _write_static(self) -> None:
        self._put("/robot_description", 0.0, {"data": self.model.urdf})
        for topic, entities in (("/robot_model", scene.robot_model_entities(self.model)),
                                ("/objects", scene.object_entities(self.task)),
                                ("/fixtures", scene.fixture_entities(self.task)),
                                ("/scene", scene.plan_entities(self.cell, self.plan))):
            self._put(topic, 0.0, {"deletions": [], "entities": entities})

    def _write_tf(self, t: float, arm_states: Mapping[str, tuple[np.ndarray, ...]],
                  object_poses: Mapping[str, tuple[np.ndarray, ...]]) -> None:
        ns = _ns(t)
        poses = {arm: self.cell.arms[arm].link_poses(_finite(f"{arm}: q", state[0]))
                 for arm, state in arm_states.items()}
        transforms = []
        for edge in self.model.edges:
            if edge.arm not in poses:
                continue
            child = poses[edge.arm][edge.child_link]
            rel = child if edge.parent_link is None else poses[edge.arm][edge.parent_link].actInv(child)
            transforms.append(S.frame_transform(ns, edge.parent, edge.child, rel.translation,
                                                S.quat_from_matrix(rel.rotation)))
        for name, (pos, xyzw, *_vel) in object_poses.items():
            p = _finite(f"object {name}: position", pos)
            qt = _finite(f"object {name}: quaternion", xyzw)
            norm = float(np.linalg.norm(qt))
            if p.shape != (3,) or qt.shape != (4,) or not norm > 0.0:
                raise RecordingError(f"object {name}: pose needs a position (3,) and a non-zero quaternion (4,)")
            transforms.append(S.frame_transform(ns, WORLD, name, p, qt / norm))
        self._put("/tf", t, {"transforms": transforms})

    def _write_joints(self, t: float, arm_states: Mapping[str, tuple[np.ndarray, ...]],
                      refs: Mapping[str, tuple[np.ndarray, ...]]) -> None:
        ns = _ns(t)
        for arm, (q, qd, qdd, tau) in arm_states.items():
            self._put(f"/{arm}/joint_states", t, S.joint_states(
                ns, self._joint_names(arm), _finite(f"{arm}: q", q), _finite(f"{arm}: qd", qd),
                _finite(f"{arm}: qdd", qdd), _finite(f"{arm}: tau", tau)))
        for arm, (q, qd, qdd) in refs.items():
            self._put(f"/{arm}/joint_reference", t, S.joint_states(
                ns, self._joint_names(arm), _finite(f"{arm}: q_ref", q), _finite(f"{arm}: qd_ref", qd),
                _finite(f"{arm}: qdd_ref", qdd)))
        for arm, (q, qd, *_rest) in arm_states.items():
            if arm not in refs:
                continue
            model = self.cell.arms[arm]
            q_ref, qd_ref, _ = refs[arm]
            p, v = model.fk(q).translation, model.jacobian(q)[:3] @ np.asarray(qd, dtype=float)
            p_ref = model.fk(q_ref).translation
            v_ref = model.jacobian(q_ref)[:3] @ np.asarray(qd_ref, dtype=float)
            self._put(f"/{arm}/tool", t, S.tool_state(ns, p, p_ref, float(np.linalg.norm(v)),
                                                      float(np.linalg.norm(v_ref)), model.ee_v_max))

    def _joint_names(self, arm: str) -> list[str]:
        return list(self.cell.arms[arm].joint_names)

    def _metadata(self) -> dict[str, dict[str, str]]:
        path = "" if self.task_file is None else str(self.task_file)
        content = ""
        if path and Path(path).is_file():
            content = Path(path).read_text(encoding="utf-8", errors="replace")
        elif hasattr(self.task, "model_dump_json"):
            content = self.task.model_dump_json()
        run = {"task_file": path, "task_content": content, "seed": "" if self.seed is None else str(self.seed),
               "impactctl_version": _version(), "cell": str(getattr(self.cell, "name", "")),
               "tf_rate_hz": f"{self.tf_rate_hz:g}", "joint_rate_hz": f"{self.joint_rate_hz:g}",
               "arms": ",".join(self.plan.arm_names), "duration_s": repr(float(self.plan.duration_s))}
        limits = {arm: json.dumps(arm_limits(self.cell.arms[arm])) for arm in self.plan.arm_names}
        return {"impactctl": run, "impactctl.limits": limits,
                "impactctl.scene": {"json": json.dumps(scene.scene_metadata(self.task, self.plan), allow_nan=False)}}


def arm_limits(arm: Arm) -> dict[str, Any]:
    """The limits of an :class:`impactctl.robot.model.Arm` as JSON values ([rad], [rad/s], ..., [m/s])."""
    lim = arm.limits

    def floats(v: npt.ArrayLike | None) -> list[float] | None:
        return None if v is None else [float(x) for x in np.asarray(v, dtype=float).reshape(-1)]
    return {"joint_names": list(arm.joint_names), "q_min": floats(lim.q_min), "q_max": floats(lim.q_max),
            "v_max": floats(lim.v_max), "a_max": floats(lim.a_max), "j_max": floats(lim.j_max),
            "tau_max": floats(lim.tau_max), "ee_v_max": float(arm.ee_v_max), "ee_w_max": float(arm.ee_w_max)}


def _version() -> str:
    from impactctl import __version__

    return __version__
