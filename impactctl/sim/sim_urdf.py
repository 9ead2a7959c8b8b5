"""The arm URDF the simulation loads: the cell's URDF with its locked joints rigid, as the planner models them.

The planner and the tracker know an arm through Pinocchio's *reduced* model: the cell's ``locked_joints`` (the
Panda's two finger joints, closed at 0.0 m) are removed from it, their links rigidly attached at the locked
value. Loaded as it is, PyBullet would simulate those joints as extra degrees of freedom held by position
motors — two more joints per arm in every articulated-body pass and two more motor rows, and the finger joint
limits (the closed fingers sit on their lower limit) in every solver iteration: the at-rest step of the dual
cell cost 28 µs instead of 18 (box_grab_toss.yaml's world, PyBullet 3.2.7). Here each locked joint becomes a
``fixed`` joint whose origin carries the locked value (a prismatic joint's offset along its axis, a revolute
joint's turn about it), and a ``mimic`` tag on it is dropped: the same rigid links the planner models, so the
simulated arm is the planned one, one world (docs/simulation.md §1).

The links hanging on fixed joints are then folded into their movable parent (the Panda's link 8, hand, TCP
frame and the two locked fingers into link 7: one link with the summed inertia and all the collision shapes,
as Pinocchio's reduced model has it), 7 links per arm instead of 11 in every articulated-body pass
(12.5 µs instead of 17.6 at rest). PyBullet's own ``URDF_MERGE_FIXED_LINKS`` does not combine the inertias
right (link 7's CoM 45 mm off), so this is done here (:func:`_merge_fixed`); which link a URDF link went
into is returned by name, so the world finds the hand and finger links it gives the pad friction to.

Mesh and texture file names are made absolute (``package://`` resolved under the given package directory,
relative names against the URDF's own directory), since the rewritten file is written elsewhere.
"""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Collection, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pinocchio as pin

from impactctl.errors import SimulationError
from impactctl.spatial import matrix_to_rpy, rpy_to_matrix

__all__ = ["merged_into", "rigid_urdf_text", "urdf_file"]

_PACKAGE = "package://"


def _floats(text: str | None, n: int, default: float) -> np.ndarray:
    values = np.array([float(v) for v in text.split()] if text else [default] * n)
    if values.shape != (n,) or not np.isfinite(values).all():
        raise SimulationError(f"URDF attribute {text!r} is not {n} finite numbers")
    return values


def _origin(el: ET.Element) -> np.ndarray:
    """The 4x4 transform of an element's ``<origin>`` (identity without one)."""
    origin = el.find("origin")
    T = np.eye(4)
    if origin is not None:
        T[:3, :3] = rpy_to_matrix(_floats(origin.get("rpy"), 3, 0.0))
        T[:3, 3] = _floats(origin.get("xyz"), 3, 0.0)
    return T


def _set_origin(el: ET.Element, T: np.ndarray) -> None:
    origin = el.find("origin")
    if origin is None:
        origin = ET.Element("origin")
        el.insert(0, origin)
    origin.set("xyz", " ".join(repr(float(v)) for v in T[:3, 3]))
    origin.set("rpy", " ".join(repr(float(v)) for v in matrix_to_rpy(T[:3, :3])))


def _lock(joint: ET.Element, value: float) -> None:
    """Turn a movable ``joint`` into a fixed one at ``value`` (the joint's motion folded into its origin)."""
    axis_el = joint.find("axis")
    axis = _floats(axis_el.get("xyz"), 3, 0.0) if axis_el is not None else np.array([1.0, 0.0, 0.0])
    norm = float(np.linalg.norm(axis))
    if norm == 0.0:
        raise SimulationError(f"URDF joint {joint.get('name')!r} has a zero axis")
    motion = np.eye(4)
    if joint.get("type") == "prismatic":  # child = origin · translate(axis · value)
        motion[:3, 3] = value * axis / norm
    else:  # revolute / continuous: child = origin · rot(axis, value)
        motion[:3, :3] = pin.exp3(value * axis / norm)
    _set_origin(joint, _origin(joint) @ motion)
    joint.set("type", "fixed")
    for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
        for el in joint.findall(tag):
            joint.remove(el)


