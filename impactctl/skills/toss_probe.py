"""A tossed parcel's touchdown and settling computed with the simulation's own contact model.

The rest check (:mod:`impactctl.skills.toss_rest`) bounds where a landed parcel goes with a drop and a Coulomb
slide; two things that bound does not have are computed here, in PyBullet as :mod:`impactctl.sim.world` sets it
up (1 ms steps, its solver, static parts of friction and restitution 1 that Bullet multiplies with the
parcel's own values, resting parcels sleeping until touched):

* :func:`touchdown_rebound` — the parcel alone on a floor plate at the container floor's height, followed from
  its first rise until it is back at that height (at most ``REBOUND_HORIZON_S``): an edge touchdown turns the
  rotation back into an upward rebound far larger than the restitution gives (module doc of ``toss_rest``).
* :func:`settle` — the parcel landing into the container itself: its floor and walls (the planner's and the
  simulation's boxes, :func:`impactctl.scene.fixture_boxes`) and the parcels already lying in it, as the
  bodies they are (mass, inertia, friction, restitution; each laid on the face nearest down, its lowest point
  where the plan put it), followed until every body is still (speed < ``STILL_SPEED``, angular speed <
  ``STILL_SPIN`` for ``STILL_HOLD_S``, the toss monitor's test) or ``SETTLE_HORIZON_S`` has passed.

One PyBullet client serves every probe of the process, its world reset for each (``resetSimulation``: no body or
contact of an earlier probe is carried into the next, a result depends on its call alone; connecting a client
costs 12 ms, more than a touchdown). It never holds client id 0, PyBullet's default, which the simulation's own
client gets.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from impactctl import scene

#: How long a touchdown's rebound is followed at most [s], and the physics step of the simulation [s].
REBOUND_HORIZON_S = 0.5
PROBE_DT_S = 1e-3
#: How long a settling is followed at most [s] (the parcels measured in the throughput benchmark are still
#: 0.3-0.8 s after their landing).
SETTLE_HORIZON_S = 1.5
#: A body is still below this speed [m/s] and angular speed [rad/s], held for ``STILL_HOLD_S`` [s]
#: (:class:`impactctl.skills.toss_outcome.TossMonitor`'s test).
STILL_SPEED = 0.01
STILL_SPIN = 0.1
STILL_HOLD_S = 0.1


@dataclass(frozen=True)
class Body:
    """The parcel a touchdown is computed for: edge lengths [m], mass [kg], principal inertia [kg m²], friction
    and restitution (against a support of 1 and 1, which Bullet multiplies in)."""

    size: tuple[float, float, float]
    mass: float
    inertia: tuple[float, float, float]
    friction: float
    restitution: float


@dataclass(frozen=True)
class Rebound:
    """The flight after a touchdown: CoM positions (k, 3) [m], velocities (k, 3) [m/s] and orientations
    (k, 3, 3), from the first rise of the CoM until it is back at its height then (empty: no rise)."""

    positions: np.ndarray
    velocities: np.ndarray
    rotations: np.ndarray


@dataclass(frozen=True)
class Lying:
    """A parcel already lying where the tossed one lands: its body, pose (4x4, the plan's) and name."""

    name: str
    body: Body
    pose: np.ndarray


@dataclass(frozen=True)
class Settling:
    """A landing followed to rest (:func:`settle`): the tossed parcel's CoM positions (k, 3) [m], velocities
    (k, 3) [m/s] and orientations (k, 3, 3) every step, where each lying parcel ended (name -> CoM [m]) and
    whether all were still at the end (False: the horizon ended first)."""

    positions: np.ndarray
    velocities: np.ndarray
    rotations: np.ndarray
    lying_ends: dict[str, np.ndarray]
    still: bool


def _connect_off_default(p: Any) -> int:
    """A new DIRECT client whose id is not 0 (PyBullet's default client, for calls that name none)."""
    from impactctl.sim.world import _drop_renderer  # a probe never renders: 4.4 MB of the client's 29 MB

    c = int(p.connect(p.DIRECT))
    if c == 0:
        other = int(p.connect(p.DIRECT))
        p.disconnect(physicsClientId=0)
        c = other
    _drop_renderer(p, c)
    return c


class _Probe:
    """The process's probe client (module doc), its world reset and set up as :mod:`impactctl.sim.world` sets
    one up (gravity, step, solver); the client keeps ~25 MB for the process's life."""

    _client: int | None = None

    def __init__(self) -> None:
        from impactctl.sim import pybullet_  # the simulation's engine, loaded when a probe is computed
        from impactctl.sim.world import reset_physics

        self.p = p = pybullet_.load()  # without its banner on stderr
        if _Probe._client is None or not p.isConnected(physicsClientId=_Probe._client):
            _Probe._client = _connect_off_default(p)
        self.client = c = _Probe._client
        reset_physics(p, c, PROBE_DT_S)  # the simulation's own set-up

    def static_box(self, half: np.ndarray, T: np.ndarray) -> int:
        """A static box of half extents ``half`` [m] at pose ``T`` (4x4), built as the simulation builds its
        fixtures (:func:`impactctl.sim.world.static_box`), without a visual shape. Its orientation is SciPy's
        quaternion of ``T``'s rotation, as the probe has always given it: the simulation's own
        (:func:`~impactctl.spatial.quat_from_matrix`) differs from it in the last bits for some turned boxes,
        which moves a settling in a turned container by a few 1e-16 m."""
        from impactctl.sim.world import static_box

        quat = Rotation.from_matrix(np.asarray(T, float)[:3, :3]).as_quat()
        return static_box(self.p, self.client, half, T, quaternion=quat)

    def floor(self) -> None:
        """A floor plate, top at z = 0."""
        self.static_box(np.array([5.0, 5.0, 0.05]), np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -0.05],
                                                               [0, 0, 0, 1.0]]))

    def body(self, spec: Body, position: np.ndarray, rotation: np.ndarray, velocity: np.ndarray,
             sleeping: bool = False) -> int:
        """A new parcel body of ``spec`` at ``position`` [m], turned ``rotation``, moving (``sleeping``: allowed
        to sleep at rest, as the simulation's parcels)."""
        p, c = self.p, self.client
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=(0.5 * np.asarray(spec.size)).tolist(),
                                       physicsClientId=c)
        quat = Rotation.from_matrix(np.asarray(rotation, float)).as_quat().tolist()
        b = p.createMultiBody(spec.mass, shape, -1, np.asarray(position, float).tolist(), quat, physicsClientId=c)
        extra = {"activationState": p.ACTIVATION_STATE_ENABLE_SLEEPING} if sleeping else {}
        p.changeDynamics(b, -1, localInertiaDiagonal=list(spec.inertia), lateralFriction=spec.friction,
                         restitution=spec.restitution, linearDamping=0.0, angularDamping=0.0, physicsClientId=c,
                         **extra)
        p.resetBaseVelocity(b, np.asarray(velocity, float).tolist(), [0.0, 0.0, 0.0], physicsClientId=c)
        return int(b)

    def state(self, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Body ``b``'s CoM position [m], orientation (3x3), velocity [m/s] and angular velocity [rad/s]."""
        p, c = self.p, self.client
        pos, q = p.getBasePositionAndOrientation(b, physicsClientId=c)
        vel, w = p.getBaseVelocity(b, physicsClientId=c)
        return (np.array(pos), np.array(p.getMatrixFromQuaternion(q), float).reshape(3, 3), np.array(vel),
                np.array(w))


def touchdown_rebound(spec: Body, position: np.ndarray, velocity: np.ndarray, rotation: np.ndarray,
                      floor_z: float) -> Rebound:
    """The rebound flight (:class:`Rebound`, world frame) of a parcel at ``position`` [m] with ``velocity``
    [m/s] and orientation ``rotation`` (no spin) falling onto a floor at ``floor_z`` [m] (module doc)."""
    probe = _Probe()
    probe.floor()
    p, c = probe.p, probe.client
    lift = np.array([0.0, 0.0, floor_z])
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    b = probe.body(spec, np.asarray(position, float) - lift, rotation, velocity)
    z_rise = None
    for _ in range(int(round(REBOUND_HORIZON_S / PROBE_DT_S))):
        p.stepSimulation(physicsClientId=c)
        pos, q = p.getBasePositionAndOrientation(b, physicsClientId=c)
        vel, _w = p.getBaseVelocity(b, physicsClientId=c)
        if z_rise is None and vel[2] > 0.0:
            z_rise = pos[2]  # the first rise: the touchdown turned the fall
        if z_rise is not None:
            if pos[2] < z_rise:
                break  # back at the height it rose from
            R = np.array(p.getMatrixFromQuaternion(q), float).reshape(3, 3)
            rows.append((np.array(pos) + lift, np.array(vel), R))
    if not rows:
        return Rebound(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3, 3)))
    return Rebound(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows]))


