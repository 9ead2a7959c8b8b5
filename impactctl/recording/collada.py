"""The triangles of a COLLADA (``.dae``) visual mesh, by colour, and their decimation for the log.

:func:`read_dae` reads what URDF visual meshes use: ``<triangles>`` (and ``<polylist>`` of triangles) of
``<library_geometries>``, placed by the ``<matrix>`` / ``<translate>`` chain of ``<library_visual_scenes>``,
coloured by the diffuse colour of the bound material's effect, scaled by ``<unit meter>`` and turned z-up
when ``<up_axis>`` says ``Y_UP``. :func:`decimate` merges the vertices of one colour that share a cell of
a cubic grid (vertex clustering): a 10.5 MB Panda becomes a few hundred kilobytes, with its shape and its
white and dark parts.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from impactctl.errors import RecordingError
from impactctl.recording.meshes import TriangleMesh

RGBA = tuple[float, float, float, float]
_DEFAULT_RGBA: RGBA = (0.8, 0.8, 0.8, 1.0)


@dataclass(frozen=True)
class ColoredTriangles:
    """Triangles of one colour: ``corners`` (m, 3, 3) [m] in the mesh frame (z up)."""

    rgba: RGBA
    corners: np.ndarray


def _strip(root: ET.Element) -> None:
    for e in root.iter():
        if "}" in e.tag:
            e.tag = e.tag.split("}", 1)[1]


def _floats(text: str | None) -> np.ndarray:
    return np.array((text or "").split(), dtype=float)


def _rgba(values: np.ndarray) -> RGBA:
    """A colour from 3 or 4 numbers (opaque when there are 3), each rounded to 4 decimals; grey otherwise."""
    if values.size < 3:
        return _DEFAULT_RGBA
    r, g, b = (round(float(v), 4) for v in values[:3])
    return r, g, b, round(float(values[3]), 4) if values.size >= 4 else 1.0


def _materials(root: ET.Element) -> dict[str, RGBA]:
    """Material id -> diffuse colour of its effect (grey when textured or missing)."""
    effects: dict[str, RGBA] = {}
    for eff in root.iter("effect"):
        color = eff.find(".//diffuse/color")
        effects[eff.get("id", "")] = _rgba(_floats(color.text) if color is not None else np.array([]))
    out = {}
    for mat in root.iter("material"):
        inst = mat.find("instance_effect")
        out[mat.get("id", "")] = effects.get((inst.get("url", "") if inst is not None else "").lstrip("#"),
                                             _DEFAULT_RGBA)
    return out


def _geometry_triangles(geom: ET.Element) -> Iterator[tuple[str, np.ndarray]]:
    """(material symbol, corners (m, 3, 3)) of each triangle set of a ``<geometry>``."""
    mesh = geom.find("mesh")
    if mesh is None:
        return
    sources = {}
    for src in mesh.findall("source"):
        arr = src.find("float_array")
        acc = src.find(".//accessor")
        stride = int(acc.get("stride", "3")) if acc is not None else 3
        if arr is not None:
            sources[src.get("id", "")] = _floats(arr.text).reshape(-1, stride)[:, :3]
    vertices = {}
    for v in mesh.findall("vertices"):
        pos = next((i for i in v.findall("input") if i.get("semantic") == "POSITION"), None)
        if pos is not None:
            vertices[v.get("id", "")] = sources[pos.get("source", "").lstrip("#")]
    for tris in list(mesh.findall("triangles")) + list(mesh.findall("polylist")):
        if tris.tag == "polylist" and set(_floats(tris.findtext("vcount")).astype(int).tolist()) - {3}:
            raise RecordingError("COLLADA polylist with non-triangle polygons", hint="triangulate the mesh")
        inputs = tris.findall("input")
        stride = max(int(i.get("offset", "0")) for i in inputs) + 1
        vert = next((i for i in inputs if i.get("semantic") == "VERTEX"), None)
        if vert is None:
            continue
        positions = vertices.get(vert.get("source", "").lstrip("#"))
        if positions is None:
            positions = sources[vert.get("source", "").lstrip("#")]
        idx = _floats(tris.findtext("p")).astype(np.int64).reshape(-1, stride)[:, int(vert.get("offset", "0"))]
        yield tris.get("material", ""), positions[idx.reshape(-1, 3)]


def _node_matrix(node: ET.Element) -> np.ndarray:
    T = np.eye(4)
    for child in node:
        if child.tag == "matrix":
            T = T @ _floats(child.text).reshape(4, 4)
        elif child.tag == "translate":
            M = np.eye(4)
            M[:3, 3] = _floats(child.text)[:3]
            T = T @ M
        elif child.tag == "scale":
            T = T @ np.diag([*_floats(child.text)[:3], 1.0])
        elif child.tag == "rotate":
            x, y, z, deg = _floats(child.text)[:4]
            axis = np.array([x, y, z]) / np.linalg.norm([x, y, z])
            a = np.radians(deg)
            K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            M = np.eye(4)
            M[:3, :3] = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
            T = T @ M
    return T


def read_dae(data: bytes) -> list[ColoredTriangles]:
    """Every placed triangle of a COLLADA file, grouped by colour, in metres and z up."""
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise RecordingError(f"not a COLLADA file: {exc}") from exc
    _strip(root)
    unit = root.find("asset/unit")
    meter = float(unit.get("meter", "1")) if unit is not None else 1.0
    y_up = (root.findtext("asset/up_axis") or "Z_UP").strip().upper() == "Y_UP"
    materials = _materials(root)
    geometries = {g.get("id", ""): list(_geometry_triangles(g)) for g in root.iter("geometry")}
    by_color: dict[RGBA, list[np.ndarray]] = {}

    def visit(node: ET.Element, T: np.ndarray) -> None:
        T = T @ _node_matrix(node)
        for inst in node.findall("instance_geometry"):
            binding = {m.get("symbol", ""): m.get("target", "").lstrip("#")
                       for m in inst.iter("instance_material")}
            for symbol, corners in geometries.get(inst.get("url", "").lstrip("#"), []):
                rgba = materials.get(binding.get(symbol, symbol), _DEFAULT_RGBA)
                pts = corners.reshape(-1, 3) @ T[:3, :3].T + T[:3, 3]
                by_color.setdefault(rgba, []).append(pts.reshape(-1, 3, 3))
        for child in node.findall("node"):
            visit(child, T)

    for scene in root.iter("visual_scene"):
        for node in scene.findall("node"):
            visit(node, np.eye(4))
    out = []
    for rgba, parts in by_color.items():
        corners = np.concatenate(parts) * meter
        if y_up:  # y up -> z up: (x, y, z) -> (x, -z, y)
            corners = np.stack([corners[..., 0], -corners[..., 2], corners[..., 1]], axis=-1)
        out.append(ColoredTriangles(rgba, corners))
    if not out:
        raise RecordingError("the COLLADA file has no placed triangles")
    return out


def _flat_keys(keys: np.ndarray) -> np.ndarray:
    """Rows of non-negative integers (n, k) as one int64 each (mixed radix), for a fast 1-D ``np.unique``."""
    keys = keys - keys.min(axis=0)
    radix = keys.max(axis=0) + 1
    flat = np.zeros(len(keys), dtype=np.int64)
    for j in range(keys.shape[1]):
        flat = flat * int(radix[j]) + keys[:, j]
    return flat


def decimate(corners: np.ndarray, cell_m: float) -> TriangleMesh:
    """Vertex clustering: corners in one grid cell of edge ``cell_m`` [m] merge into their mean; triangles
    that collapse, and repeated triangles, are dropped."""
    pts = corners.reshape(-1, 3)
    _, cluster, counts = np.unique(_flat_keys(np.floor(pts / cell_m).astype(np.int64)), return_inverse=True,
                                   return_counts=True)
    cluster = cluster.reshape(-1)
    centres = np.zeros((counts.size, 3))
    np.add.at(centres, cluster, pts)
    centres /= counts[:, None]
    faces = cluster.reshape(-1, 3)
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    faces = faces[keep]
    if not len(faces):
        return TriangleMesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    _, first = np.unique(_flat_keys(np.sort(faces, axis=1)), return_index=True)
    faces = faces[np.sort(first)]
    used, faces = np.unique(faces, return_inverse=True)
    return TriangleMesh(centres[used], faces.reshape(-1, 3))