def _inertial(link: ET.Element) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass [kg], CoM [m], inertia tensor about the CoM [kg m²]) of a link, in the link frame."""
    el = link.find("inertial")
    if el is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    mass_el = el.find("mass")
    mass = float(mass_el.get("value", "0")) if mass_el is not None else 0.0
    tensor = np.zeros((3, 3))
    inertia = el.find("inertia")
    if inertia is not None:
        xx, xy, xz, yy, yz, zz = (float(inertia.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
        tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    T = _origin(el)
    return mass, T[:3, 3], T[:3, :3] @ tensor @ T[:3, :3].T


def _combine(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[float, np.ndarray, np.ndarray]:
    """One rigid body of several (mass, CoM, inertia about the CoM), all in one frame (parallel-axis theorem)."""
    mass = sum(m for m, _, _ in parts)
    if mass <= 0.0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    com = sum((m * c for m, c, _ in parts), np.zeros(3)) / mass
    inertia = np.zeros((3, 3))
    for m, c, tensor in parts:
        d = c - com
        inertia += tensor + m * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return mass, com, inertia


def _write_inertial(link: ET.Element, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
    for el in link.findall("inertial"):
        link.remove(el)
    el = ET.SubElement(link, "inertial")
    ET.SubElement(el, "origin", xyz=" ".join(repr(float(v)) for v in com), rpy="0 0 0")
    ET.SubElement(el, "mass", value=repr(float(mass)))
    names = (("ixx", 0, 0), ("ixy", 0, 1), ("ixz", 0, 2), ("iyy", 1, 1), ("iyz", 1, 2), ("izz", 2, 2))
    ET.SubElement(el, "inertia", {k: repr(float(inertia[i, j])) for k, i, j in names})


def _merge_fixed(root: ET.Element, keep: Collection[str]) -> None:
    """Fold every link hanging on a fixed joint, but those in ``keep``, into its parent link: its inertia
    combined with the parent's
    (exactly, as Pinocchio's reduced model combines them), its collision and visual elements and its child
    joints moved into the parent's frame. PyBullet's own ``URDF_MERGE_FIXED_LINKS`` misplaces the combined
    CoM and inertia (the Panda's link 7: CoM 45 mm off, inertia axes swapped), so it is done here."""
    links = {str(el.get("name")): el for el in root.findall("link")}
    while True:
        fixed = next((j for j in root.findall("joint") if j.get("type") == "fixed"
                      and _child(j) not in keep), None)
        if fixed is None:
            return
        parent_el, child_el = fixed.find("parent"), fixed.find("child")
        if parent_el is None or child_el is None:
            raise SimulationError(f"URDF joint {fixed.get('name')!r} has no parent or child link")
        parent, child = links[str(parent_el.get("link"))], links.pop(str(child_el.get("link")))
        T = _origin(fixed)
        m_c, c_c, i_c = _inertial(child)
        if m_c > 0.0:
            R = T[:3, :3]
            _write_inertial(parent, *_combine([_inertial(parent), (m_c, R @ c_c + T[:3, 3], R @ i_c @ R.T)]))
        for el in child.findall("collision") + child.findall("visual"):
            _set_origin(el, T @ _origin(el))
            parent.append(el)
        for j in root.findall("joint"):
            p = j.find("parent")
            if p is not None and p.get("link") == child.get("name"):
                p.set("link", str(parent.get("name")))
                _set_origin(j, T @ _origin(j))
        root.remove(fixed)
        root.remove(child)


def _absolute(name: str, urdf_dir: Path, package_dir: Path) -> str:
    if name.startswith(_PACKAGE):
        return str(package_dir / name[len(_PACKAGE):])
    path = Path(name)
    return str(path if path.is_absolute() else urdf_dir / path)


def rigid_urdf_text(urdf_path: str | Path, locked: Mapping[str, float], package_dir: str | Path,
                    merge: bool = True, keep: Collection[str] = ()) -> tuple[str, dict[str, str]]:
    """The URDF at ``urdf_path`` with each joint in ``locked`` (name -> value [m] or [rad]) fixed at its value,
    with ``merge`` the links on fixed joints but those in ``keep`` folded into their parents, every file name
    absolute; and which link each URDF link went into (:func:`merged_into`, every link itself without
    ``merge``). Raises SimulationError for a locked joint the URDF does not have."""
    path = Path(urdf_path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise SimulationError(f"cannot read URDF {path}: {exc}") from exc
    joints = {j.get("name", ""): j for j in root.iter("joint")}
    for name, value in locked.items():
        joint = joints.get(name)
        if joint is None or joint.get("type") not in ("prismatic", "revolute", "continuous"):
            raise SimulationError(f"URDF {path} has no movable joint {name!r} to lock",
                                  hint="the cell's locked_joints must name movable joints of its URDF")
        _lock(joint, float(value))
    for el in root.iter():
        if el.tag in ("mesh", "texture") and el.get("filename"):
            el.set("filename", _absolute(str(el.get("filename")), path.parent, Path(package_dir)))
    names = [str(el.get("name")) for el in root.iter("link")]
    owners = merged_into(root, keep) if merge else {name: name for name in names}
    if merge:
        _merge_fixed(root, keep)
    return ET.tostring(root, encoding="unicode"), owners


@contextmanager
def urdf_file(text: str, name: str) -> Iterator[Path]:
    """A temporary file ``name`` holding the URDF ``text`` (:func:`rigid_urdf_text`), removed when the block
    ends: PyBullet reads a URDF and its meshes while ``loadURDF`` runs."""
    with tempfile.TemporaryDirectory(prefix="impactctl-urdf-") as tmp:
        out = Path(tmp) / name
        out.write_text(text, encoding="utf-8")
        yield out


def _child(joint: ET.Element) -> str:
    child = joint.find("child")
    return "" if child is None else str(child.get("link"))


def merged_into(root: ET.Element, keep: Collection[str] = ()) -> dict[str, str]:
    """Link name -> the link it belongs to once the links on fixed joints are merged into their parents (a
    link on a movable joint, a link in ``keep`` or the root maps to itself); ``root``: the URDF's ``<robot>``
    element."""
    parent: dict[str, tuple[str, bool]] = {}  # child link -> (parent link, joint is fixed)
    for j in root.iter("joint"):
        p, c = j.find("parent"), j.find("child")
        if p is not None and c is not None:
            parent[str(c.get("link"))] = (str(p.get("link")), j.get("type") == "fixed" and c.get("link") not in keep)
    out: dict[str, str] = {}
    for link in root.iter("link"):
        name = owner = str(link.get("name"))
        while owner in parent and parent[owner][1]:
            owner = parent[owner][0]
        out[name] = owner
    return out
