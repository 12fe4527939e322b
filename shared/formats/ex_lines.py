"""The line reader of an EX file: lines, numbers and data tokens, with errors naming the line."""

from __future__ import annotations

import re
import shlex

from ..documents.errors import DocumentError
from .ex_report import ImportReport

#: a line that starts a new EX construct (ends a block of data lines)
KEYWORD = re.compile(r"(Node:|Element:|Define |Node template:|Element template:|Group name:|!#|Shape\.|#)")
RANGE = re.compile(r"^[\d.,\s]+$")


class LineReader:
    """The EX text as lines with a cursor ``i`` (0-based), the import's report and field choice."""

    def __init__(self, text: str, field: str | None = None) -> None:
        self.lines = text.splitlines()
        self.i = 0
        self.report = ImportReport()
        self.field = field  # the coordinate field asked for, or None: 'coordinates', else the first
        self.chosen: str | None = field
        self.others: set[str] = set()  # other coordinate fields seen (skipped)
        self.other_fields: set[str] = set()  # non-coordinate fields (fibres, markers ...), skipped

    def choose(self, names: list[str]) -> None:
        """Fix the imported coordinate field at the first template that has coordinate fields."""
        if self.chosen is None and names:
            self.chosen = "coordinates" if "coordinates" in names else names[0]
        self.others.update(n for n in names if n != self.chosen)

    # -- low level
    def error(self, msg: str, line: int | None = None) -> DocumentError:
        return DocumentError(f"line {self.i if line is None else line}", msg)

    def peek(self) -> str | None:
        while self.i < len(self.lines) and not self.lines[self.i].strip():
            self.i += 1
        return self.lines[self.i].strip() if self.i < len(self.lines) else None

    def next(self, what: str) -> str:
        line = self.peek()
        if line is None:
            raise self.error(f"the file ends where {what} was expected")
        self.i += 1
        return line

    def expect(self, pattern: str, what: str) -> re.Match[str]:
        line = self.next(what)
        m = re.fullmatch(pattern, line)
        if m is None:
            raise self.error(f"expected {what}, found {line!r}")
        return m

    def numbers(self, n: int, kind: type, what: str) -> list:
        vals: list = []
        while len(vals) < n:
            line = self.next(f"{n} numbers for {what}")
            try:
                vals += [kind(t) for t in line.split()]
            except ValueError as exc:
                raise self.error(f"{what}: expected {n} numbers, found {line!r}") from exc
        if len(vals) != n:
            raise self.error(f"{what}: expected {n} numbers, found {len(vals)}")
        return vals

    def data_tokens(self, need: int) -> list[str]:
        """``need`` tokens of the data lines that follow (numbers, quoted or bare strings)."""
        out: list[str] = []
        while len(out) < need and (line := self.peek()) is not None and not KEYWORD.match(line):
            out += shlex.split(line) if '"' in line else line.split()
            self.i += 1
        return out


def ranges(text: str) -> list[int]:
    out: list[int] = []
    for tok in re.split(r"[,\s]+", text.strip()):
        if not tok:
            continue
        if ".." in tok:
            a, b = tok.split("..")
            out += range(int(a), int(b) + 1)
        else:
            out.append(int(tok))
    return out
