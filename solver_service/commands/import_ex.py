"""``hermite-heart import FILE.exf --out MESH [--scale S] [--json]``: an EX mesh → heart-mesh document.

Reads EX Version 2/3 files as cmlibs-zinc 4.x and scaffoldmaker write them
(:mod:`shared.formats.ex_reader`: fewer value labels, ``zero`` terms, general scale factors, versions,
mixed Hermite–Lagrange bases mapped exactly into the tricubic space, groups as sets) and prints
the elements per basis, the sets, the notes on what was left out and the elements with a
non-positive det(dx/dxi) (imported, flagged). Exit code 2 with a sentence naming the line and
the construct for anything unsupported.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from shared.documents import document_files
from shared.formats.ex_reader import import_ex


def run(args: argparse.Namespace) -> int:
    path = Path(args.path)
    doc, report = import_ex(path.read_text(), source=f"EX file {path.name}", field=args.field)
    if args.scale != 1.0:
        # scaffoldmaker writes dimensionless coordinates: a length scale makes them mm (every
        # parameter is a length or a length per unit arc length, so all scale alike)
        doc = replace(
            doc.with_parameters(doc.parameters * args.scale),
            metadata={**doc.metadata, "ex_length_scale_mm": args.scale},
        )
    out = document_files.save(doc.to_dict(), args.out)
    if args.json:
        print(json.dumps({**report.to_dict(), "out": str(out)}))
    else:
        print(report.format_text())
        print(f"wrote {out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "import",
        help="import an EX mesh (.exf/.ex, cmlibs-zinc / scaffoldmaker) as a heart mesh",
        description="Import an EX Version 2/3 file as zinc 4.x writes it; prints elements per "
        "basis, sets and notes.",
    )
    p.add_argument("path", help="EX file (.exf or .ex)")
    p.add_argument("--out", required=True, help="output heart-mesh document (.json or .npz)")
    p.add_argument(
        "--scale",
        type=float,
        default=1.0,
        help="multiply all coordinates by this (mm per file unit; default 1)",
    )
    p.add_argument(
        "--field",
        default=None,
        help="coordinate field to import (default: 'coordinates', else the file's first)",
    )
    p.add_argument("--json", action="store_true", help="print the import report as JSON")
    p.set_defaults(func=run)
