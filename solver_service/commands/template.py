"""``hermite-heart template NAME --out PATH``: write a built-in mesh as a document."""

from __future__ import annotations

import argparse
import inspect

from shared.documents import document_files
from shared.templates import TEMPLATES

from . import UserError


def _options(text: list[str], strings: frozenset[str] = frozenset()) -> dict[str, object]:
    """Parse ``NAME=VALUE`` options: booleans, numbers, and text for the names in ``strings``."""
    out: dict[str, object] = {}
    for item in text:
        if "=" not in item:
            raise UserError(f"option {item!r} must look like NAME=VALUE")
        key, value = item.split("=", 1)
        key = key.replace("-", "_")
        if key in strings:
            out[key] = value
            continue
        if value.lower() in ("true", "false"):
            out[key] = value.lower() == "true"
            continue
        try:
            out[key] = int(value)
        except ValueError:
            try:
                out[key] = float(value)
            except ValueError:
                raise UserError(f"option {key}: {value!r} is not a number") from None
    return out


def _run_anatomical(args: argparse.Namespace) -> int:
    """``--anatomy``: the stored fitted control mesh (its resolution is fixed by the fit)."""
    from shared.templates.anatomical import ANATOMIES, anatomical, anatomical_control

    if args.name not in ANATOMIES:
        raise UserError(f"--anatomy: template {args.name!r} has none; those with one: {sorted(ANATOMIES)}")
    given = [
        k for k in ("circumferential", "longitudinal", "transmural", "size") if getattr(args, k) is not None
    ]
    if given or args.option:
        raise UserError(
            f"--anatomy {args.anatomy}: the fitted mesh has a fixed resolution and shape; drop "
            + ", ".join([f"--{k}" for k in given] + (["-o/--option"] if args.option else []))
        )
    doc = anatomical_control(args.name, args.anatomy) if args.control else anatomical(args.name, args.anatomy)
    path = document_files.save(doc.to_dict(), args.out)
    kind = "control mesh" if args.control else "mesh"
    print(f"wrote {args.name} ({args.anatomy} anatomy) {kind} to {path}")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.name not in TEMPLATES:
        raise UserError(f"unknown template {args.name!r}; choose from {sorted(TEMPLATES)}")
    if args.anatomy is not None:
        return _run_anatomical(args)
    builder = TEMPLATES[args.name]
    params = inspect.signature(builder).parameters
    opts = _options(args.option or [], frozenset(k for k, p in params.items() if isinstance(p.default, str)))
    for key in ("circumferential", "longitudinal", "transmural", "size"):
        if getattr(args, key) is not None:
            opts[key] = getattr(args, key)
    allowed = set(inspect.signature(builder).parameters)
    unknown = sorted(set(opts) - allowed)
    if unknown:
        raise UserError(f"template {args.name!r} has no option(s) {unknown}; it takes {sorted(allowed)}")
    try:
        if args.control:
            from shared.templates import template_control_mesh

            written = template_control_mesh(args.name, **opts).to_dict()
        else:
            written = builder(**opts).to_dict()
    except (TypeError, ValueError) as exc:
        raise UserError(str(exc)) from None
    path = document_files.save(written, args.out)
    kind = "control mesh" if args.control else "mesh"
    print(f"wrote {args.name} {kind} to {path}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "template",
        help="write a built-in template mesh (" + ", ".join(sorted(TEMPLATES)) + ")",
        description="Write a built-in template as a heart-mesh document (.json or .npz).",
    )
    p.add_argument("name", help=f"one of {sorted(TEMPLATES)}")
    p.add_argument("--out", required=True, help="output path, .json or .npz")
    p.add_argument("--circumferential", type=int, help="elements around (lv-ellipsoid, sphere-shell)")
    p.add_argument("--longitudinal", type=int, help="elements apex to base (lv-ellipsoid)")
    p.add_argument("--transmural", type=int, help="elements through the wall")
    p.add_argument("--size", choices=("land", "human"), help="lv-ellipsoid size preset (default land)")
    p.add_argument(
        "-o",
        "--option",
        action="append",
        metavar="NAME=VALUE",
        help="any other builder option, e.g. -o inner=5 -o octant=true",
    )
    p.add_argument("--control", action="store_true", help="write the template's control mesh instead")
    p.add_argument(
        "--anatomy",
        choices=("human",),
        help="the template fitted to a human geometry (biventricular: scaffoldmaker's Human 1 ventricles)",
    )
    p.set_defaults(func=run)
