"""Decode a request body into a plain document dict: JSON, or NPZ by ``Content-Type``.

The size limit is enforced while the body is read (:class:`.middleware.BodyLimit`: by
``Content-Length`` before a byte is read, else chunk by chunk), and the decoding runs off the
event loop (:class:`BodyDecoder`, issue 26). Then, before
any dict is built (issue 14): JSON must be UTF-8, nest at most ``max_depth`` levels and hold
no integer over ``max_integer_digits`` digits (:func:`solver_service.json_text.parse_json`); an NPZ
archive is checked entry by entry from its directory and ``.npy`` headers (count, total
uncompressed size, dtypes: no objects, no structures, shapes against the stored bytes) before
an array is read, and its ``__document__`` entry must be a JSON object read by the same
parser. Non-finite numbers are refused with their field path: a NaN pressure must be a 422
naming ``loads[0].value``, not a failed solve.
"""

from __future__ import annotations

import io
import json
import math
import struct
import zipfile
from typing import Any

import numpy as np
from fastapi import HTTPException, Request
from starlette.concurrency import run_in_threadpool

from shared.documents.errors import DocumentError
from solver_service.json_text import parse_json
from solver_service.limits import DEFAULT_LIMITS, LimitError, Limits, check_mesh, check_request

from ..jobs.intake import find_non_finite

NPZ_TYPES = ("application/x-npz", "application/npz", "application/octet-stream")
JSON_BODY = {
    "content": {
        "application/json": {"schema": {"type": "object"}},
        "application/x-npz": {"schema": {"type": "string", "format": "binary"}},
    },
    "required": True,
}

# An LV inflation by reference to a stored mesh (units mm, kPa; shared/documents/simulation_request.py).
EXAMPLE_REQUEST = {
    "format": "hermite-heart-simulation-request",
    "version": 1,
    "mesh_id": "<the id returned by POST /v1/meshes>",
    "materials": [{"element_set": None, "model": "neo_hookean", "parameters": {"mu": 10.0}}],
    "incompressibility": {"method": "penalty", "bulk_modulus": 500.0},
    "loads": [{"type": "pressure", "face_set": "endocardium", "value": 0.5}],
    "constraints": [{"face_set": "base", "components": [0, 1, 2]}],
    "load_steps": {"count": 4, "max_cuts": 4},
    "probes": [{"name": "equator_mid", "point": [8.5, 0.0, 0.0]}],
}
SIMULATION_BODY = {
    "required": True,
    "description": "a simulation request document (JSON, or its NPZ encoding); the mesh inline "
    "under 'mesh' or by reference as 'mesh_id'",
    "content": {
        "application/json": {"schema": {"type": "object"}, "example": EXAMPLE_REQUEST},
        "application/x-npz": {"schema": {"type": "string", "format": "binary"}},
    },
}


ARRAY_KINDS = "biufU"  # bool, integers, floats, unicode; never objects or raw bytes
DOCUMENT_ENTRY = "__document__"


