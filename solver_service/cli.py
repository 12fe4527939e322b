"""The ``hermite-heart`` command line.

Each subcommand lives in its own module under :mod:`solver_service.commands` and exposes
``register(subparsers)``; they are discovered here, so adding a command touches no other file.
A command's handler returns an exit code. Bad input (a malformed document, a missing file)
ends with a one-line message naming what is wrong and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from shared.documents.errors import DocumentError

from . import __version__, commands
from .commands import UserError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hermite-heart",
        description="Cubic-Hermite heart meshes: templates, derivation, simulation and export.",
    )
    parser.add_argument("--version", action="version", version=f"hermite-heart {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        try:
            module = importlib.import_module(f"{commands.__name__}.{info.name}")
        except ImportError as exc:
            # A command whose optional dependency is not installed still shows in --help and
            # says what to install, instead of breaking every other command.
            _register_unavailable(sub, info.name, exc)
            continue
        module.register(sub)
    return parser


def _register_unavailable(sub: argparse._SubParsersAction, name: str, exc: ImportError) -> None:  # type: ignore[type-arg]
    missing = exc.name or str(exc)

    def run(_args: argparse.Namespace) -> int:
        raise UserError(
            f"needs the Python package {missing!r}; install it with pip install 'hermite-heart[service,dask]'"
        )

    p = sub.add_parser(name, help=f"(unavailable: missing {missing})", add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=run)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (DocumentError, UserError) as exc:
        print(f"hermite-heart {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"hermite-heart {args.command}: error: no such file: {exc.filename}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
