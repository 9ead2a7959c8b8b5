"""Meshes embedded in the log: STL in, binary glTF (GLB) out, as ``data:`` URIs.

Foxglove's 3D panel turns every glTF scene by +90° about x (glTF is y-up, the 3D panel z-up, REP-103),
whatever its "mesh up axis" setting (which applies to STL and OBJ only). A GLB written here therefore holds
the vertices converted to glTF's y-up axes, p_gltf = (x, z, -y): any glTF viewer, Foxglove included, shows
the mesh z-up in its link frame. No normals are written: glTF viewers then shade the faces flat, which is
what a decimated mesh should look like.
"""

from __future__ import annotations

import base64
import json
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from impactctl.errors import RecordingError

GLB_MEDIA_TYPE = "model/gltf-binary"
_GLB_MAGIC = 0x46546C67  # "glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_FLOAT, _UINT32, _UINT16 = 5126, 5125, 5123
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


@dataclass(frozen=True)
class TriangleMesh:
    """An indexed triangle mesh in its link frame (z up).

    Attributes:
        vertices: (n, 3) positions [m].
        faces: (m, 3) vertex indices, counter-clockwise seen from outside.
    """

    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.float32).reshape(-1, 3)
        f = np.asarray(self.faces, dtype=np.int64).reshape(-1, 3)
        if not np.isfinite(v).all():
            raise RecordingError("mesh vertices are not finite")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise RecordingError(f"mesh faces index vertex {int(f.max())} of {len(v)}")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f.astype(np.uint32))


def read_stl(data: bytes) -> TriangleMesh:
    """A binary STL as an indexed mesh (identical corners merged); ASCII STL is read too."""
    if len(data) >= 84:
        (n,) = struct.unpack_from("<I", data, 80)
        if 84 + 50 * n == len(data):
            rec = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]),
                                count=n, offset=84)
            return _indexed(rec["v"].reshape(-1, 3))
    text = data.decode("ascii", errors="replace")
    if text.lstrip().startswith("solid"):
        corners = [[float(x) for x in line.split()[1:4]] for line in text.splitlines()
                   if line.strip().startswith("vertex")]
        if corners and len(corners) % 3 == 0:
            return _indexed(np.array(corners, dtype=np.float32))
    raise RecordingError(f"not an STL file ({len(data)} bytes)", hint="binary or ASCII STL expected")


def _indexed(corners: np.ndarray) -> TriangleMesh:
    vertices, inverse = np.unique(corners, axis=0, return_inverse=True)
    return TriangleMesh(vertices, inverse.reshape(-1, 3))


def glb_bytes(mesh: TriangleMesh, rgba: tuple[float, float, float, float]) -> bytes:
    """A GLB (glTF 2.0 binary) of one mesh with one material of colour ``rgba`` (vertices turned y-up)."""
    return glb_parts([(mesh, rgba)])


def glb_parts(parts: Sequence[tuple[TriangleMesh, tuple[float, float, float, float]]]) -> bytes:
    """A GLB of one glTF mesh with one primitive (and material) per (mesh, colour) part, vertices y-up."""
    parts = [(m, c) for m, c in parts if len(m.faces)]
    if not parts:
        raise RecordingError("a GLB needs at least one triangle")
    blob = bytearray()
    views: list[dict] = []
    accessors: list[dict] = []
    primitives: list[dict] = []
    materials: list[dict] = []
    for mesh, rgba in parts:
        v = mesh.vertices
        yup = np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1).astype("<f4")
        small = len(v) < 65536
        idx = mesh.faces.reshape(-1).astype("<u2" if small else "<u4")
        for data, target in ((yup.tobytes(), _ARRAY_BUFFER), (idx.tobytes(), _ELEMENT_ARRAY_BUFFER)):
            views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data), "target": target})
            blob += _pad(data, b"\0")
        accessors.append({"bufferView": len(views) - 2, "componentType": _FLOAT, "count": len(v), "type": "VEC3",
                          "min": yup.min(axis=0).tolist(), "max": yup.max(axis=0).tolist()})
        accessors.append({"bufferView": len(views) - 1, "componentType": _UINT16 if small else _UINT32,
                          "count": int(idx.size), "type": "SCALAR"})
        primitives.append({"attributes": {"POSITION": len(accessors) - 2}, "indices": len(accessors) - 1,
                           "material": len(materials)})
        materials.append({"pbrMetallicRoughness": {"baseColorFactor": [float(c) for c in rgba],
                                                   "metallicFactor": 0.0, "roughnessFactor": 0.7}})
    doc = {"asset": {"version": "2.0", "generator": "impactctl"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0}], "meshes": [{"primitives": primitives}], "materials": materials,
           "buffers": [{"byteLength": len(blob)}], "bufferViews": views, "accessors": accessors}
    json_chunk = _pad(json.dumps(doc, separators=(",", ":")).encode(), b" ")
    total = 12 + 8 + len(json_chunk) + 8 + len(blob)
    return (struct.pack("<III", _GLB_MAGIC, 2, total) + struct.pack("<II", len(json_chunk), _CHUNK_JSON) + json_chunk
            + struct.pack("<II", len(blob), _CHUNK_BIN) + bytes(blob))


def read_glb(data: bytes) -> tuple[dict, np.ndarray, np.ndarray]:
    """(glTF JSON, vertices back in z-up axes (n, 3), faces (m, 3)) of a GLB written by :func:`glb_parts`
    (the primitives concatenated)."""
    magic, version, total = struct.unpack_from("<III", data, 0)
    if magic != _GLB_MAGIC or version != 2 or total != len(data):
        raise RecordingError("not a glTF 2.0 binary")
    json_len, _ = struct.unpack_from("<II", data, 12)
    doc = json.loads(data[20:20 + json_len])
    bin_off = 20 + json_len + 8
    views, acc = doc["bufferViews"], doc["accessors"]
    verts, faces, offset = [], [], 0
    for prim in doc["meshes"][0]["primitives"]:
        pa, ia = acc[prim["attributes"]["POSITION"]], acc[prim["indices"]]
        pos = np.frombuffer(data, "<f4", pa["count"] * 3, bin_off + views[pa["bufferView"]]["byteOffset"])
        dtype = "<u2" if ia["componentType"] == _UINT16 else "<u4"
        idx = np.frombuffer(data, dtype, ia["count"], bin_off + views[ia["bufferView"]]["byteOffset"])
        verts.append(pos.reshape(-1, 3))
        faces.append(idx.reshape(-1, 3).astype(np.int64) + offset)
        offset += pa["count"]
    pos = np.concatenate(verts)
    zup = np.stack([pos[:, 0], -pos[:, 2], pos[:, 1]], axis=1)
    return doc, zup, np.concatenate(faces)


def data_uri(media_type: str, data: bytes) -> str:
    """``data:<media type>;base64,<data>`` (RFC 2397)."""
    return f"data:{media_type};base64,{base64.b64encode(data).decode('ascii')}"


def decode_data_uri(uri: str) -> tuple[str, bytes]:
    """(media type, bytes) of a base64 ``data:`` URI; raises RecordingError for anything else."""
    head, sep, payload = uri.partition(",")
    if not (head.startswith("data:") and head.endswith(";base64") and sep):
        raise RecordingError(f"not a base64 data: URI: {uri[:40]!r}")
    return head[5:-7], base64.b64decode(payload, validate=True)


def _pad(chunk: bytes, fill: bytes) -> bytes:
    return chunk + fill * (-len(chunk) % 4)
