"""Field-level validation shared by every versioned document (mesh, control mesh, request).

Each helper converts one field and raises :class:`~shared.documents.errors.DocumentError` naming the
field path and what is wrong: the header first (format, then version), then type, rank,
width, index range and finiteness (house style §4.2 rule 1, glTF's check_version habit).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import DocumentError, UnsupportedVersion

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


def hash_into(h: Any, obj: Any) -> None:
    if isinstance(obj, dict):
        for key in sorted(obj):
            h.update(b"k" + key.encode())
            hash_into(h, obj[key])
    elif isinstance(obj, np.ndarray):
        arr = obj.astype("U") if obj.dtype.kind in "US" else np.ascontiguousarray(obj)
        h.update(f"a{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.tobytes())
    else:
        h.update(json.dumps(obj, sort_keys=True).encode())


# ---------------------------------------------------------------------- validation
def require_mapping(data: Any, path: str) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise DocumentError(path or "$", f"expected an object, got {type(data).__name__}")
    return data


def check_header(data: dict[str, Any], fmt: str, supported: tuple[int, ...]) -> None:
    """Check ``format`` then ``version`` before anything else (glTF's check_version habit)."""
    if "format" not in data:
        raise DocumentError("format", f"missing; expected {fmt!r}")
    if data["format"] != fmt:
        raise DocumentError("format", f"expected {fmt!r}, got {data['format']!r}")
    if "version" not in data:
        raise DocumentError("version", "missing")
    version = data["version"]
    if isinstance(version, bool) or not isinstance(version, (int, np.integer)) or version not in supported:
        raise UnsupportedVersion(version, supported)


def int_array(value: Any, path: str, ndim: int, width: int | None = None) -> IntArray:
    """Convert to an int64 array, checking type, rank and (optionally) trailing width."""
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as exc:
        raise DocumentError(path, f"not a rectangular array ({exc})") from None
    if arr.size == 0:
        arr = arr.astype(np.int64).reshape((0,) * (ndim - 1) + ((width or 0),) if ndim > 1 else (0,))
    if arr.dtype.kind not in "iu":
        raise DocumentError(path, f"must be integers, got {arr.dtype.kind!r} data")
    if arr.ndim != ndim:
        raise DocumentError(path, f"must have {ndim} dimension(s), got shape {arr.shape}")
    if width is not None and arr.shape[-1] != width:
        raise DocumentError(path, f"must have {width} columns, got shape {arr.shape}")
    return arr.astype(np.int64)


def float_array(value: Any, path: str, shape: tuple[int | None, ...] | None = None) -> FloatArray:
    """Convert to a finite float64 array of the given shape (None = any extent)."""
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as exc:
        raise DocumentError(path, f"not a rectangular array ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise DocumentError(path, f"must be numbers, got {arr.dtype.kind!r} data")
    arr = arr.astype(np.float64)
    if shape is not None:
        if arr.ndim != len(shape) or any(
            s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)
        ):
            want = tuple("any" if s is None else s for s in shape)
            raise DocumentError(path, f"must have shape {want}, got {arr.shape}")
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        where = "".join(f"[{i}]" for i in bad[0])
        raise DocumentError(f"{path}{where}", "is not finite (NaN or infinity)")
    return arr


def check_range(arr: IntArray, path: str, upper: int, what: str) -> None:
    """All entries in [0, upper); names the first offending entry."""
    bad = np.argwhere((arr < 0) | (arr >= upper))
    if bad.size:
        where = "".join(f"[{i}]" for i in bad[0])
        raise DocumentError(
            f"{path}{where}", f"{what} index {int(arr[tuple(bad[0])])} out of range [0, {upper})"
        )


def named_mapping(data: dict[str, Any], key: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise DocumentError(key, f"expected an object mapping names to arrays, got {type(value).__name__}")
    for name in value:
        if not isinstance(name, str) or not name:
            raise DocumentError(key, f"set names must be non-empty strings, got {name!r}")
    return value


def parse_sets(
    d: dict[str, Any], n_nodes: int, n_elements: int
) -> tuple[dict[str, IntArray], dict[str, IntArray], dict[str, IntArray], dict[str, str]]:
    """Validate the named node, face and element sets and the cavity names of a mesh document."""
    node_sets = {}
    for name, value in named_mapping(d, "node_sets").items():
        arr = int_array(value, f"node_sets.{name}", 1)
        check_range(arr, f"node_sets.{name}", n_nodes, "node")
        node_sets[name] = arr
    face_sets = {}
    for name, value in named_mapping(d, "face_sets").items():
        arr = int_array(value, f"face_sets.{name}", 2, 2)
        # Mask the other column so the error path names the offending [row][column].
        check_range(np.where(np.arange(2) == 0, arr, 0), f"face_sets.{name}", n_elements, "element")
        check_range(np.where(np.arange(2) == 1, arr, 0), f"face_sets.{name}", 6, "local face")
        face_sets[name] = arr
    element_sets = {}
    for name, value in named_mapping(d, "element_sets").items():
        arr = int_array(value, f"element_sets.{name}", 1)
        check_range(arr, f"element_sets.{name}", n_elements, "element")
        element_sets[name] = arr
    cavities = {}
    for name, value in named_mapping(d, "cavities").items():
        if not isinstance(value, str) or value not in face_sets:
            raise DocumentError(
                f"cavities.{name}", f"must name one of the face sets {sorted(face_sets)}, got {value!r}"
            )
        cavities[name] = value
    return node_sets, face_sets, element_sets, cavities


def parse_metadata(d: dict[str, Any]) -> dict[str, Any]:
    metadata = d.get("metadata", {})
    if not isinstance(metadata, dict):
        raise DocumentError("metadata", "must be an object")
    return dict(metadata)
