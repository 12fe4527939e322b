"""``/healthz`` and ``/v1/version``."""

from __future__ import annotations

import platform

from fastapi import APIRouter

from .. import __version__
from .dependencies import RunnerDep, StoreDep
from .schemas import Health, Version

router = APIRouter(tags=["service"])


@router.api_route("/healthz", methods=["GET", "HEAD"], response_model=Health)
def healthz(store: StoreDep, runner: RunnerDep) -> Health:
    """Liveness: the database answers; counts of queued and running jobs."""
    return Health(
        status="ok",
        executor=runner.executor.description,
        queued=store.count("queued"),
        running=store.count("running"),
    )


@router.get("/v1/version", response_model=Version)
def version(runner: RunnerDep) -> Version:
    """Service and document format versions."""
    from shared.mesh_document import FORMAT, SUPPORTED_VERSIONS

    formats = {FORMAT: list(SUPPORTED_VERSIONS)}
    for module in ("shared.simulation_request", "shared.solution_document"):
        try:
            mod = __import__(module, fromlist=["FORMAT"])
            formats[mod.FORMAT] = list(getattr(mod, "SUPPORTED_VERSIONS", (1,)))
        except (ImportError, AttributeError):
            pass
    return Version(
        name="hermite-heart",
        version=__version__,
        api="v1",
        formats=formats,
        executor=f"{runner.executor.description}; python {platform.python_version()}",
    )
