"""Errors raised when a document is malformed; each names the offending field path."""

from __future__ import annotations


class DocumentError(ValueError):
    """A document failed validation.

    Parameters
    ----------
    path : str
        Dotted/indexed path of the offending field, e.g. ``"face_sets.endocardium[3]"``.
    message : str
        What is wrong, in plain words.
    """

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message
        super().__init__(f"{path}: {message}")

    def to_dict(self) -> dict[str, str]:
        return {"path": self.path, "message": self.message}


class UnsupportedVersion(DocumentError):
    """The document's format version is not one this code reads."""

    def __init__(self, found: object, supported: tuple[int, ...]) -> None:
        super().__init__("version", f"version {found!r} is not supported (supported: {list(supported)})")
        self.found = found
        self.supported = supported
