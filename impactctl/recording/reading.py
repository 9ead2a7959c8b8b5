"""Read an impactctl MCAP log back into arrays (``impactctl plot``, tests): the log alone, no task file.

:func:`read_log` returns a :class:`RunLog`: per arm the measured and planned joint series, the tool
series and the limits (metadata ``impactctl.limits``), the objects' tracks from ``/tf``, the events, the
scene metadata (fixtures, toss targets) and the URDF.
"""

from __future__ import annotations

import json
import re
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impactctl.errors import ImpactError


class LogReadError(ImpactError):
    """The file is not a readable impactctl log (bad input: exit code 2)."""

    exit_code = 2


@dataclass(frozen=True)
class JointSeries:
    """Joint samples of one arm: ``t`` (n,) [s]; ``q``, ``qd``, ``qdd`` (n, dof); ``tau`` (n, dof) or empty."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray


@dataclass(frozen=True)
class ToolSeries:
    """Tool point samples of one arm: ``t`` (n,) [s], positions (n, 3) [m], speeds (n,) [m/s]."""

    t: np.ndarray
    position: np.ndarray
    reference_position: np.ndarray
    speed: np.ndarray
    reference_speed: np.ndarray


@dataclass(frozen=True)
class ArmLog:
    """One arm: measured and planned joints, the tool, and the limits (``impactctl.limits`` JSON)."""

    name: str
    measured: JointSeries
    reference: JointSeries
    tool: ToolSeries
    limits: dict[str, Any]


@dataclass(frozen=True)
class Track:
    """An object's CoM positions (n, 3) [m] at times ``t`` (n,) [s], from ``/tf``."""

    t: np.ndarray
    position: np.ndarray


@dataclass(frozen=True)
class LoggedEvent:
    """One ``/events`` line: log time [s], ``name`` (``impactctl.step<i>.<kind>``) and text."""

    t: float
    name: str
    message: str

    @property
    def kind(self) -> str:
        return self.name.rsplit(".", 1)[-1]

    @property
    def step(self) -> int:
        return int(self.name.split(".")[1].removeprefix("step"))

    @property
    def robots(self) -> tuple[str, ...]:
        """The arms of the event, from the message ``step <i>: <kind> (robots: a, b; ...)`` the recorder writes."""
        m = re.search(r"\(robots: ([^;)]*)", self.message)
        return () if m is None or m.group(1) == "-" else tuple(r.strip() for r in m.group(1).split(","))


@dataclass(frozen=True)
class RunLog:
    """Everything ``impactctl plot`` draws, read from the MCAP file."""

    path: Path
    arms: dict[str, ArmLog]
    objects: dict[str, Track]
    events: tuple[LoggedEvent, ...]
    scene: dict[str, Any]
    metadata: dict[str, str]
    robot_description: str


def _series(msgs: list[tuple[float, dict]]) -> JointSeries:
    if not msgs:
        return JointSeries(*(np.zeros((0,)) for _ in range(5)))
    t = np.array([m[0] for m in msgs])

    def col(key: str) -> np.ndarray:
        return np.array([m[1][key] for m in msgs], dtype=float)
    tau = col("effort") if msgs[0][1]["effort"] else np.zeros((len(msgs), 0))
    return JointSeries(t, col("position"), col("velocity"), col("acceleration"), tau)


def _tool(msgs: list[tuple[float, dict]]) -> ToolSeries:
    def vec(key: str) -> np.ndarray:
        return np.array([[m[1][key][k] for k in "xyz"] for m in msgs], dtype=float).reshape(-1, 3)
    return ToolSeries(np.array([m[0] for m in msgs]), vec("position"), vec("reference_position"),
                      np.array([m[1]["speed"] for m in msgs]), np.array([m[1]["reference_speed"] for m in msgs]))


def read_log(path: str | Path) -> RunLog:
    """Read an ``impactctl run --log`` file; raises :class:`LogReadError` if it is not one."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = Path(path)
    by_topic: dict[str, list[tuple[float, dict]]] = defaultdict(list)
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            f.seek(0)
            for _schema, channel, message in make_reader(f).iter_messages():
                by_topic[channel.topic].append((message.log_time * 1e-9, json.loads(message.data)))
    except OSError as exc:
        raise LogReadError(f"{path}: cannot read: {exc}") from exc
    except (McapError, ValueError, EOFError) as exc:
        raise LogReadError(f"{path}: not a readable MCAP file ({exc})",
                             hint="pass a log written by `impactctl run --log`") from exc
    if "impactctl" not in metadata or "impactctl.limits" not in metadata:
        raise LogReadError(f"{path}: no impactctl metadata", hint="pass a log written by `impactctl run --log`")
    arms = {}
    for name in filter(None, metadata["impactctl"].get("arms", "").split(",")):
        limits = json.loads(metadata["impactctl.limits"].get(name, "{}"))
        arms[name] = ArmLog(name, _series(by_topic[f"/{name}/joint_states"]),
                            _series(by_topic[f"/{name}/joint_reference"]), _tool(by_topic[f"/{name}/tool"]), limits)
    tracks: dict[str, list[tuple[float, list[float]]]] = defaultdict(list)
    object_names = {o["name"] for o in json.loads(metadata.get("impactctl.scene", {}).get("json", "{}"))
                    .get("objects", [])}
    for t, msg in by_topic["/tf"]:
        for tr in msg["transforms"]:
            if tr["child_frame_id"] in object_names:
                tracks[tr["child_frame_id"]].append((t, [tr["translation"][k] for k in "xyz"]))
    objects = {n: Track(np.array([s[0] for s in v]), np.array([s[1] for s in v]).reshape(-1, 3))
               for n, v in tracks.items()}
    events = tuple(LoggedEvent(t, m["name"], m["message"]) for t, m in by_topic["/events"])
    scene = json.loads(metadata.get("impactctl.scene", {}).get("json", "{}"))
    urdf = by_topic["/robot_description"][0][1]["data"] if by_topic["/robot_description"] else ""
    return RunLog(path, arms, objects, events, scene, metadata["impactctl"], urdf)


def landing_point(track: Track, t_release: float, z_land: float) -> tuple[float, np.ndarray] | None:
    """(time [s], CoM position [m]) where the track first descends through ``z_land`` after ``t_release``
    (linear interpolation between samples), or None."""
    keep = track.t >= t_release
    t, p = track.t[keep], track.position[keep]
    for i in range(1, len(t)):
        if p[i - 1, 2] > z_land >= p[i, 2] and p[i, 2] < p[i - 1, 2]:
            s = (p[i - 1, 2] - z_land) / (p[i - 1, 2] - p[i, 2])
            return float(t[i - 1] + s * (t[i] - t[i - 1])), p[i - 1] + s * (p[i] - p[i - 1])
    return None