def _entry_header(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> tuple[tuple[int, ...], np.dtype]:
    """Shape and dtype from a ``.npy`` header, refusing what cannot be a document array."""
    name = info.filename[:-4]
    with zf.open(info) as fh:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
        else:
            shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
        header = fh.tell()
    if dtype.kind not in ARRAY_KINDS or dtype.fields is not None or dtype.subdtype is not None:
        raise DocumentError(name, f"NPZ entry of dtype {dtype.str!r}; only numbers and text are read")
    need = math.prod(shape) * dtype.itemsize
    if need != info.file_size - header:
        raise DocumentError(
            name,
            f"NPZ entry header declares shape {shape} ({need} bytes) but holds {info.file_size - header}",
        )
    return shape, dtype


def read_npz(raw: bytes, limits: Limits = DEFAULT_LIMITS) -> dict[str, Any]:
    """The document dict of an NPZ body (shared.documents.document_files layout), checked before reading."""
    # The entry count from the end record first: opening reads the whole central directory.
    end = raw.rfind(b"PK\x05\x06", max(0, len(raw) - 65557))
    if end >= 0 and len(raw) >= end + 12:
        (declared,) = struct.unpack("<H", raw[end + 10 : end + 12])
        if declared > limits.max_npz_entries:
            raise LimitError("$", f"NPZ archive of {declared} entries; the limit is {limits.max_npz_entries}")
    try:
        zf = zipfile.ZipFile(io.BytesIO(raw))
        infos = zf.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError) as exc:
        raise DocumentError("$", f"not a readable NPZ archive ({type(exc).__name__})") from None
    if len(infos) > limits.max_npz_entries:
        raise LimitError("$", f"NPZ archive of {len(infos)} entries; the limit is {limits.max_npz_entries}")
    total = sum(i.file_size for i in infos)
    if total > limits.max_npz_bytes:
        raise LimitError(
            "$", f"NPZ archive of {total} bytes uncompressed; the limit is {limits.max_npz_bytes}"
        )
    arrays: dict[str, np.ndarray] = {}
    for info in infos:
        if not info.filename.endswith(".npy") or len(info.filename) <= 4 or info.is_dir():
            raise DocumentError("$", f"NPZ entry {info.filename[:80]!r} is not a .npy array")
        name = info.filename[:-4]
        if name in arrays:
            raise DocumentError(name, "NPZ entry appears twice")
        try:
            _entry_header(zf, info)
            with zf.open(info) as fh:
                arrays[name] = np.lib.format.read_array(fh, allow_pickle=False)
        except DocumentError:
            raise
        except Exception as exc:  # zlib, CRC, encryption, truncated data: all bad input
            raise DocumentError(name, f"unreadable NPZ entry ({type(exc).__name__})") from None
    doc = arrays.pop(DOCUMENT_ENTRY, None)
    if doc is None:
        raise DocumentError("$", f"NPZ archive lacks its {DOCUMENT_ENTRY!r} entry")
    if doc.dtype.kind != "U" or doc.ndim != 0:
        raise DocumentError(
            DOCUMENT_ENTRY, f"must be one JSON string, got dtype {doc.dtype.str} shape {doc.shape}"
        )
    data = parse_json(str(doc).encode("utf-8", "surrogatepass"), limits, DOCUMENT_ENTRY, allow_nan=True)
    if not isinstance(data, dict):
        raise DocumentError(DOCUMENT_ENTRY, f"must be a JSON object, got {type(data).__name__}")
    mappings = data.pop("__mappings__", [])
    if not isinstance(mappings, list) or not all(isinstance(k, str) for k in mappings):
        raise DocumentError(f"{DOCUMENT_ENTRY}.__mappings__", "must be a list of field names")
    for key in mappings:
        data[key] = {}
    for key, arr in arrays.items():
        if "/" in key:
            group, sub = key.split("/", 1)
            target = data.setdefault(group, {})
            if not isinstance(target, dict) or not sub:
                raise DocumentError(key, f"NPZ entry {key!r} does not fit field {group!r}")
            target[sub] = arr
        else:
            data[key] = arr
    return data


class UnsupportedMedia(Exception):
    """A body of a content type the service does not read (the API answers 415)."""


def decode(
    raw: bytes, ctype: str, limits: Limits = DEFAULT_LIMITS, check: str | None = None
) -> dict[str, Any]:
    """The document dict of a body; ``check`` ("request", "mesh") also bounds its sizes.

    Raises ``DocumentError`` (422, with a path) or :class:`UnsupportedMedia` (415).
    """
    if ctype in NPZ_TYPES:
        data: Any = read_npz(raw, limits)
        bad = find_non_finite({k: v for k, v in data.items() if not isinstance(v, np.ndarray)})
        if bad:
            raise DocumentError(bad, "is not finite (NaN or infinity)")
    elif ctype in ("application/json", "") or ctype.endswith("+json"):
        if not raw:
            raise DocumentError("$", "empty body; expected a JSON document")
        data = parse_json(raw, limits, allow_nan=True)  # NaN is refused below, with its path
        try:  # fast path in C; an overflow such as 1e999 parses to inf and fails here
            json.dumps(data, allow_nan=False)
        except ValueError:
            bad = find_non_finite(data)  # slow path, only to name the field
            raise DocumentError(bad or "$", "is not finite (NaN or infinity)") from None
    else:
        raise UnsupportedMedia(
            f"unsupported content type {ctype[:80]!r}; send application/json or application/x-npz"
        )
    if not isinstance(data, dict):
        raise DocumentError("$", f"expected a JSON object, got {type(data).__name__}")
    if check == "request":
        check_request(data, limits)
    elif check == "mesh":
        check_mesh(data, limits)
    return data


