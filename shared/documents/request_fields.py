"""Field validators of the request documents: numbers, names, vectors and lists, each error naming its path.

Used by :mod:`shared.documents.simulation_request` and its sections (:mod:`shared.documents.request_sections`,
:mod:`shared.documents.request_beat`); numpy + stdlib only.
"""

from __future__ import annotations

from typing import Any

from .errors import DocumentError
from .mesh_document import require_mapping


def finite_number(value: Any, path: str, positive: bool = False, minimum: float | None = None) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or value != value
        or value in (float("inf"), float("-inf"))
    ):
        raise DocumentError(path, f"must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise DocumentError(path, f"must be positive, got {value!r}")
    if minimum is not None and value < minimum:
        raise DocumentError(path, f"must be >= {minimum}, got {value!r}")
    return float(value)


def integer_at_least(value: Any, path: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise DocumentError(path, f"must be an integer >= {minimum}, got {value!r}")
    return int(value)


def nonempty_name(value: Any, path: str, optional: bool = False) -> str | None:
    if value is None and optional:
        return None
    if not isinstance(value, str) or not value:
        raise DocumentError(path, f"must be a non-empty string, got {value!r}")
    return value


def vector(value: Any, path: str, n: int = 3) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise DocumentError(path, f"must be a list of {n} numbers, got {value!r}")
    return [finite_number(v, f"{path}[{i}]") for i, v in enumerate(value)]


def list_field(d: dict[str, Any], key: str) -> list[Any]:
    value = d.get(key, [])
    if not isinstance(value, list):
        raise DocumentError(key, f"must be a list, got {type(value).__name__}")
    return value


def unknown_keys(d: dict[str, Any], allowed: set[str], path: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise DocumentError(f"{path}.{extra[0]}", f"unknown field; allowed: {sorted(allowed)}")


def nested_numbers(value: Any, path: str) -> dict[str, float]:
    """A flat or nested mapping of names to finite numbers (circulation overrides)."""
    value = require_mapping(value, path)
    out: dict[str, Any] = {}
    for k, v in value.items():
        out[k] = nested_numbers(v, f"{path}.{k}") if isinstance(v, dict) else finite_number(v, f"{path}.{k}")
    return out
