"""The PyBullet world of a task: the cell's arms (the same URDFs as Pinocchio), objects, fixtures, ground.

* Arms: ``arm.urdf_path`` loaded with fixed bases at the cell's base poses and the URDF inertias
  (``URDF_USE_INERTIA_FROM_FILE``; PyBullet resolves the ERD URDF's ``package://`` meshes itself). Joint
  damping and link damping are zeroed and the default velocity motors disabled, so the arm joints move
  only under the torques the tracker applies (``TORQUE_CONTROL``). The finger joints are held by stiff
  position motors at the value the Pinocchio reduced model locks them at.
* Tools: the hand and fingers are the tool. Suction (pick/toss) is a fixed constraint created between
  the last arm link and the object at the planned relative pose (:meth:`SimWorld.attach`); for grabbing,
  the hand and finger links get a high lateral friction (``PAD_FRICTION``); the boxing pusher is the rigid
  hand itself.
* Objects: boxes with the task's size, mass, principal inertia (``localInertiaDiagonal``), friction and
  restitution, no damping. Fixtures: static boxes, split by :func:`impactctl.scene.scene_boxes` exactly as
  the planner's collision model splits them (a container is a floor plate plus four walls inside its outer
  bounding box; pose = bounding-box centre, as in the task file). Ground: the planner's ground box
  (:func:`impactctl.scene.ground_box`), its top face at z = 0 or at the bottom of the lowest fixture when
  that is lower (:func:`ground_height`).
* Contact combination: Bullet multiplies the two bodies' friction and restitution coefficients, so the
  ground and the fixtures get friction 1 and restitution 1: an object–support contact uses the object's
  friction and restitution (the parcel–table values the skills plan with); the fixture's ``friction``
  field is not used here. Object–pad contacts get ``PAD_FRICTION`` × the object's friction.
* 1 kHz fixed steps; the base links' contacts with the ground and the fixtures are filtered out.
* Static boxes (fixtures, ground) are Bullet rigid bodies, the rest multibodies; an arm's own link pairs are
  filtered out of the broad phase (they never collide, as a body's own links in PyBullet: docs/simulation.md §1).
* Memory: a headless world costs ~25 MB, nearly all of it PyBullet's command and stream buffers of the
  client (24.6 MB at ``connect``); the arms, fixtures and parcels themselves ~0.3 MB (40 parcels 0.4 MB).
  Two things PyBullet adds are switched off: its file cache (``enableFileCaching=0``: 10.2 MB allocated
  at the first URDF, which a world loads once, so the cache never serves a second read) and, headless,
  its software renderer (:func:`_drop_renderer`, 4.4 MB). Measured with glibc ``mallinfo2``, PyBullet 3.2.7.
* The calls of every tick (joint states, torques, stepping, base poses and velocities, contact points) pass
  their arguments positionally: given one keyword argument, PyBullet's argument parser looks every optional
  keyword of the function up by name (a C string made a Python string each time), ~0.3-1 µs a call.
* Objects in play (:meth:`SimWorld.put_in_play`) are the ones whose contacts and speed are read every step;
  settled ones are frozen (:meth:`SimWorld.freeze`, :mod:`impactctl.sim.settling`).
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from impactctl import scene
from impactctl.errors import SimulationError
from impactctl.sim.sim_urdf import rigid_urdf_text, urdf_file
from impactctl.spatial import GRAVITY, pose_matrix, pose_to_matrix, quat_from_matrix, se3_to_matrix

if TYPE_CHECKING:
    from impactctl.robot.cell import Cell
    from impactctl.robot.model import Arm
    from impactctl.skills.base import WorldState
    from impactctl.taskfile import TaskFile

#: Lateral friction of the hand and finger links (the grab pads) [-].
PAD_FRICTION = 1.5
#: The tool links of an arm (hand and fingers): their contacts with an object are a pad's, its force sensor's.
PAD_LINK_NAMES = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
#: Load the arms with the links on fixed joints merged into their movable parents (the Panda's link 8, hand
#: and the locked fingers into link 7): fewer links in every articulated-body pass (docs/simulation.md §1).
MERGE_FIXED_LINKS = True
#: Maximum force of a suction (fixed) constraint [N].
ATTACH_FORCE = 2000.0
#: With at most this many idle objects (neither in play nor frozen), contact points are read with one query
#: for the whole world (the idle objects' resting contacts included) instead of one per arm and object in play.
IDLE_READ_ALL = 4
#: The static boxes (fixtures, ground) as Bullet rigid bodies (``useMaximalCoordinates``) instead of linkless
#: fixed-base multibodies, which Bullet carries through every step's articulated-body passes, transform updates and
#: islands; the same boxes, friction and restitution, the contacts solved to the bit (docs/simulation.md §1).
STATIC_RIGID = True
#: Constraint-solver iterations per step (stable stacking and resting contacts at 1 ms).
SOLVER_ITERATIONS = 100
#: Residual at which the contact solver stops iterating (PyBullet's default 1e-7 runs all iterations while
#: pads press a parcel: ~1.8x slower there for the same grasp slip, 0.1 mm in tasks/grab.yaml).
SOLVER_RESIDUAL = 1e-5


#: A (bodies, links) of contact points :meth:`SimWorld._read_tools` has not classified yet.
_UNSEEN: Any = object()


def check_finite(what: str, value: Any) -> np.ndarray:
    """``value`` as a float array, all finite; raises SimulationError otherwise (PyBullet passes NaN on)."""
    arr = np.asarray(value, dtype=float)
    if not np.isfinite(arr).all():
        raise SimulationError(f"{what} = {arr.tolist()} is not finite",
                              hint="a NaN/inf entered the simulation; check the plan and the task file")
    return arr


@dataclass
class ArmHandle:
    """One arm in PyBullet.

    Attributes:
        name: Arm name in the cell.
        body: PyBullet body id.
        joints: PyBullet joint indices of the 7 arm joints, in Pinocchio order.
        last_link: PyBullet link index of the last arm link (parent of suction constraints).
        pad_links: Link indices of the hand and fingers (the tool surfaces).
    """

    name: str
    body: int
    joints: list[int]
    last_link: int
    pad_links: tuple[int, ...]


class SimWorld:
    """A built PyBullet world. Create it with :func:`build_world`; call :meth:`close` when done."""

    def __init__(self, p: Any, client: int, dt: float) -> None:
        self.p = p
        self.client = client
        self._torque = p.TORQUE_CONTROL
        self.dt = dt
        self.arms: dict[str, ArmHandle] = {}
        self.objects: dict[str, int] = {}
        self.fixtures: dict[str, list[int]] = {}
        self.ground = -1
        self.ground_z = 0.0
        self._constraints: dict[str, list[tuple[str, int]]] = {}  # object -> [(arm, constraint id)]
        self._no_collide: list[tuple[str, str]] = []  # (arm, object) pairs with collisions disabled
        self._points: tuple | None = None  # the last step's contact points, read once per step
        self._pad_forces: dict[tuple[str, str], float] = {}  # the last step's pad forces (with _tool_counts)
        self._tool_counts: dict[tuple[str, str], int] | None = None  # and its tool contacts (tool_contacts)
        self.frozen: set[str] = set()  # objects made static (freeze)
        self.in_play: set[str] = set()  # objects whose contacts and speed are read every step (put_in_play)
        self._names: dict[int, str] = {}  # object body id -> name
        self._pads: dict[int, tuple[str, frozenset[int]]] | None = None  # arm body -> (arm, pad links)
        # (body A, body B, link A, link B) of contact points -> their (arm, object) pad pair or None (_read_tools)
        self._tool_keys: dict[tuple, tuple[str, str] | None] = {}
        # the last step's base poses and velocities as PyBullet returned them (immutable tuples), read once
        # per body and step: the monitors, the squeeze loop and the guard ask for the same objects
        self._poses: dict[int, tuple] = {}
        self._velocities: dict[int, tuple] = {}

    def _forget(self) -> None:
        """Drop what was read of the last step (after a step or a change of the world's state)."""
        self._points, self._tool_counts = None, None
        if self._pad_forces:
            self._pad_forces = {}
        if self._poses:
            self._poses = {}
        if self._velocities:
            self._velocities = {}

    def _pose_of(self, body: int) -> tuple:
        """((x, y, z), (x, y, z, w)) of a body's base as PyBullet returns it, once per step."""
        pose = self._poses.get(body)
        if pose is None:
            pose = self._poses[body] = self.p.getBasePositionAndOrientation(body, self.client)  # (positional)
        return pose

    def _velocity_of(self, body: int) -> tuple:
        """((vx, vy, vz), (wx, wy, wz)) of a body's base as PyBullet returns it, once per step."""
        vel = self._velocities.get(body)
        if vel is None:
            vel = self._velocities[body] = self.p.getBaseVelocity(body, self.client)
        return vel

    # ------------------------------------------------------------------ arms
    def read_arm(self, arm: str) -> tuple[np.ndarray, np.ndarray]:
        """Measured joint position [rad] and velocity [rad/s] of ``arm``."""
        h = self.arms[arm]
        states = self.p.getJointStates(h.body, h.joints, physicsClientId=self.client)
        q = np.fromiter((s[0] for s in states), float, len(states))
        qd = np.fromiter((s[1] for s in states), float, len(states))
        return q, qd

    def read_state_into(self, arms: list[str], state: np.ndarray) -> bool:
        """Write the measured [q; q̇] of ``arms`` (each stacked in this order) into ``state`` (2 n entries; the
        runner's tick buffer): the runner's hot path, one PyBullet call per arm and one conversion of the
        2 n floats. Returns whether their sum is finite: True means every value is (a False may still be an
        overflow of finite values)."""
        get, c, handles = self.p.getJointStates, self.client, self.arms
        states: tuple = ()
        for arm in arms:
            h = handles[arm]
            states += get(h.body, h.joints, c)  # (positional, module doc)
        # (each state: position, velocity, reactions, torque)
        values = [s[0] for s in states] + [s[1] for s in states]
        state[:] = values
        return math.isfinite(sum(values))

    def set_arm_state(self, arm: str, q: Any, qd: Any = None) -> None:
        """Reset ``arm`` to (q, qd) (no dynamics; start of a run)."""
        h = self.arms[arm]
        q = check_finite(f"{arm} q", q)
        qd = np.zeros_like(q) if qd is None else check_finite(f"{arm} qd", qd)
        for j, qi, vi in zip(h.joints, q, qd, strict=True):
            self.p.resetJointState(h.body, j, float(qi), float(vi), physicsClientId=self.client)

    def apply_torques(self, arm: str, tau: Any) -> None:
        """Command joint torques [N m] for the next step."""
        forces = np.asarray(tau, dtype=float).tolist()
        if not math.isfinite(sum(forces)):
            raise SimulationError(f"{arm}: torque {forces} is not finite")
        h = self.arms[arm]
        self.p.setJointMotorControlArray(h.body, h.joints, self.p.TORQUE_CONTROL, forces=forces,
                                         physicsClientId=self.client)

    def apply_all_torques(self, arms: list[str], tau: np.ndarray) -> None:
        """Command the stacked joint torques ``tau`` [N m] of ``arms`` (7 per arm, in this order)."""
        forces = tau.tolist()
        if not math.isfinite(sum(forces)):
            raise SimulationError(f"torque {forces} is not finite")
        command, torque, c, handles, k = self.p.setJointMotorControlArray, self._torque, self.client, self.arms, 0
        for arm in arms:
            h = handles[arm]
            m = k + len(h.joints)
            f = forces[k:m]
            # (all positional, module doc: torque control reads only the forces; the target and gain lists it is
            # also handed are checked for their length and ignored)
            command(h.body, h.joints, torque, f, f, f, f, f, c)
            k = m

    def link_frame(self, arm: str, link: int) -> np.ndarray:
        """World pose (4x4) of a link's URDF frame."""
        s = self.p.getLinkState(self.arms[arm].body, link, computeForwardKinematics=True,
                                physicsClientId=self.client)
        return pose_matrix(s[4], s[5])

    # ------------------------------------------------------------------ objects
    def object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World position [m] and (x, y, z, w) quaternion of an object's CoM frame."""
        pos, quat = self._pose_of(self.objects[name])
        return np.array(pos), np.array(quat)

    def object_rotation(self, name: str) -> np.ndarray:
        """World rotation matrix of an object's CoM frame (PyBullet's own conversion of its quaternion)."""
        quat = self._pose_of(self.objects[name])[1]
        return np.array(self.p.getMatrixFromQuaternion(quat)).reshape(3, 3)

    def object_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World linear [m/s] and angular [rad/s] velocity of an object."""
        v, w = self._velocity_of(self.objects[name])
        return np.array(v), np.array(w)

    def set_object_pose(self, name: str, T: Any, v: Any = (0.0, 0.0, 0.0), w: Any = (0.0, 0.0, 0.0)) -> None:
        T = check_finite(f"{name} pose", T)
        body = self.objects[name]
        self.p.resetBasePositionAndOrientation(body, T[:3, 3].tolist(), quat_from_matrix(T[:3, :3]).tolist(),
                                               physicsClientId=self.client)
        self.p.resetBaseVelocity(body, check_finite("v", v).tolist(), check_finite("w", w).tolist(),
                                 physicsClientId=self.client)
        self._forget()

    def freeze(self, name: str) -> None:
        """Make object ``name`` static where it is (mass 0, at rest): it still collides, but nothing moves it
        any more and its contacts with other static bodies are not solved (:mod:`impactctl.sim.settling`)."""
        if self._constraints.get(name):
            raise SimulationError(f"cannot freeze {name}: it is held by {', '.join(self.attached(name))}")
        body = self.objects[name]
        self.p.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=self.client)
        self.p.changeDynamics(body, -1, mass=0.0, physicsClientId=self.client)
        self.frozen.add(name)
        self.in_play.discard(name)
        self._forget()

    def attach(self, arm: str, obj: str, world_T_object: Any) -> None:
        """Suction: a fixed constraint between ``arm``'s last link and ``obj`` at the given object pose.

        The constraint's relative pose is computed from the last link's current frame and ``world_T_object``
        (the planned pose); collisions between the arm's tool links and the object are disabled while held.
        """
        p, c = self.p, self.client
        h = self.arms[arm]
        T = check_finite(f"{obj} attach pose", world_T_object)
        s = p.getLinkState(h.body, h.last_link, computeForwardKinematics=True, physicsClientId=c)
        com_T_world = np.linalg.inv(pose_matrix(s[0], s[1]))  # constraint frames are CoM frames
        rel = com_T_world @ T
        cid = p.createConstraint(h.body, h.last_link, self.objects[obj], -1, p.JOINT_FIXED, [0, 0, 0],
                                 rel[:3, 3].tolist(), [0, 0, 0], quat_from_matrix(rel[:3, :3]).tolist(),
                                 [0, 0, 0, 1], physicsClientId=c)
        p.changeConstraint(cid, maxForce=ATTACH_FORCE, physicsClientId=c)
        self._constraints.setdefault(obj, []).append((arm, cid))
        self.put_in_play(obj)
        self.set_tool_collision(arm, obj, False)

    def release(self, obj: str) -> list[str]:
        """Remove every suction constraint on ``obj``; returns the arms that held it."""
        arms = []
        for arm, cid in self._constraints.pop(obj, []):
            self.p.removeConstraint(cid, physicsClientId=self.client)
            arms.append(arm)
        return arms

    def attached(self, obj: str) -> tuple[str, ...]:
        return tuple(a for a, _ in self._constraints.get(obj, []))

    def tool_objects(self) -> set[str]:
        """Objects held by a suction constraint or whose collisions with a tool are switched off."""
        return {obj for obj, held in self._constraints.items() if held} | {obj for _, obj in self._no_collide}

    def set_tool_collision(self, arm: str, obj: str, enable: bool) -> None:
        """Enable/disable collisions between the arm's last link, hand and fingers and an object."""
        h = self.arms[arm]
        for link in (h.last_link, *h.pad_links):
            self.p.setCollisionFilterPair(h.body, self.objects[obj], link, -1, int(enable),
                                          physicsClientId=self.client)
        self._forget()
        if enable and (arm, obj) in self._no_collide:
            self._no_collide.remove((arm, obj))
        elif not enable and (arm, obj) not in self._no_collide:
            self._no_collide.append((arm, obj))

    def restore_collisions(self, clearance: float = 0.005, keep: Collection[tuple[str, str]] = ()) -> None:
        """Re-enable tool–object collisions of released objects once they are ``clearance`` [m] apart
        (except the (arm, object) pairs in ``keep``, e.g. a suction grasp about to be made)."""
        for arm, obj in list(self._no_collide):
            if (obj in self._constraints and arm in self.attached(obj)) or (arm, obj) in keep:
                continue
            h = self.arms[arm]
            pts = self.p.getClosestPoints(h.body, self.objects[obj], clearance, physicsClientId=self.client)
            if not pts:
                self.set_tool_collision(arm, obj, True)

    def put_in_play(self, name: str) -> None:
        """Read ``name``'s contacts and speed every step from now on (until it is frozen)."""
        if name not in self.frozen:
            self.in_play.add(name)

    def wake_moving(self, speed: float) -> None:
        """Put in play every idle object (neither in play nor frozen) moving faster than ``speed`` [m/s]."""
        for name, body in self.objects.items():
            if name not in self.in_play and name not in self.frozen:
                v = self._velocity_of(body)[0]
                if v[0] * v[0] + v[1] * v[1] + v[2] * v[2] > speed * speed:
                    self.in_play.add(name)

    def contact_points(self) -> tuple:
        """The last step's contact points that involve an arm or an object in play, each pair once (PyBullet's
        ``getContactPoints(bodyA=...)`` per such body), fetched once per step.

        Resting objects nobody has touched yet (idle: a row of parcels on a table waiting for their pick) are
        not read when there are more than ``IDLE_READ_ALL`` of them: their contacts with the table would
        cost a few µs per parcel and step (with fewer, one query for the whole world is cheaper, and their
        resting contacts are included). An idle object found touching an arm or an object in play is put
        in play (read every step from the next one on).
        """
        if self._points is None:
            p, c = self.p, self.client
            idle = len(self.objects) - len(self.in_play) - len(self.frozen)
            pts: tuple | list
            if idle <= IDLE_READ_ALL:  # one query for all is cheaper than one per body (~4 µs each)
                pts = p.getContactPoints(-1, -1, -2, -2, c)  # (bodyA, bodyB, links: any; positional; a tuple)
            else:
                done: set[int] = set()
                pts = []
                bodies = [h.body for h in self.arms.values()] + [self.objects[n] for n in sorted(self.in_play)]
                for body in bodies:
                    pts.extend(pt for pt in p.getContactPoints(body, -1, -2, -2, c) if pt[2] not in done)
                    done.add(body)
            if idle:
                waiting = {self.objects[n] for n in self.objects if n not in self.in_play and n not in self.frozen}
                playing = {h.body for h in self.arms.values()} | {self.objects[n] for n in self.in_play}
                for pt in pts:
                    a, b = pt[1], pt[2]
                    if a in waiting and b in playing:
                        self.put_in_play(self._names[a])
                    elif b in waiting and a in playing:
                        self.put_in_play(self._names[b])
            self._points = pts if type(pts) is tuple else tuple(pts)
        return self._points

    def tool_contacts(self, arm: str, obj: str) -> int:
        """Number of contact points between the arm's hand/finger links and the object (last step); all
        (arm, object) pairs are counted in one pass over :meth:`contact_points`, once per step."""
        if self._tool_counts is None:
            self._read_tools()
        assert self._tool_counts is not None
        return self._tool_counts.get((arm, obj), 0)

    def _read_tools(self) -> None:
        """One pass over the step's :meth:`contact_points`: each (arm, object) pair's number of contact points
        between the arm's hand/finger links and the object, and their normal forces summed in order.

        PyBullet lists a manifold's points one after the other (same bodies, same links): the pair a point
        belongs to is looked up once per run of points with the same (body A, body B, link A, link B)
        (:meth:`_tool_key`, cached for the world's life), and the run's forces are added one by one onto the
        pair's sum — the additions of a point-by-point pass, in the same order."""
        keys = self._tool_keys
        counts: dict[tuple[str, str], int] = {}
        forces: dict[tuple[str, str], float] = {}
        ident: tuple | None = None
        key: tuple[str, str] | None = None
        n, total = 0, 0.0
        for pt in self.contact_points():
            here = pt[1:5]  # (body A, body B, link A, link B)
            if here != ident:
                if key is not None:
                    counts[key], forces[key] = n, total
                ident = here
                key = keys.get(here, _UNSEEN)
                if key is _UNSEEN:
                    key = keys[here] = self._tool_key(here)
                if key is not None:
                    n, total = counts.get(key, 0), forces.get(key, 0)
            if key is not None:
                n += 1
                total = total + pt[9]
        if key is not None:
            counts[key], forces[key] = n, total
        self._tool_counts, self._pad_forces = counts, forces

    def _tool_key(self, ident: tuple) -> tuple[str, str] | None:
        """The (arm, object) pair of contact points between bodies and links ``ident`` = (body A, body B,
        link A, link B) when one side is a pad link of an arm and the other an object (arm as A first), else
        None."""
        pads = self._pads
        if pads is None:  # the arms are fixed once the world is built
            pads = self._pads = {h.body: (name, frozenset(h.pad_links)) for name, h in self.arms.items()}
        names = self._names
        body_a, body_b, link_a, link_b = ident
        a = pads.get(body_a)  # an arm's body as A or as B of the point
        if a is not None and link_a in a[1] and body_b in names:
            return a[0], names[body_b]
        b = pads.get(body_b)
        if b is not None and link_b in b[1] and body_a in names:
            return b[0], names[body_a]
        return None

    def fastest_object(self) -> tuple[float, str]:
        """(speed [m/s], name) of the fastest object in play; (0, "") without one."""
        best, name = 0.0, ""
        for obj in sorted(self.in_play):
            v = self._velocity_of(self.objects[obj])[0]
            speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            if speed > best:
                best, name = speed, obj
        return best, name

    def total_contact_force(self) -> float:
        """Normal force [N] summed over the contact points of the last step (:meth:`contact_points`): an upper
        bound of any pair's."""
        return math.fsum(pt[9] for pt in self.contact_points())

    def tool_normal_force(self, arm: str, obj: str) -> float:
        """Normal force [N] between the arm's hand/finger links and the object, summed over the contact
        points of the last step (what a pad's force sensor reads); read for all pads in the pass that counts
        :meth:`tool_contacts` (the squeeze loop and the grab monitor both read it)."""
        if self._tool_counts is None:
            self._read_tools()
        return float(self._pad_forces.get((arm, obj), 0.0))

    def largest_contact_force(self) -> tuple[float, str, str]:
        """(normal force [N] summed over the contact points of the pair of bodies that press hardest on
        each other in the last step, name of one body, name of the other); (0, "", "") without contacts."""
        totals: dict[tuple[int, int], float] = {}
        for pt in self.contact_points():
            key = (min(pt[1], pt[2]), max(pt[1], pt[2]))
            totals[key] = totals.get(key, 0.0) + float(pt[9])
        if not totals:
            return 0.0, "", ""
        (a, b), force = max(totals.items(), key=lambda kv: kv[1])
        names = {self.ground: "the ground", **{h.body: n for n, h in self.arms.items()},
                 **{body: n for n, body in self.objects.items()},
                 **{body: n for n, bodies in self.fixtures.items() for body in bodies}}
        return force, names.get(a, f"body {a}"), names.get(b, f"body {b}")

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        self.p.stepSimulation(self.client)
        self._forget()

    def close(self) -> None:
        if self.client >= 0:
            try:
                self.p.disconnect(physicsClientId=self.client)
            finally:
                self.client = -1

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------- build
def static_box(p: Any, c: int, half: Any, T: Any, color: Collection[float] | None = None, *,
               quaternion: Any = None) -> int:
    """A static box (mass 0, friction and restitution 1) of half extents ``half`` [m] at pose ``T`` (4x4) in
    client ``c``, as the world builds its fixtures and ground (:data:`STATIC_RIGID`) and the rest check's probe
    its containers (:mod:`impactctl.skills.toss_probe`). ``color`` (RGBA) gives it a visual shape (None: none);
    ``quaternion`` (x, y, z, w) is its orientation when the caller has its own (default: ``T``'s rotation,
    :func:`~impactctl.spatial.quat_from_matrix`)."""
    half = check_finite("fixture half extents", half)
    T = check_finite("fixture pose", T)
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
    vis = (-1 if color is None
           else p.createVisualShape(p.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=list(color), physicsClientId=c))
    quat = quat_from_matrix(T[:3, :3]) if quaternion is None else check_finite("fixture orientation", quaternion)
    body = p.createMultiBody(0.0, col, vis, T[:3, 3].tolist(), quat.tolist(), useMaximalCoordinates=STATIC_RIGID,
                             physicsClientId=c)
    # Bullet multiplies the two bodies' coefficients: 1.0 here makes object-fixture contacts use the
    # object's friction and restitution (the "parcel-table" values the skills plan with).
    p.changeDynamics(body, -1, lateralFriction=1.0, restitution=1.0, physicsClientId=c)
    return int(body)


def _add_arm(p: Any, c: int, arm: Arm, visuals: bool = False) -> ArmHandle:
    """Load ``arm``'s URDF with its locked joints rigid and the links on fixed joints merged into their movable
    parents (:mod:`impactctl.sim.sim_urdf`), at the cell's base pose."""
    from impactctl.robot.description import erd_share_dir
    from impactctl.sim.pybullet_ import quiet

    base = arm.base
    flags = p.URDF_USE_INERTIA_FROM_FILE
    if not visuals:  # headless: the visual meshes are never drawn, and parsing them takes ~0.5 s per arm
        flags |= p.URDF_IGNORE_VISUAL_SHAPES
    text, owner = _arm_urdf(arm, erd_share_dir())
    with urdf_file(text, Path(arm.urdf_path).name) as urdf, quiet():
        body = p.loadURDF(str(urdf), check_finite("base position", base.translation).tolist(),
                          quat_from_matrix(base.rotation).tolist(), useFixedBase=True,
                          flags=flags, physicsClientId=c)
    if body < 0:
        raise SimulationError(f"arm {arm.name}: PyBullet cannot load {arm.urdf_path}")
    by_name: dict[str, int] = {}
    link_by_name: dict[str, int] = {}
    for j in range(p.getNumJoints(body, physicsClientId=c)):
        info = p.getJointInfo(body, j, physicsClientId=c)
        by_name[info[1].decode()] = j
        link_by_name[info[12].decode()] = j
    try:
        joints = [by_name[n] for n in arm.joint_names]
    except KeyError as exc:
        raise SimulationError(f"arm {arm.name}: PyBullet's model of {arm.urdf_path} has no joint {exc}") from exc
    pads = tuple(sorted({link_by_name[owner[n]] for n in PAD_LINK_NAMES if owner.get(n) in link_by_name}))
    p.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
    for j in range(p.getNumJoints(body, physicsClientId=c)):
        p.changeDynamics(body, j, jointDamping=0.0, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
    for link in pads:
        p.changeDynamics(body, link, lateralFriction=PAD_FRICTION, physicsClientId=c)
    links = (-1, *range(p.getNumJoints(body, physicsClientId=c)))
    # An arm's links never collide with each other (PyBullet's default for a body's own links: the dispatcher
    # refuses each such pair every step). Refused in the broad phase as well, the pairs of overlapping neighbours
    # never enter the pair cache that is sorted, walked and cleaned every step (docs/simulation.md §1).
    for i, a in enumerate(links):
        for b in links[i + 1:]:
            p.setCollisionFilterPair(body, body, a, b, 0, physicsClientId=c)
    # Disable the default velocity motors (they act as joint friction), then the joints are torque driven.
    p.setJointMotorControlArray(body, joints, p.VELOCITY_CONTROL, forces=[0.0] * len(joints), physicsClientId=c)
    return ArmHandle(arm.name, body, joints, joints[-1], pads)


#: The arm URDF texts :func:`_arm_urdf` made in this process, by what they are made of (a few arms at most).
_URDF_TEXTS: dict[tuple[object, ...], tuple[str, dict[str, str]]] = {}


def _arm_urdf(arm: Arm, package_dir: Path) -> tuple[str, dict[str, str]]:
    """The URDF text PyBullet loads for ``arm`` (:func:`~impactctl.sim.sim_urdf.rigid_urdf_text`) and which
    link each URDF link went into; made once per process for the same URDF file (path, size, modification
    time) and locked joints: the same text, without the XML rewriting at every world build."""
    def make() -> tuple[str, dict[str, str]]:
        return rigid_urdf_text(arm.urdf_path, dict(arm.description.locked_joints), package_dir,
                               merge=MERGE_FIXED_LINKS, keep=PAD_LINK_NAMES)

    try:
        path = Path(arm.urdf_path).resolve()
        stat = path.stat()
    except OSError:  # rigid_urdf_text says what is wrong with the file (SimulationError)
        return make()
    key = (str(path), stat.st_mtime_ns, stat.st_size, str(package_dir), MERGE_FIXED_LINKS, PAD_LINK_NAMES,
           tuple(sorted(arm.description.locked_joints.items())))
    made = _URDF_TEXTS.get(key)
    if made is None:
        made = make()
        if len(_URDF_TEXTS) >= 8:
            _URDF_TEXTS.clear()
        _URDF_TEXTS[key] = made
    return made[0], dict(made[1])


def ground_height(task: TaskFile) -> float:
    """Height of the ground plane [m]: z = 0 (where the bases stand), or lower, at the bottom of the lowest
    fixture (a container standing on a floor below the robot's table); :func:`impactctl.scene.ground_height`."""
    return scene.ground_height(task.fixtures)


def build_world(task: TaskFile, cell: Cell, initial: WorldState | None = None, *, gui: bool = False,
                dt: float = 1e-3) -> SimWorld:
    """Build the PyBullet world of ``task`` on ``cell``.

    Args:
        task: The validated :class:`impactctl.taskfile.TaskFile`.
        cell: The loaded :class:`impactctl.robot.Cell` (arm URDFs, base poses, locked fingers).
        initial: The :class:`~impactctl.skills.base.WorldState` at t = 0 (arm states, object poses incl.
            held objects); default: arms at home, objects at their task-file poses.
        gui: Open the PyBullet GUI instead of DIRECT.
        dt: Physics step [s].

    Objects held at the start (``held_by``) are attached (suction constraint) at their initial pose.
    """
    from impactctl.sim.pybullet_ import load

    p = load()
    c = p.connect(p.GUI if gui else p.DIRECT)
    if c < 0:
        raise SimulationError("cannot connect to PyBullet" + (" (GUI needs a display)" if gui else ""))
    world = SimWorld(p, c, dt)
    try:
        if not gui:
            _drop_renderer(p, c)
        _populate(world, task, cell, initial, visuals=gui)
    except Exception:
        world.close()
        raise
    return world


#: The software renderer PyBullet loads into every client (``getCameraImage``): 4.4 MB of a DIRECT client's
#: 29 MB at ``connect`` (glibc ``mallinfo2``, PyBullet 3.2.7); a headless simulation never renders.
RENDERER_PLUGIN = "tinyRendererPlugin"


def _drop_renderer(p: Any, c: int) -> None:
    """Unload the software renderer from a headless client (:data:`RENDERER_PLUGIN`), whose image buffers a
    world never uses. ``loadPlugin`` of a plugin already loaded returns its id."""
    plugin = p.loadPlugin(RENDERER_PLUGIN, physicsClientId=c)
    if plugin >= 0:
        p.unloadPlugin(plugin, physicsClientId=c)


def reset_physics(p: Any, c: int, dt: float, *, empty: bool = False) -> None:
    """Empty client ``c`` and set it up as every simulated world is: gravity, the fixed step ``dt`` [s] and the
    solver (:data:`SOLVER_ITERATIONS`, :data:`SOLVER_RESIDUAL`, deterministic pair order), no file cache (module
    doc: memory). The rest check's touchdown probe (:mod:`impactctl.skills.toss_rest`) uses it too. ``empty``:
    the client was just connected and holds nothing (its ``resetSimulation`` would rebuild the same empty world:
    0.3 % of a box_grab_toss.yaml run)."""
    if not empty:
        p.resetSimulation(physicsClientId=c)
    p.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=c)
    p.setPhysicsEngineParameter(fixedTimeStep=dt, numSubSteps=0, numSolverIterations=SOLVER_ITERATIONS,
                                solverResidualThreshold=SOLVER_RESIDUAL, deterministicOverlappingPairs=1,
                                enableFileCaching=0, physicsClientId=c)


def _populate(world: SimWorld, task: TaskFile, cell: Cell, initial: WorldState | None,
              visuals: bool = False) -> None:
    p, c = world.p, world.client
    reset_physics(p, c, world.dt, empty=True)  # (a client of its own, just connected: build_world)
    world.ground_z = ground_height(task)
    # the ground is the planner's ground box (top face at ground_z), not an infinite plane: a plane's AABB
    # overlaps every link of every arm, so each step ran a narrow-phase test of every link mesh against it
    gbox = scene.ground_box(world.ground_z)
    world.ground = static_box(p, c, gbox.half_extents, gbox.pose, [0.9, 0.9, 0.9, 1.0])

    colours = {"container": [0.55, 0.45, 0.3, 1.0], "box": [0.7, 0.7, 0.7, 1.0]}
    for box in scene.scene_boxes(task.fixtures):  # the planner's decomposition (containers: floor + walls)
        fx = task.fixtures[box.fixture]
        world.fixtures.setdefault(box.fixture, []).append(
            static_box(p, c, box.half_extents, box.pose, colours[fx.kind]))

    for name, arm in cell.arms.items():
        h = _add_arm(p, c, arm, visuals)
        world.arms[name] = h
        state = initial.robots.get(name) if initial is not None else None
        world.set_arm_state(name, arm.home if state is None else state.q, None if state is None else state.qd)
        statics = [world.ground] + [b for bodies in world.fixtures.values() for b in bodies]
        for link in (-1, 0):  # the base links stand on (or in) the ground/table: filter those pairs
            for s in statics:
                p.setCollisionFilterPair(h.body, s, link, -1, 0, physicsClientId=c)

    for name, obj in task.objects.items():
        half = check_finite(f"{name} size", obj.size) / 2
        inertia = check_finite(f"{name} inertia", obj.principal_inertia())
        mass = float(check_finite(f"{name} mass", obj.mass))
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=[0.8, 0.6, 0.3, 1.0],
                                  physicsClientId=c)
        body = p.createMultiBody(mass, col, vis, [0.0, 0.0, 1.0], [0, 0, 0, 1], physicsClientId=c)
        p.changeDynamics(body, -1, localInertiaDiagonal=inertia.tolist(),
                         lateralFriction=float(check_finite("friction", obj.friction)),
                         restitution=float(check_finite("restitution", obj.restitution)),
                         linearDamping=0.0, angularDamping=0.0,
                         # a parcel at rest sleeps (its contacts are not solved every tick) until something
                         # touches it: the cost of a tick stays flat in the number of resting parcels
                         activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING, physicsClientId=c)
        world.objects[name] = body
        world._names[body] = name
        ostate = initial.objects.get(name) if initial is not None else None
        if ostate is not None:
            T = ostate.pose.as_matrix()
        elif obj.pose is not None:
            T = pose_to_matrix(obj.pose)
        else:
            holder = cell.arms[str(obj.held_by)]
            T = se3_to_matrix(holder.fk(holder.home))  # held at the tool frame origin when no grasp is known
        world.set_object_pose(name, T)
        held = tuple(ostate.held_by) if ostate is not None else ((obj.held_by,) if obj.held_by else ())
        for arm_name in held:
            world.attach(arm_name, name, T)