def _decode_tagged(raw: bytes, ctype: str, limits: Limits, check: str | None) -> tuple[Any, ...]:
    """:func:`decode` in a helper process: ``("ok", dict)``, ``("error", items)``, ``("media", text)``.

    ``DocumentError`` does not survive pickling (two-argument ``__init__``), hence the tags.
    """
    try:
        return ("ok", decode(raw, ctype, limits, check))
    except LimitError as exc:
        return ("error", exc.items)
    except DocumentError as exc:
        return ("error", [(exc.path, exc.message)])
    except UnsupportedMedia as exc:
        return ("media", str(exc))
    except Exception as exc:  # a bug: the traceback stays in the helper's log
        from ..jobs.incidents import record

        return ("internal", record("body decoding", exc))


def _untag(out: tuple[Any, ...]) -> dict[str, Any]:
    if out[0] == "error":
        items = [(str(p), str(m)) for p, m in out[1]]
        if len(items) == 1:
            raise DocumentError(*items[0])
        raise LimitError(items[0][0], items[0][1], items)
    if out[0] == "media":
        raise UnsupportedMedia(out[1])
    if out[0] == "internal":
        raise RuntimeError(f"body decoding failed (incident {out[1]})")
    return out[1]  # type: ignore[no-any-return]


class BodyDecoder:
    """Decodes large bodies in ``workers`` helper processes, never on the event loop.

    Issue 26: a 64 MB JSON body took 80–122 s to refuse on the event loop and stalled every
    other request (``/healthz`` up to 21 s); a 0.2 MB NPZ inflating to 200 MB stalled it 4 s.
    ``json.loads`` and ``json.dumps`` hold the GIL throughout, and an NPZ is read entry by
    entry in Python, so a thread does not help: JSON bodies over ``inline_bytes`` and every NPZ
    body go to a process (the bytes travel through a pipe; only a document that passed its
    checks comes back). Smaller JSON bodies, milliseconds of work, decode in a worker thread.
    """

    def __init__(self, workers: int = 1, inline_bytes: int = 1 << 20, nice: int = 0) -> None:
        import multiprocessing

        self.workers = workers
        self.inline_bytes = inline_bytes
        self.nice = nice
        self._ctx = multiprocessing.get_context("spawn")
        self._pool = self._new_pool()

    def _new_pool(self) -> Any:
        import os
        from concurrent.futures import ProcessPoolExecutor

        from ..jobs.runner.task import init_helper

        # Niced (issue 26): a 64 MB hostile body keeps its helper busy for seconds, on a core
        # the API's event loop needs for everyone else.
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=self._ctx,
            initializer=init_helper,
            initargs=(os.getpid(), self.nice),
        )

    async def decode(
        self, raw: bytes, ctype: str, limits: Limits, check: str | None = None
    ) -> dict[str, Any]:
        import asyncio
        from concurrent.futures.process import BrokenProcessPool

        # An NPZ body's size says nothing of what it inflates to (a 0.2 MB zip bomb held the
        # loop 4 s): every NPZ goes to the helper.
        if len(raw) <= self.inline_bytes and ctype not in NPZ_TYPES:
            return await run_in_threadpool(decode, raw, ctype, limits, check)
        try:
            fut = self._pool.submit(_decode_tagged, raw, ctype, limits, check)
            out = await asyncio.wrap_future(fut)
        except BrokenProcessPool:  # the helper died under this body (out of memory): refuse it
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()
            raise DocumentError("$", "the body could not be decoded within the service's memory") from None
        return _untag(out)

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


async def read_document(
    request: Request, limits: Limits = DEFAULT_LIMITS, check: str | None = None
) -> dict[str, Any]:
    """The body as a dict; 415 for an unknown content type, 422 (with a path) for bad content.

    Decoded off the event loop (:class:`BodyDecoder` on ``app.state.decoder``, else a thread).
    """
    raw = await request.body()
    ctype = request.headers.get("content-type", "application/json").split(";")[0].strip().lower()
    decoder = getattr(request.app.state, "decoder", None)
    try:
        if decoder is None:
            return await run_in_threadpool(decode, raw, ctype, limits, check)
        return await decoder.decode(raw, ctype, limits, check)
    except UnsupportedMedia as exc:
        raise HTTPException(415, str(exc)) from None
