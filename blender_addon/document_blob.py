"""A document kept inside a .blend: the NPZ encoding of its ``to_dict()`` as base64 text.

Blender ID properties hold strings, so a whole document rides along with the object that
shows it and survives save/reload bit for bit (float64 parameters included, which a mesh's
float32 vertex coordinates could not hold). numpy and the standard library only.
"""

from __future__ import annotations

import base64
from typing import Any

from .shared.documents.document_files import dumps_npz, loads_npz


def encode(data: dict[str, Any]) -> str:
    """Base64 text of the NPZ encoding of a ``to_dict()`` result."""
    return base64.b64encode(dumps_npz(data)).decode("ascii")


def decode(text: str) -> dict[str, Any]:
    """The ``to_dict()`` mapping back from :func:`encode`'s text (validate it with ``from_dict``)."""
    return loads_npz(base64.b64decode(text.encode("ascii")))
