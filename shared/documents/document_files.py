"""JSON and NPZ encodings of any document's ``to_dict()``.

Both encodings carry the same dict (house style §4.2 rule 2). In NPZ, every array (also
arrays inside named-set mappings, keyed ``"face_sets/endocardium"``) is its own entry and
the remaining scalar/string fields are one JSON entry, ``__document__``. Nothing is pickled.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .errors import DocumentError

_JSON_ENTRY = "__document__"


def to_jsonable(obj: Any) -> Any:
    """Replace numpy arrays and scalars by lists and Python numbers, recursively."""
    if isinstance(obj, dict):
        return {k: to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def dumps_json(data: dict[str, Any]) -> str:
    """Serialise a ``to_dict()`` result; NaN/inf are refused (they are not JSON)."""
    return json.dumps(to_jsonable(data), allow_nan=False, separators=(",", ":"))


def loads_json(text: str | bytes) -> Any:
    """Parse JSON text; a syntax error becomes a DocumentError at the root path."""
    try:
        return json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DocumentError("$", f"not valid JSON ({exc})") from None


def _flatten(data: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    arrays: dict[str, np.ndarray] = {}
    rest: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, np.ndarray):
            arrays[key] = value
        elif isinstance(value, dict) and value and all(isinstance(v, np.ndarray) for v in value.values()):
            for name, arr in value.items():
                if "/" in name:
                    raise DocumentError(f"{key}.{name}", "names may not contain '/'")
                arrays[f"{key}/{name}"] = arr
            rest.setdefault("__mappings__", []).append(key)
        else:
            rest[key] = to_jsonable(value)
    return arrays, rest


def dumps_npz(data: dict[str, Any]) -> bytes:
    arrays, rest = _flatten(data)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays, **{_JSON_ENTRY: np.asarray(json.dumps(rest, allow_nan=False))})
    return buf.getvalue()


def loads_npz(blob: bytes) -> dict[str, Any]:
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            entries = {k: z[k] for k in z.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise DocumentError("$", f"not a readable NPZ archive ({exc})") from None
    if _JSON_ENTRY not in entries:
        raise DocumentError("$", f"NPZ archive lacks its {_JSON_ENTRY!r} entry")
    data: dict[str, Any] = json.loads(str(entries.pop(_JSON_ENTRY)))
    for key in data.pop("__mappings__", []):
        data[key] = {}
    for key, arr in entries.items():
        if "/" in key:
            group, name = key.split("/", 1)
            data.setdefault(group, {})[name] = arr
        else:
            data[key] = arr
    return data


def save(data: dict[str, Any], path: str | Path) -> Path:
    """Write a ``to_dict()`` result as ``.json`` or ``.npz``, chosen by the suffix."""
    p = Path(path)
    if p.suffix == ".json":
        p.write_text(dumps_json(data))
    elif p.suffix == ".npz":
        p.write_bytes(dumps_npz(data))
    else:
        raise DocumentError("path", f"unknown suffix {p.suffix!r}; use .json or .npz")
    return p


def load(path: str | Path) -> dict[str, Any]:
    """Read a ``.json`` or ``.npz`` file into a plain dict (validate with ``from_dict``)."""
    p = Path(path)
    if p.suffix == ".json":
        data = loads_json(p.read_bytes())
        if not isinstance(data, dict):
            raise DocumentError("$", "the JSON document must be an object")
        return data
    if p.suffix == ".npz":
        return loads_npz(p.read_bytes())
    raise DocumentError("path", f"unknown suffix {p.suffix!r}; use .json or .npz")
