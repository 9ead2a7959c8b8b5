"""The cell as one self-contained URDF for the log: arm-prefixed names, every mesh embedded.

:func:`build_robot_model` reads each arm's URDF (the file Pinocchio loaded) and writes one ``<robot>``
with a ``world`` link, a fixed joint ``<arm>_base_joint`` world → ``<arm>_<root link>`` at the arm's base
pose, and every link and joint renamed ``<arm>_<name>`` (``left_panda_link3``, ``left_panda_joint3``). Each
link's visual meshes become GLB ``data:`` URIs (:mod:`impactctl.recording.meshes`): COLLADA visuals
decimated by vertex clustering with their own colours (:mod:`impactctl.recording.collada`; the Panda's
10.5 MB of COLLADA become 0.2 MB of GLB per arm), STL meshes as they are. A link whose visual cannot be
embedded is drawn with its collision geometry (STL meshes, primitives). ``<collision>`` elements are
dropped, so the URDF references no file at all.

The same description gives the transform tree logged on ``/tf`` (one :class:`TfEdge` per URDF joint, plus
world → root) and the link visuals of the ``foxglove.SceneUpdate`` fallback.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from impactctl.errors import RecordingError
from impactctl.recording.collada import decimate, read_dae
from impactctl.recording.meshes import GLB_MEDIA_TYPE, TriangleMesh, data_uri, glb_parts, read_stl

if TYPE_CHECKING:
    from impactctl.robot.cell import Cell
    from impactctl.robot.model import Arm

WORLD = "world"
#: A visual mesh is decimated on a grid of cells of 1/DECIMATION of its largest extent (the Panda: 10.5 MB of
#: COLLADA, 134 k triangles -> 15 k triangles, 0.2 MB of GLB per arm).
DECIMATION = 20
RGBA = tuple[float, float, float, float]
#: Link colours: the Panda's white links, its dark base, hand and fingers.
LINK_RGBA = (0.92, 0.92, 0.92, 1.0)
DARK_RGBA = (0.25, 0.25, 0.28, 1.0)
_DARK_LINKS = ("link0", "hand", "finger")


@dataclass(frozen=True)
class TfEdge:
    """One transform of the tree: ``parent`` → ``child`` (logged names), from the arm's link poses.

    ``parent_link`` is None for the arm's root (its parent is ``world``); link names are the arm's own.
    """

    arm: str
    parent: str
    child: str
    parent_link: str | None
    child_link: str


@dataclass(frozen=True)
class LinkVisual:
    """One visual of a link: a GLB mesh or a primitive (``box`` size, ``cylinder``/``sphere`` dims) [m].

    ``origin`` is the 4x4 pose of the visual in the link frame.
    """

    frame: str
    origin: np.ndarray
    rgba: tuple[float, float, float, float]
    glb: bytes | None = None
    box: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class RobotModel:
    """The URDF text, its transform tree and link visuals (see the module docstring)."""

    urdf: str
    edges: tuple[TfEdge, ...]
    visuals: tuple[LinkVisual, ...]

    @property
    def frames(self) -> tuple[str, ...]:
        """Every link of the URDF (``world`` first)."""
        return (WORLD,) + tuple(e.child for e in self.edges)


def prefixed(arm: str, name: str) -> str:
    """The logged name of an arm's link or joint: ``<arm>_<name>``."""
    return f"{arm}_{name}"


def _rgba(link: str) -> tuple[float, float, float, float]:
    return DARK_RGBA if any(k in link for k in _DARK_LINKS) else LINK_RGBA


