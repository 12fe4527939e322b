"""JSON text read within :class:`~solver_service.limits.Limits`, before any dict exists.

:func:`parse_json` refuses, before ``json.loads`` starts: a byte order mark, text that is not
UTF-8, nesting deeper than ``max_depth`` and integers longer than ``max_integer_digits``
(found by :func:`scan_json`, vectorised with numpy), and ``NaN``/``Infinity`` tokens. Every
refusal is a :class:`~shared.documents.errors.DocumentError` (a :class:`~solver_service.limits.LimitError`
for a bound) naming the path.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from shared.documents.errors import DocumentError

from .limits import DEFAULT_LIMITS, LimitError, Limits

_QUOTE, _BACKSLASH = ord('"'), ord("\\")
_OPEN, _CLOSE = (ord("["), ord("{")), (ord("]"), ord("}"))
_FLOAT_MARK = np.zeros(256, dtype=bool)
_FLOAT_MARK[[ord(c) for c in ".eE"]] = True


def _string_quotes(a: np.ndarray) -> np.ndarray:
    """Positions of the quotes that open or close strings (escaped quotes left out)."""
    quotes = np.flatnonzero(a == _QUOTE)
    bs = np.flatnonzero(a == _BACKSLASH)
    if bs.size == 0 or quotes.size == 0:
        return quotes
    # Runs of consecutive backslashes; a quote right after a run of odd length is escaped.
    brk = np.flatnonzero(np.diff(bs) != 1)
    run_end = np.append(bs[brk], bs[-1])
    run_len = run_end - np.insert(bs[brk + 1], 0, bs[0]) + 1
    k = np.searchsorted(run_end, quotes - 1)
    k_ok = np.minimum(k, run_end.size - 1)
    escaped = (run_end[k_ok] == quotes - 1) & (run_len[k_ok] % 2 == 1)
    return quotes[~escaped]


def scan_json(raw: bytes, max_digits: int = DEFAULT_LIMITS.max_integer_digits) -> tuple[int, int]:
    """(nesting depth, digits of the longest integer over ``max_digits``, else 0) of JSON text.

    Vectorised with numpy (no Python loop per byte): a
    40 MB mesh takes a fraction of a second, so ``json.loads`` never starts on a hostile
    depth and never converts a 5000-digit integer. Brackets and digits inside strings do not
    count; nor do the digits of a float's mantissa or exponent.

    >>> scan_json(b'{"a": [[1], "]]][", -12345678901234567890], "n": "99999999999999999999"}')
    (3, 20)
    """
    a = np.frombuffer(raw, dtype=np.uint8)
    quotes = _string_quotes(a)
    folded = a | 0x20  # '[' -> '{' and ']' -> '}'; no other byte maps onto either
    opens, closes = folded == _OPEN[1], folded == _CLOSE[1]
    marks = np.flatnonzero(opens | closes)
    marks = marks[np.searchsorted(quotes, marks) % 2 == 0]
    depth = 0
    if marks.size:
        depth = int(np.cumsum(np.where(opens[marks], 1, -1).astype(np.int32)).max())
    # Digit runs from the edges of a 0/1 mask; a run is an integer literal unless a '.',
    # 'e' or 'E' touches it (then it is part of a float).
    digit = ((a - np.uint8(48)) < 10).view(np.int8)
    edges = np.flatnonzero(np.diff(digit, prepend=np.int8(0), append=np.int8(0)))
    starts, ends = edges[0::2], edges[1::2]
    long = (ends - starts) > max_digits
    starts, ends = starts[long], ends[long]
    longest = 0
    if starts.size:
        before = np.where(starts > 0, a[np.maximum(starts - 1, 0)], 0)
        after = np.where(ends < a.size, a[np.minimum(ends, a.size - 1)], 0)
        is_int = ~_FLOAT_MARK[before] & ~_FLOAT_MARK[after]
        is_int &= np.searchsorted(quotes, starts) % 2 == 0
        if is_int.any():
            longest = int((ends - starts)[is_int].max())
    return depth, longest


def parse_json(raw: bytes, limits: Limits = DEFAULT_LIMITS, path: str = "$", allow_nan: bool = False) -> Any:
    """Parse JSON text within ``limits``: UTF-8 only, bounded depth and integer digits.

    ``NaN``/``Infinity`` tokens are refused (Python's json would accept them) unless
    ``allow_nan``, for a caller that then names the field holding one (as it must for a float
    that overflows, ``1e999``, which parses to inf).
    """
    if raw[:3] == b"\xef\xbb\xbf":
        raise DocumentError(path, "JSON text must not start with a byte order mark (RFC 8259 §8.1)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DocumentError(
            path, f"JSON text must be UTF-8 (RFC 8259 §8.1); invalid byte at offset {exc.start}"
        ) from None
    depth, digits = scan_json(raw, limits.max_integer_digits)
    if depth > limits.max_depth:
        raise LimitError(path, f"nested {depth} levels deep; the limit is {limits.max_depth}")
    if digits > limits.max_integer_digits:
        raise LimitError(path, f"an integer of {digits} digits; the limit is {limits.max_integer_digits}")

    def parse_constant(name: str) -> float:
        if allow_nan:
            return float(name)
        raise DocumentError(path, f"{name} is not a valid number (non-finite values are refused)")

    try:
        return json.loads(text, parse_constant=parse_constant)
    except DocumentError:
        raise
    except json.JSONDecodeError as exc:
        raise DocumentError(
            path, f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}"
        ) from None
    except (RecursionError, ValueError) as exc:  # unreachable within the limits; never a 500
        raise LimitError(path, f"not a JSON document this service reads ({type(exc).__name__})") from None