def lying_flat(pose: np.ndarray, size: np.ndarray) -> np.ndarray:
    """``pose`` (4x4) of a box of edge lengths ``size`` [m] turned the least way onto the face nearest down, its
    lowest point kept at the height it has (how a parcel the plan puts at its landing orientation lies)."""
    T = np.asarray(pose, float)
    R = T[:3, :3]
    k = int(np.argmax(np.abs(R[2])))  # the body axis nearest the vertical
    a = R[:, k]
    axis = np.cross(a, [0.0, 0.0, float(np.sign(a[2]))])
    turn = Rotation.from_rotvec(axis / max(float(np.linalg.norm(axis)), 1e-300)
                                * float(np.arctan2(np.linalg.norm(axis), abs(a[2]))))
    out = np.eye(4)
    out[:3, :3] = turn.as_matrix() @ R
    out[:3, 3] = T[:3, 3]
    out[2, 3] += scene.vertical_half_extent(out[:3, :3], size) - scene.vertical_half_extent(R, size)
    return out


def settle(spec: Body, position: np.ndarray, velocity: np.ndarray, rotation: np.ndarray,
           parts: Sequence[scene.SceneBox], lying: Sequence[Lying] = ()) -> Settling:
    """The parcel ``spec`` landing at ``position`` [m] with ``velocity`` [m/s] in orientation ``rotation`` (no
    spin) among the static ``parts`` (a container's floor and walls) and the ``lying`` parcels, followed to rest
    (:class:`Settling`, world frame; module doc)."""
    probe = _Probe()
    for part in parts:
        probe.static_box(0.5 * np.asarray(part.size, float), part.pose)
    others = [(ob.name, probe.body(ob.body, (T := lying_flat(ob.pose, np.asarray(ob.body.size)))[:3, 3],
                                   T[:3, :3], np.zeros(3), sleeping=True)) for ob in lying]
    b = probe.body(spec, position, rotation, velocity, sleeping=True)
    p, c = probe.p, probe.client
    hold, still = int(round(STILL_HOLD_S / PROBE_DT_S)), 0
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for _ in range(int(round(SETTLE_HORIZON_S / PROBE_DT_S))):
        p.stepSimulation(physicsClientId=c)
        pos, R, vel, w = probe.state(b)
        rows.append((pos, vel, R))
        calm = all(np.linalg.norm(s[2]) < STILL_SPEED and np.linalg.norm(s[3]) < STILL_SPIN
                   for s in [(pos, R, vel, w)] + [probe.state(o) for _, o in others])
        still = still + 1 if calm else 0
        if still >= hold:
            break
    ends = {name: probe.state(o)[0] for name, o in others}
    return Settling(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                    ends, still >= hold)


__all__ = ["PROBE_DT_S", "REBOUND_HORIZON_S", "SETTLE_HORIZON_S", "STILL_HOLD_S", "STILL_SPEED", "STILL_SPIN",
           "Body", "Lying", "Rebound", "Settling", "lying_flat", "settle", "touchdown_rebound"]
