"""Triangle meshes out of a binary glTF 2.0 file (``.glb``), numpy only.

Enough of the glTF 2.0 specification (Khronos, sections 4.4 "Binary glTF layout", 3.6
"Binary data storage", 3.7 "Geometry") for the HuBMAP reference organs: the JSON chunk, the
binary chunk, accessors (with or without a byte stride) into it, triangle primitives (mode 4,
indexed or not) and the node hierarchy's transforms (``matrix`` or translation, rotation,
scale). Compressed geometry (``KHR_draco_mesh_compression``, ``EXT_meshopt_compression``) and
sparse accessors are refused with a clear error: the files we read have neither. One mesh per
named node, positions in the file's units (metres for HuBMAP) and in the scene's frame.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_COMPONENT = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_UNSUPPORTED = ("KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_mesh_quantization")


class GlbError(ValueError):
    """A file that is not a GLB this reader can read; the message names the part."""


def read_glb(path: str | Path) -> dict[str, tuple[FloatArray, IntArray]]:
    """Every triangle mesh of a GLB file, by node name.

    Returns
    -------
    dict
        node name -> (V (n, 3) float positions in the scene frame, T (m, 3) int vertex indices).
        Vertices are as stored (glTF splits them at normal seams; weld them if needed).
    """
    data = Path(path).read_bytes()
    if len(data) < 20 or data[:4] != b"glTF":
        raise GlbError(f"{path}: not a binary glTF file (no 'glTF' magic)")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2 or length > len(data):
        raise GlbError(f"{path}: glTF version {version}, length {length} of {len(data)} bytes")
    n_json, kind = struct.unpack_from("<I4s", data, 12)
    if kind != b"JSON":
        raise GlbError(f"{path}: first chunk is {kind!r}, not JSON")
    doc = json.loads(data[20 : 20 + n_json])
    offset = 20 + n_json
    binary = b""
    if offset + 8 <= length:
        n_bin, kind = struct.unpack_from("<I4s", data, offset)
        binary = data[offset + 8 : offset + 8 + n_bin] if kind == b"BIN\x00" else b""
    used = [e for e in doc.get("extensionsUsed", []) if e in _UNSUPPORTED]
    if used:
        raise GlbError(f"{path}: compressed geometry ({', '.join(used)}) is not supported")

    def accessor(i: int) -> np.ndarray:
        a = doc["accessors"][i]
        if "sparse" in a or "bufferView" not in a:
            raise GlbError(f"{path}: accessor {i} is sparse or has no bufferView")
        view = doc["bufferViews"][a["bufferView"]]
        if view.get("buffer", 0) != 0:
            raise GlbError(f"{path}: accessor {i} is in an external buffer")
        dtype = np.dtype(_COMPONENT[a["componentType"]])
        width, count = _WIDTH[a["type"]], int(a["count"])
        start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
        stride = view.get("byteStride", dtype.itemsize * width)
        end = start + stride * (count - 1) + dtype.itemsize * width
        if end > len(binary):
            raise GlbError(f"{path}: accessor {i} runs past the binary chunk")
        rows = np.lib.stride_tricks.as_strided(
            np.frombuffer(binary, np.uint8, end - start, start),
            (count, dtype.itemsize * width),
            (stride, 1),
        )
        return np.ascontiguousarray(rows).view(dtype).reshape(count, width)

    meshes: dict[str, tuple[FloatArray, IntArray]] = {}

    def visit(node_id: int, parent: FloatArray) -> None:
        node = doc["nodes"][node_id]
        M = parent @ _node_matrix(node)
        if "mesh" in node:
            Vs, Ts, n = [], [], 0
            for k, prim in enumerate(doc["meshes"][node["mesh"]]["primitives"]):
                if prim.get("mode", 4) != 4:
                    raise GlbError(f"{path}: node {node.get('name')!r} primitive {k} is not triangles")
                V = accessor(prim["attributes"]["POSITION"]).astype(np.float64)
                idx = accessor(prim["indices"]).ravel() if "indices" in prim else np.arange(len(V))
                Vs.append(V @ M[:3, :3].T + M[:3, 3])
                Ts.append(idx.astype(np.int64).reshape(-1, 3) + n)
                n += len(V)
            meshes[node.get("name", f"node_{node_id}")] = (np.vstack(Vs), np.vstack(Ts))
        for child in node.get("children", []):
            visit(child, M)

    if "scenes" in doc:
        roots = doc["scenes"][doc.get("scene", 0)].get("nodes", [])
    else:  # no scene: every node that is no other node's child
        children = {c for node in doc.get("nodes", []) for c in node.get("children", [])}
        roots = [i for i in range(len(doc.get("nodes", []))) if i not in children]
    for root in roots:
        visit(root, np.eye(4))
    return meshes


def _node_matrix(node: dict) -> FloatArray:
    """A node's local 4x4 transform (column-major ``matrix``, or T R S with a unit quaternion)."""
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
    x, y, z, w = node.get("rotation", (0.0, 0.0, 0.0, 1.0))
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    M = np.eye(4)
    M[:3, :3] = R * np.asarray(node.get("scale", (1.0, 1.0, 1.0)))
    M[:3, 3] = node.get("translation", (0.0, 0.0, 0.0))
    return M