def _origin_matrix(elem: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if elem is None:
        return T
    xyz = [float(v) for v in elem.get("xyz", "0 0 0").split()]
    r, p, y = (float(v) for v in elem.get("rpy", "0 0 0").split())
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    T[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                 [-sp, cp * sr, cp * cr]]
    T[:3, 3] = xyz
    return T


def _resolve_mesh(filename: str, package_dirs: list[str], urdf_dir: Path) -> Path:
    if filename.startswith("package://"):
        rel = filename[len("package://"):]
        for root in package_dirs:
            path = Path(root) / rel
            if path.is_file():
                return path
        raise RecordingError(f"mesh {filename} not found under {package_dirs}")
    path = Path(filename.removeprefix("file://"))
    return path if path.is_absolute() else urdf_dir / path


@lru_cache(maxsize=64)
def mesh_glb(path: str, scale: tuple[float, float, float], rgba: RGBA) -> bytes:
    """The GLB of a mesh file, read and converted once per process: a COLLADA visual decimated by colour
    (cells of 1/:data:`DECIMATION` of its largest extent, its own colours), an STL in colour ``rgba``."""
    file = Path(path)
    data = file.read_bytes()
    k = np.asarray(scale, dtype=float)
    if file.suffix.lower() == ".dae":
        parts = read_dae(data)
        pts = np.concatenate([p.corners for p in parts]).reshape(-1, 3) * k
        cell = float((pts.max(axis=0) - pts.min(axis=0)).max()) / DECIMATION
        return glb_parts([(decimate(p.corners * k, cell), p.rgba) for p in parts])
    if file.suffix.lower() == ".stl":
        mesh = read_stl(data)
        return glb_parts([(TriangleMesh(mesh.vertices * k, mesh.faces), rgba)])
    raise RecordingError(f"mesh {file.name}: only COLLADA (.dae) and STL meshes can be embedded")


def _geometry(elem: ET.Element) -> ET.Element | None:
    geom = elem.find("geometry")
    return None if geom is None else next(iter(geom), None)


def _link_visuals(link: ET.Element, arm: Arm, urdf_dir: Path) -> list[tuple[ET.Element, ET.Element, bytes | None]]:
    """(source element, shape, GLB or None) of a link's drawing: its visuals when every visual mesh can be
    embedded, else its collision geometry (STL meshes and primitives)."""
    rgba = _rgba(link.get("name", ""))
    for tag in ("visual", "collision"):
        out = []
        try:
            for elem in link.findall(tag):
                shape = _geometry(elem)
                if shape is None:
                    continue
                glb = None
                if shape.tag == "mesh":
                    sx, sy, sz = (float(v) for v in shape.get("scale", "1 1 1").split())
                    path = _resolve_mesh(shape.get("filename", ""), arm.package_dirs, urdf_dir)
                    glb = mesh_glb(str(path), (sx, sy, sz), rgba)
                out.append((elem, shape, glb))
        except (RecordingError, OSError, ValueError):
            continue
        if out:
            return out
    return []


def _arm_elements(arm_name: str, arm: Arm) -> tuple[list[ET.Element], list[TfEdge], list[LinkVisual]]:
    """The prefixed links and joints of one arm, its tree edges and its link visuals."""
    urdf_path = Path(arm.urdf_path)
    root = ET.parse(urdf_path).getroot()
    elements: list[ET.Element] = []
    visuals: list[LinkVisual] = []
    children = {j.find("child").get("link") for j in root.iter("joint")}  # type: ignore[union-attr]
    roots = [link.get("name", "") for link in root.iter("link") if link.get("name") not in children]
    if len(roots) != 1:
        raise RecordingError(f"{urdf_path}: expected one root link, found {roots}")
    for link in root.iter("link"):
        frame = prefixed(arm_name, link.get("name", ""))
        rgba = _rgba(link.get("name", ""))
        out = ET.Element("link", name=frame)
        for src, shape, glb in _link_visuals(link, arm, urdf_path.parent):
            origin = _origin_matrix(src.find("origin"))
            vis = ET.SubElement(out, "visual")
            if src.find("origin") is not None:
                vis.append(src.find("origin"))  # type: ignore[arg-type]
            g = ET.SubElement(vis, "geometry")
            if glb is not None:  # the GLB's own materials colour it: no URDF <material>
                ET.SubElement(g, "mesh", filename=data_uri(GLB_MEDIA_TYPE, glb))
                visuals.append(LinkVisual(frame, origin, rgba, glb=glb))
                continue
            g.append(shape)
            if shape.tag == "box":
                size = tuple(float(v) for v in shape.get("size", "0 0 0").split())
                visuals.append(LinkVisual(frame, origin, rgba, box=size))  # type: ignore[arg-type]
            mat = ET.SubElement(vis, "material", name="impactctl_dark" if rgba == DARK_RGBA else "impactctl_white")
            ET.SubElement(mat, "color", rgba=" ".join(f"{c:g}" for c in rgba))
        elements.append(out)
    edges = [TfEdge(arm_name, WORLD, prefixed(arm_name, roots[0]), None, roots[0])]
    for joint in root.iter("joint"):
        parent = joint.find("parent").get("link", "")  # type: ignore[union-attr]
        child = joint.find("child").get("link", "")  # type: ignore[union-attr]
        out = ET.Element("joint", name=prefixed(arm_name, joint.get("name", "")), type=joint.get("type", "fixed"))
        for tag in ("origin", "axis", "limit"):
            if joint.find(tag) is not None:
                out.append(joint.find(tag))  # type: ignore[arg-type]
        ET.SubElement(out, "parent", link=prefixed(arm_name, parent))
        ET.SubElement(out, "child", link=prefixed(arm_name, child))
        elements.append(out)
        edges.append(TfEdge(arm_name, prefixed(arm_name, parent), prefixed(arm_name, child), parent, child))
    return elements, edges, visuals


def build_robot_model(cell: Cell) -> RobotModel:
    """The self-contained URDF of every arm of ``cell`` (an :class:`impactctl.robot.Cell`)."""
    robot = ET.Element("robot", name=str(getattr(cell, "name", "cell")))
    ET.SubElement(robot, "link", name=WORLD)
    edges: list[TfEdge] = []
    visuals: list[LinkVisual] = []
    for arm_name, arm in cell.arms.items():
        elements, arm_edges, arm_visuals = _arm_elements(arm_name, arm)
        base = ET.SubElement(robot, "joint", name=prefixed(arm_name, "base_joint"), type="fixed")
        pose = arm.description.base
        ET.SubElement(base, "origin", xyz=" ".join(repr(float(v)) for v in pose.position),
                      rpy=" ".join(repr(float(v)) for v in pose.rpy))
        ET.SubElement(base, "parent", link=WORLD)
        ET.SubElement(base, "child", link=arm_edges[0].child)
        robot.extend(elements)
        edges += arm_edges
        visuals += arm_visuals
    ET.indent(robot, space="  ")
    text = '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
    return RobotModel(text, tuple(edges), tuple(visuals))
