"""``hermite-heart serve``: run the solver service (uvicorn) on this machine.

``hermite-heart serve [--host 127.0.0.1] [--port 8000] [--data-dir DIR] [--workers N]
[--dask-scheduler tcp://HOST:PORT] [--token TOKEN | --token-file PATH]``

Options override the ``HERMITE_HEART_*`` environment variables (:mod:`solver_service.settings`).
Binding anything but loopback needs a token; prefer ``--token-file`` or the environment
variable, since a command-line token is visible to other users in ``ps``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from . import UserError


def settings_from(args: argparse.Namespace) -> Any:
    from pydantic import ValidationError

    from ..settings import Settings

    given: dict[str, Any] = {}
    for name in ("host", "port", "data_dir", "workers", "dask_scheduler", "token"):
        value = getattr(args, name)
        if value is not None:
            given[name] = value
    if args.token_file is not None:
        try:
            given["token"] = Path(args.token_file).read_text().strip()
        except OSError as exc:
            raise UserError(f"cannot read --token-file: {exc}") from None
    try:
        return Settings(**given)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ())) or "settings"
        raise UserError(f"{where}: {first.get('msg')}") from None


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from ..main import create_app

    settings = settings_from(args)
    print(
        f"hermite-heart service on http://{settings.host}:{settings.port} (data in {settings.data_dir})",
        flush=True,
    )
    config = uvicorn.Config(
        create_app(settings),
        host=settings.host,
        port=settings.port,
        log_level=args.log_level,
        timeout_graceful_shutdown=5,
        proxy_headers=False,
        # h11 bounds the header block (httptools reads any size: a 50 MB header was answered 200).
        http="h11",
        h11_max_incomplete_event_size=settings.max_header_bytes,
    )
    server = uvicorn.Server(config)
    server.run()
    if not server.started:  # startup failed (port taken, Dask scheduler unreachable): logged above
        print("hermite-heart serve: error: the service did not start (see the log above)", file=sys.stderr)
        return 1
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("serve", help="run the REST solver service (FastAPI + uvicorn)")
    p.add_argument("--host", help="address to bind (default 127.0.0.1; any other needs a token)")
    p.add_argument("--port", type=int, help="TCP port (default 8000)")
    p.add_argument(
        "--data-dir", dest="data_dir", help="job database and result files (default ./hermite-heart-data)"
    )
    p.add_argument("--workers", type=int, help="local solver processes (default 2)")
    p.add_argument(
        "--dask-scheduler",
        dest="dask_scheduler",
        metavar="URL",
        help="run solves on this Dask cluster instead, e.g. tcp://scheduler:8786",
    )
    tok = p.add_mutually_exclusive_group()
    tok.add_argument("--token", help="bearer token all requests must carry (>= 16 characters)")
    tok.add_argument("--token-file", dest="token_file", metavar="PATH", help="read the token from a file")
    p.add_argument(
        "--log-level",
        dest="log_level",
        default="info",
        choices=["critical", "error", "warning", "info", "debug"],
    )
    p.set_defaults(func=run)
